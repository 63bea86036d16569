"""Datasets from any PettingZoo ``ParallelEnv`` with ``Discrete`` actions, and
evaluation in it: ``mpeds.record`` is ``mpeds generate`` for envs mpeds does not
simulate (MPE2, your own game), and ``mpeds.evaluate`` accepts such an env.

>>> from mpe2 import simple_speaker_listener_v4
>>> import mpeds
>>> env = simple_speaker_listener_v4.parallel_env()
>>> mpeds.record(env, "random", episodes=20, out="ds/sl/random")["episodes"]
20

The spec is read from the env: agents in ``possible_agents`` order, each one's
observation width (its ``Box`` flattened) and action count (its ``Discrete``), the
horizon from the first episode's length (every later episode must be as long), and
the name from ``env.metadata["name"]``. The team return is the mean over agents
unless ``team=`` says otherwise (``"sum_over_agents"``, ``{"mean_over_first": k}``).
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

from . import _mpeds

__all__ = ["record", "spec_of"]

Team = Union[str, Dict[str, int]]


def spec_of(env: Any, name: Optional[str] = None, team: Team = "mean_over_agents",
            horizon: Optional[int] = None) -> dict:
    """The foreign spec of a PettingZoo ``ParallelEnv`` as ``mpeds import --spec``
    reads it (``horizon`` None: not known yet, 0 in the dict)."""
    agents = list(env.possible_agents)
    obs_dims, actions = [], []
    for a in agents:
        space = env.action_space(a)
        n, start = getattr(space, "n", None), getattr(space, "start", 0)
        if n is None or type(space).__name__ != "Discrete" or int(start) != 0:
            raise _mpeds.Error(
                f"agent {a}: action space {space} is not Discrete(n) from 0; mpeds needs discrete actions"
            )
        actions.append(int(n))
        shape = getattr(env.observation_space(a), "shape", None)
        if shape is None:
            raise _mpeds.Error(f"agent {a}: observation space {env.observation_space(a)} is not a Box")
        obs_dims.append(int(np.prod(shape)))
    metadata = getattr(env, "metadata", None) or {}
    return {
        "name": name or str(metadata.get("name") or type(env).__name__),
        "agents": agents,
        "obs_dims": obs_dims,
        "actions": actions,
        "horizon": int(horizon or 0),
        "team": team,
        "origin": f"pettingzoo:{type(getattr(env, 'unwrapped', env)).__module__}",
    }


def _actor(policy: Any, spec: dict, seed: int, what: str):
    """(act(obs[1, n, d], episode) → actions[n], name, sample) for ``policy``: a name
    or checkpoint directory, an ``mpeds.Policy``, or a Python callable/object."""
    if isinstance(policy, (str, os.PathLike)):
        given = os.fspath(policy)
        if os.path.isdir(given):
            policy = _mpeds.Policy.load(given)
        else:
            # The horizon is not known before the first episode; a policy needs none.
            policy = _mpeds.Policy.load(given, spec=json.dumps(dict(spec, horizon=spec["horizon"] or 1)))
    if isinstance(policy, _mpeds.Policy):
        theirs = policy.spec
        for field in ("agents", "obs_dims", "actions"):
            if list(theirs[field]) != list(spec[field]):
                raise _mpeds.Error(
                    f"{what}: the policy is for {theirs['name']} ({field} {theirs[field]}), "
                    f"the env has {field} {spec[field]}"
                )
        policy.reset(1, seed=seed)
        return (lambda obs, k: policy.act(obs, episode=np.array([k], dtype=np.uint64))[0]), \
            policy.name, policy.sample
    act = getattr(policy, "act", None)
    reset = getattr(policy, "reset", None) if act is not None else None
    act = act or policy
    name = getattr(policy, "__name__", None) or type(policy).__name__

    started: List[Optional[int]] = [None]

    def call(obs, k):
        if reset is not None and started[0] != k:
            reset(1)
            started[0] = k
        a = np.asarray(act(obs)).astype(np.int64)
        if a.shape != (1, len(spec["agents"])):
            raise _mpeds.Error(f"{what}: the policy returned actions of shape {a.shape}, "
                               f"expected (1, {len(spec['agents'])})")
        return a[0]
    return call, name, False


def _episodes(env: Any, policy: Any, episodes: int, seed: int, epsilon: float,
              spec: dict, what: str):
    """Yields (obs [T, n, d], actions [T, n], rewards [T, n], final_obs [n, d]) per
    episode, and fills ``spec['horizon']`` from the first."""
    agents, widths, counts = spec["agents"], spec["obs_dims"], spec["actions"]
    n, d = len(agents), max(widths)
    act, name, sample = _actor(policy, spec, seed, what)

    def observe(obs: dict, t: int, k: int) -> np.ndarray:
        row = np.zeros((n, d), dtype=np.float32)
        for i, a in enumerate(agents):
            if a not in obs:
                raise _mpeds.Error(f"{what}: agent {a} has no observation at step {t} of episode {k}; "
                                   "mpeds needs every agent for the whole episode")
            o = np.asarray(obs[a], dtype=np.float32).reshape(-1)
            if o.size != widths[i]:
                raise _mpeds.Error(f"{what}: agent {a} observed {o.size} values, its space has {widths[i]}")
            row[i, : o.size] = o
        return row

    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        noise = np.random.default_rng([seed, k])
        o_rows, a_rows, r_rows = [], [], []
        t = 0
        while True:
            o = observe(obs, t, k)
            a = np.asarray(act(o[None], k), dtype=np.int64).copy()
            if epsilon > 0:
                for i in range(n):
                    u, r = noise.random(), noise.integers(counts[i])
                    if u < epsilon:
                        a[i] = r
            for i in range(n):
                if not 0 <= a[i] < counts[i]:
                    raise _mpeds.Error(f"{what}: action {a[i]} of agent {agents[i]} is out of range 0..{counts[i]}")
            obs, rewards, terms, truncs, _ = env.step({ag: int(a[i]) for i, ag in enumerate(agents)})
            o_rows.append(o)
            a_rows.append(a.astype(np.uint8))
            r_rows.append([float(rewards.get(ag, 0.0)) for ag in agents])
            t += 1
            ended = [bool(terms.get(ag, False) or truncs.get(ag, False)) for ag in agents]
            if any(ended):
                if not all(ended):
                    raise _mpeds.Error(f"{what}: episode {k} ended for some agents only at step {t}; "
                                       "mpeds needs episodes every agent plays to the end")
                break
            if spec["horizon"] and t > spec["horizon"]:
                break
        if not spec["horizon"]:
            spec["horizon"] = t
        if t != spec["horizon"]:
            raise _mpeds.Error(f"{what}: episode {k} is {t} steps long, the first was {spec['horizon']}; "
                               "mpeds needs every episode as long (a fixed horizon)")
        final = observe(obs, t, k) if obs else np.zeros((n, d), dtype=np.float32)
        yield np.stack(o_rows), np.stack(a_rows), np.asarray(r_rows, dtype=np.float32), final, name, sample


def record(env: Any, policy: Any, episodes: int, out: "str | os.PathLike[str]", seed: int = 0,
           epsilon: float = 0.0, source: Optional[str] = None, name: Optional[str] = None,
           team: Team = "mean_over_agents", force: bool = False) -> dict:
    """Writes ``episodes`` episodes of ``policy`` in the PettingZoo ``ParallelEnv``
    ``env`` to the new dataset ``out``, as ``mpeds generate`` does for mpeds' envs.

    Episode k starts with ``env.reset(seed=seed + k)``; ``epsilon`` replaces each
    action by a uniform one with that chance (from a stream of ``seed`` and k);
    ``source`` labels the episodes (default the policy's name). ``policy`` is what
    ``mpeds.evaluate`` takes: ``"random"``, a checkpoint directory (a BC or VDN
    trained on this env's data), an ``mpeds.Policy``, or a callable ``f(obs) ->
    actions`` / an object with ``act(obs)`` and optionally ``reset(num_envs)``, where
    ``obs`` is (1, agents, max_obs_dim) float32, zero-padded. Returns the summary
    ``mpeds import --json`` prints; every verb that does not simulate then runs on
    ``out``."""
    if episodes < 1:
        raise _mpeds.Error("episodes must be at least 1")
    if not 0.0 <= epsilon <= 1.0:
        raise _mpeds.Error(f"epsilon must be in [0, 1], got {epsilon}")
    spec = spec_of(env, name=name, team=team)
    obs, actions, rewards, finals, names = [], [], [], [], []
    for o, a, r, f, policy_name, _ in _episodes(env, policy, episodes, seed, epsilon, spec, "mpeds.record"):
        obs.append(o), actions.append(a), rewards.append(r), finals.append(f), names.append(policy_name)
    label = source or names[0]
    args = ["mpeds.record", f"env={spec['name']}", f"policy={names[0]}", f"episodes={episodes}",
            f"out={os.fspath(out)}", f"seed={seed}", f"epsilon={epsilon}", f"source={label}"]
    summary = _mpeds.write_recorded(
        os.fspath(out), json.dumps(spec), np.ascontiguousarray(np.stack(obs)),
        np.ascontiguousarray(np.stack(actions)), np.ascontiguousarray(np.stack(rewards)),
        np.ascontiguousarray(np.stack(finals)), [label] * episodes, names,
        [seed + k for k in range(episodes)], args, force)
    return json.loads(summary)


def _team_return(per_agent: np.ndarray, team: Team) -> np.ndarray:
    if team == "mean_over_agents":
        return per_agent.mean(axis=-1)
    if team == "sum_over_agents":
        return per_agent.sum(axis=-1)
    if isinstance(team, dict) and set(team) == {"mean_over_first"}:
        return per_agent[..., : int(team["mean_over_first"])].mean(axis=-1)
    raise _mpeds.Error(f"team {team!r}: expected 'mean_over_agents', 'sum_over_agents' "
                       "or {'mean_over_first': k}")


def evaluate_env(env: Any, policy: Any, episodes: int, seed: int, name: Optional[str] = None,
                 team: Team = "mean_over_agents") -> dict:
    """``mpeds.evaluate`` in a PettingZoo env: the same fields as ``mpeds eval --json``."""
    if episodes < 1:
        raise _mpeds.Error("episodes must be at least 1")
    spec = spec_of(env, name=name, team=team)
    per_agent, names, sample = [], "python", False
    for _, _, r, _, names, sample in _episodes(env, policy, episodes, seed, 0.0, spec, "mpeds.evaluate"):
        per_agent.append(r.astype(np.float64).sum(axis=0))
    returns = np.asarray(per_agent)
    team_returns = _team_return(returns, team)
    return {
        "agents": [{"agent": a, "mean": float(returns[:, i].mean()), "std": float(returns[:, i].std())}
                   for i, a in enumerate(spec["agents"])],
        "env": spec["name"],
        "episodes": episodes,
        "policy": names,
        "return_mean": float(team_returns.mean()),
        "return_std": float(team_returns.std()),
        "sample": bool(sample),
        "seed": seed,
    }
