#!/usr/bin/env python3
"""Run one command as a task on a Ray cluster and wait for it: the Makefile's RUN.

    RUN=tools/ray_run.py make quick        # every mpeds step becomes one Ray task

The command runs on whichever node Ray picks, in the same working directory, so the
repository (and CARGO_TARGET_DIR, if set) must be on a filesystem every node shares.
Its stdout and stderr come back here (make redirects `eval --json > FILE` locally)
and its exit code is this script's. The MPEDS_* and RAYON_NUM_THREADS variables
travel with it (MPEDS_STEP_LOG, MPEDS_PREY).

Environment:
    RAY_ADDRESS     the cluster (default: auto, the one `ray start` made on this node)
    MPEDS_RAY_CPUS  CPUs a task reserves (default 1; mpeds' results do not depend on
                    its thread count, so this trades speed against packing only)

Needs the `ray` package: tools/setup_ray_venv.sh makes a venv with it and prints its
python; put that python first, e.g. RUN="/tmp/rayvenv/bin/python tools/ray_run.py".
"""

import os
import sys


def main():
    cmd = sys.argv[1:]
    if not cmd:
        sys.exit("usage: ray_run.py COMMAND [ARGS...]")
    import ray

    ray.init(address=os.environ.get("RAY_ADDRESS", "auto"), logging_level="ERROR",
             log_to_driver=False, configure_logging=False)
    cpus = float(os.environ.get("MPEDS_RAY_CPUS", "1"))
    env = {k: v for k, v in os.environ.items()
           if k.startswith("MPEDS_") or k in ("RAYON_NUM_THREADS", "CARGO_TARGET_DIR")}

    @ray.remote(num_cpus=cpus, max_retries=0)
    def run(cmd, cwd, env):
        import os as _os
        import subprocess
        full = dict(_os.environ)
        full.update(env)
        p = subprocess.run(cmd, cwd=cwd, env=full, capture_output=True)
        return p.returncode, p.stdout, p.stderr

    rc, out, err = ray.get(run.remote(cmd, os.getcwd(), env))
    sys.stdout.buffer.write(out)
    sys.stdout.flush()
    sys.stderr.buffer.write(err)
    sys.exit(rc)


if __name__ == "__main__":
    main()
