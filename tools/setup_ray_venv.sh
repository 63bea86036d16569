#!/usr/bin/env bash
# Ray in a venv at $RAYVENV (default /tmp/rayvenv), for RUN=tools/ray_run.py. Idempotent;
# prints the venv's python.
set -e
V=${RAYVENV:-/tmp/rayvenv}
if [ ! -x "$V/bin/python" ] || ! "$V/bin/python" -c "import ray" >/dev/null 2>&1; then
  python3 -m venv "$V"
  "$V/bin/pip" install -q ray
fi
echo "$V/bin/python"
