"""``mpeds.evaluate``: a policy's ground-truth test return, as ``mpeds eval`` computes it."""

from __future__ import annotations

import json
from typing import Callable, Optional, Union

import numpy as np

from ._mpeds import Policy, VecEnv, evaluate_policy, team_returns

# `mpeds eval`'s default: test episodes come from a stream no dataset is generated with.
EVAL_SEED = 1_000_003
BLOCK = 1024


def evaluate(
    policy: Union[Policy, Callable[[np.ndarray], np.ndarray]],
    env: Optional[str] = None,
    episodes: int = 1000,
    seed: int = EVAL_SEED,
) -> dict:
    """Runs ``policy`` for ``episodes`` test episodes of stream ``seed`` and returns what
    ``mpeds eval --json`` prints: ``return_mean``, ``return_std`` (the team return: the
    mean over agents, tag's adversaries'), per-agent ``agents``, ``env``, ``episodes``,
    ``policy``, ``sample``, ``seed``.

    ``policy`` is an ``mpeds.Policy`` (evaluated in Rust, the same numbers as ``mpeds
    eval``) or any callable from observations (num_envs, agents, max_obs_dim) float32 to
    integer actions (num_envs, agents) — a PyTorch or JAX policy — called once per step
    on blocks of up to 1024 episodes run side by side, each starting at t = 0.
    """
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    if isinstance(policy, Policy):
        if env is not None and env != policy.env:
            raise ValueError(f"the policy is for {policy.env}, not {env}")
        return json.loads(evaluate_policy(policy, episodes, seed))
    if env is None:
        raise ValueError("evaluate(callable, env=...): name the env the callable acts in")
    returns = []
    done = 0
    while done < episodes:
        count = min(BLOCK, episodes - done)
        vec = VecEnv(env, count, seed=seed)
        obs = vec.reset(seed=seed, first_episode=done)
        acc = np.zeros((count, len(vec.agents)), dtype=np.float32)
        for _ in range(vec.horizon):
            obs, rewards, _, _ = vec.step(np.asarray(policy(obs)))
            acc += rewards  # in float32, step by step, as the Rust rollout sums
        returns.append(acc.copy())
        done += count
    per_agent = np.concatenate(returns)
    team = team_returns(env, per_agent.tolist())
    mean, std = _mean_std(team)
    return {
        "agents": [
            dict(zip(("agent", "mean", "std"), (a, *_mean_std(per_agent[:, i].tolist()))))
            for i, a in enumerate(vec.agents)
        ],
        "env": env,
        "episodes": episodes,
        "policy": getattr(policy, "__name__", type(policy).__name__),
        "return_mean": mean,
        "return_std": std,
        "sample": False,
        "seed": seed,
    }


def _mean_std(xs) -> tuple:
    """Mean and population std, summed in order as `mpeds eval` sums (the same bits)."""
    n = max(len(xs), 1)
    m = 0.0
    for x in xs:
        m += float(x)
    m /= n
    v = 0.0
    for x in xs:
        v += (float(x) - m) ** 2
    return m, (v / n) ** 0.5
