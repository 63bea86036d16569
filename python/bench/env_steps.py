"""Env-steps per second of spread from Python, side by side in one run:

- ``mpeds.VecEnv.step`` (actions drawn by numpy beforehand, not timed),
- the same loop in Rust (``mpeds env bench``, run through the package's console entry),
- JaxMARL 0.2's ``MPE_simple_spread_v3`` on CPU: one jitted ``lax.scan`` over the
  vmapped ``env.step`` with random actions drawn inside (when ``jaxmarl`` is installed),
- ``mpeds.pettingzoo.parallel_env`` and Farama's MPE2 ``simple_spread_v4`` parallel env
  (one env, a dict per step; MPE2 when ``mpe2`` is installed).

    python python/bench/env_steps.py [--seconds 3] [--batches 1,64,1024,8192] [--json]

Each figure is the median of three timed windows after a warm-up; mpeds from Python
and the Rust loop alternate in three rounds, and their ratio is the median of the
rounds' ratios; the other ratios are to the Rust loop's median in the same run.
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


def windows(step, per_call: int, seconds: float, repeats: int = 3) -> float:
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


def jaxmarl_scan(batch: int, seconds: float) -> float:
    import jax
    from jaxmarl import make

    env = make("MPE_simple_spread_v3")
    agents = env.agents

    def run(key, state, steps):
        def body(carry, _):
            key, state = carry
            key, k_act, k_step = jax.random.split(key, 3)
            acts = {a: jax.random.randint(jax.random.fold_in(k_act, i), (batch,), 0, 5)
                    for i, a in enumerate(agents)}
            _, state, rew, _, _ = jax.vmap(env.step)(jax.random.split(k_step, batch), state, acts)
            return (key, state), rew[agents[0]].sum()

        _, r = jax.lax.scan(body, (key, state), None, length=steps)
        return r.sum()

    key = jax.random.PRNGKey(0)
    _, state = jax.vmap(env.reset)(jax.random.split(key, batch))
    probe = jax.jit(run, static_argnums=2)
    probe(key, state, 64).block_until_ready()          # compile
    start = time.perf_counter()
    probe(key, state, 64).block_until_ready()
    per_step = (time.perf_counter() - start) / 64
    steps = int(min(max(64, seconds / 3 / max(per_step, 1e-9)), 200_000))
    timed = jax.jit(run, static_argnums=2)
    timed(key, state, steps).block_until_ready()       # compile at this length
    rates = []
    for _ in range(3):
        start = time.perf_counter()
        timed(key, state, steps).block_until_ready()
        rates.append(batch * steps / (time.perf_counter() - start))
    return statistics.median(rates)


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
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--batches", default="1,64,1024,8192")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    try:
        import jaxmarl  # noqa: F401
        have_jax = True
    except ImportError:
        have_jax = False
        print("bench: jaxmarl is not installed: JaxMARL not measured", file=sys.stderr)
    rows = []
    for b in [int(x) for x in args.batches.split(",")]:
        # Rust and Python alternate in three rounds, so a slow spell of a shared machine
        # hits both; the ratio is the median of the rounds' ratios.
        natives, pys = [], []
        for _ in range(3):
            natives.append(rust(b, args.seconds / 3))
            pys.append(vec_env(b, args.seconds / 3))
        native, py = statistics.median(natives), statistics.median(pys)
        ratio = statistics.median(p / n for p, n in zip(pys, natives))
        rows.append({"impl": "mpeds env bench (Rust)", "batch": b, "env_steps_per_s": native})
        rows.append({"impl": "mpeds.VecEnv (Python)", "batch": b, "env_steps_per_s": py,
                     "of_native": ratio,
                     "overhead_us_per_step": statistics.median(
                         (1 / p - 1 / n) * b * 1e6 for p, n in zip(pys, natives))})
        if have_jax:
            jx = jaxmarl_scan(b, args.seconds)
            rows.append({"impl": "JaxMARL 0.2 scan (CPU)", "batch": b, "env_steps_per_s": jx,
                         "of_native": jx / native})
    try:
        from mpeds.pettingzoo import parallel_env

        rows.append({"impl": "mpeds.pettingzoo", "batch": 1,
                     "env_steps_per_s": parallel_env_loop(lambda: parallel_env("spread"), args.seconds)})
    except ImportError:
        print("bench: pettingzoo is not installed: mpeds.pettingzoo not measured", file=sys.stderr)
    try:
        from mpe2 import simple_spread_v4

        rows.append({"impl": "MPE2 simple_spread_v4", "batch": 1,
                     "env_steps_per_s": parallel_env_loop(
                         lambda: simple_spread_v4.parallel_env(max_cycles=26, continuous_actions=False),
                         args.seconds)})
    except ImportError:
        print("bench: mpe2 is not installed: MPE2 not measured", file=sys.stderr)
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")),
               platform.machine()) if os.path.exists("/proc/cpuinfo") else platform.machine()
    machine = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
               "mpeds": mpeds.__version__}
    if args.json:
        print(json.dumps({"machine": machine, "rows": rows}))
        return
    print(f"spread, env-steps/s (median of 3 windows); {machine}")
    print(f"| implementation | envs | env-steps/s | of Rust | overhead µs/step |")
    print(f"|---|---:|---:|---:|---:|")
    for r in rows:
        ratio = f"{r['of_native']:.2f}" if "of_native" in r else ""
        over = f"{r['overhead_us_per_step']:.2f}" if "overhead_us_per_step" in r else ""
        print(f"| {r['impl']} | {r['batch']} | {r['env_steps_per_s']:,.0f} | {ratio} | {over} |")


if __name__ == "__main__":
    main()
