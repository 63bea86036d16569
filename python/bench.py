"""Env-steps per second of spread from Python, side by side in one run:

- ``mpeds.VecEnv.step`` (actions drawn by numpy beforehand, not timed),
- the same loop in Rust (``mpeds env bench``, run through the package's console entry),
- ``mpeds.pettingzoo.parallel_env`` (one env, dicts per step),
- Farama's MPE2 ``simple_spread_v3`` parallel env (when ``mpe2`` is installed).

    python python/bench.py [--seconds 2] [--batches 1,64,1024] [--json]

Each figure is the median of five timed windows after a warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

import mpeds


def windows(step, per_call: int, seconds: float, repeats: int = 5) -> float:
    """Median env-steps/s of `step()` over `repeats` windows of `seconds / repeats`."""
    deadline = time.perf_counter() + min(0.5, seconds / 4)
    while time.perf_counter() < deadline:
        step()
    rates = []
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        end = start + seconds / repeats
        while True:
            step()
            calls += 1
            now = time.perf_counter()
            if now >= end:
                break
        rates.append(calls * per_call / (now - start))
    return statistics.median(rates)


def vec_env(batch: int, seconds: float) -> float:
    env = mpeds.VecEnv("spread", batch, seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 5, size=(64, batch, 3))
    k = [0]

    def step():
        env.step(actions[k[0] % 64])
        k[0] += 1

    return windows(step, batch, seconds)


def rust(batch: int, seconds: float) -> float:
    out = subprocess.run(
        [sys.executable, "-c", "import mpeds; mpeds._console()", "env", "bench", "--env",
         "spread", "--batch", str(batch), "--seconds", str(seconds), "--json"],
        capture_output=True, text=True, check=True,
    )
    return float(json.loads(out.stdout.strip().splitlines()[-1])["median"])


def parallel_env_loop(make, seconds: float) -> float:
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = list(env.possible_agents)

    def step():
        if not env.agents:
            env.reset()
        env.step({a: int(rng.integers(0, 5)) for a in agents})

    return windows(step, 1, seconds)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--batches", default="1,64,1024")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    rows = []
    for b in [int(x) for x in args.batches.split(",")]:
        rows.append({"impl": "mpeds.VecEnv (Python)", "batch": b, "env_steps_per_s": vec_env(b, args.seconds)})
        rows.append({"impl": "mpeds env bench (Rust)", "batch": b, "env_steps_per_s": rust(b, args.seconds)})
    try:
        from mpeds.pettingzoo import parallel_env

        rows.append({"impl": "mpeds.pettingzoo", "batch": 1,
                     "env_steps_per_s": parallel_env_loop(lambda: parallel_env("spread"), args.seconds)})
    except ImportError:
        print("bench: pettingzoo is not installed: mpeds.pettingzoo not measured", file=sys.stderr)
    try:
        from mpe2 import simple_spread_v3

        rows.append({"impl": "MPE2 simple_spread_v3", "batch": 1,
                     "env_steps_per_s": parallel_env_loop(
                         lambda: simple_spread_v3.parallel_env(max_cycles=26, continuous_actions=False),
                         args.seconds)})
    except ImportError:
        print("bench: mpe2 is not installed: MPE2 not measured", file=sys.stderr)
    machine = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
               "python": platform.python_version(), "mpeds": mpeds.__version__}
    if args.json:
        print(json.dumps({"machine": machine, "rows": rows}))
        return
    print(f"spread, env-steps/s (median of 5 windows), {machine}")
    for r in rows:
        print(f"  {r['impl']:<26} batch {r['batch']:>5}  {r['env_steps_per_s']:>14,.0f}")


if __name__ == "__main__":
    main()
