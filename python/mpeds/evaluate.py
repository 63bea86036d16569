"""``mpeds.evaluate`` and ``mpeds.generate``: ``mpeds eval`` and ``mpeds generate`` for
mpeds policies and for your own, through the same Rust rollout."""

from __future__ import annotations

import json
import os
from typing import Any, Optional

from . import _mpeds

# `mpeds eval`'s default: test episodes come from a stream no dataset is generated with.
EVAL_SEED: int = _mpeds.EVAL_SEED


def evaluate(env: Any, policy: Any, episodes: int = 1000, seed: int = EVAL_SEED, **spec: Any) -> dict:
    """Runs ``policy`` in ``env`` for ``episodes`` test episodes of stream ``seed`` and
    returns what ``mpeds eval --json`` prints: ``return_mean`` and ``return_std`` (the
    team return: the mean over agents, tag's adversaries'), per-agent ``agents``,
    ``env``, ``episodes``, ``policy``, ``sample``, ``seed``.

    ``policy`` is an ``mpeds.Policy`` (``env`` may then be None), any callable
    ``f(obs) -> actions``, or an object with ``act(obs)`` and optionally
    ``reset(num_envs)`` (called at the start of every block of episodes, for recurrent
    policies). ``obs`` is (num_envs, agents, max_obs_dim) float32, the actions any
    integer array-like (num_envs, agents): a NumPy array, a list, a CPU torch tensor.
    Episodes run in blocks of up to 1,024 side by side, as in ``mpeds eval``, so the
    same actions give the same numbers to the bit.

    ``env`` may also be a PettingZoo ``ParallelEnv`` mpeds does not simulate (MPE2,
    your own game; see ``mpeds.record``): episode k then starts with
    ``env.reset(seed=seed + k)`` and runs one at a time, and ``policy`` may be a
    checkpoint directory trained on that env's data or ``"random"`` as well. ``name=``
    and ``team=`` are those of ``mpeds.record``.
    """
    if env is not None and not isinstance(env, str):
        from .record import evaluate_env

        return evaluate_env(env, policy, episodes, seed, **spec)
    if spec:
        raise TypeError(f"evaluate: {', '.join(spec)} apply to PettingZoo envs only")
    return json.loads(_mpeds.evaluate(env, policy, episodes, seed))


def generate(
    env: Optional[str],
    policy: Any,
    episodes: int,
    out: "str | os.PathLike[str]",
    seed: int = 0,
    epsilon: float = 0.0,
    source: Optional[str] = None,
    force: bool = False,
) -> dict:
    """Writes ``episodes`` episodes of ``policy`` in ``env`` to the new dataset ``out``,
    as ``mpeds generate`` does (``epsilon``: the chance each action is replaced by a
    uniform one; ``source``: the episodes' source label, default the policy's name).
    For an ``mpeds.Policy`` the tables are byte for byte those of ``mpeds generate
    --policy P --seed S --epsilon E``; ``policy`` may also be a callable or an object as
    for ``evaluate``. Returns the summary ``generate --json`` prints."""
    return json.loads(
        _mpeds.generate(env, policy, episodes, os.fspath(out), seed, epsilon, source, force)
    )
