#!/usr/bin/env bash
# The experiment through Ray gives the local run's bytes. Starts a local Ray head on
# 127.0.0.1, runs `make quick ENVS=$ENVS` in a fresh clone of this repository (same
# paths as a local run: runs/quick, results/quick) with every step sent to Ray as a
# task, stops Ray, and compares the clone's results/quick/<env> with this checkout's
# committed ones byte for byte. Not part of `cargo test`: about an hour for spread
# on 2 cores (3,974 s measured in the clone; the steps themselves are the local run's ~25 min,
# the rest is Ray's ~6 s per task to connect and start a worker).
#     tools/ray_check.sh            # ENVS=spread by default; WORK=dir for the clone
# MPEDS_BIN=path runs a copy of the binary, so rebuilding this checkout meanwhile
# does not swap it under the running steps.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
ENVS=${ENVS:-spread}
WORK=${WORK:-/tmp/mpeds-ray-check}
# The clone reuses this checkout's build.
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$REPO/target}
PY=$(tools/setup_ray_venv.sh)
RAY=$(dirname "$PY")/ray
rm -rf "$WORK"
git clone -q --local "$REPO" "$WORK"
"$RAY" stop --force >/dev/null 2>&1 || true
# Ray's clusters authenticate by token: make one for this node if it has none.
[ -f "$HOME/.ray/auth_token" ] || "$RAY" get-auth-token --generate >/dev/null
"$RAY" start --head --node-ip-address 127.0.0.1 --num-cpus "$(nproc)" --include-dashboard false >/dev/null
trap '"$RAY" stop --force >/dev/null 2>&1 || true' EXIT
export RAY_ADDRESS=127.0.0.1:6379
start=$(date +%s)
( cd "$WORK" && rm -rf results/quick/$ENVS && make quick ENVS="$ENVS" RUN="$PY $REPO/tools/ray_run.py" ${MPEDS_BIN:+MPEDS_BIN=$MPEDS_BIN} )
echo "make quick ENVS=$ENVS through Ray: $(( $(date +%s) - start )) s wall"
for e in $ENVS; do
  diff -r "$REPO/results/quick/$e" "$WORK/results/quick/$e"
  echo "results/quick/$e through Ray is byte-identical to the committed one"
done
