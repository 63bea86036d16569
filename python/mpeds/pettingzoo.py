"""mpeds' environments as PettingZoo ``ParallelEnv``s (needs ``pip install pettingzoo``).

>>> from mpeds.pettingzoo import parallel_env
>>> env = parallel_env("spread")
>>> obs, infos = env.reset(seed=0)
>>> while env.agents:
...     actions = {a: env.action_space(a).sample() for a in env.agents}
...     obs, rewards, terminations, truncations, infos = env.step(actions)

Each agent sees its own observation, unpadded (``Box`` of its width, float32) and acts
in ``Discrete(num_actions)``. MPE episodes never terminate: every agent is truncated
together at the horizon (26 steps), after which ``env.agents`` is empty until the next
``reset``. Episodes are numbered as ``mpeds generate`` numbers them: ``reset(seed=s)``
starts episode 0 of stream s, each later ``reset()`` the next episode of that stream.
"""

from __future__ import annotations

import functools
from typing import Any, Dict, Optional

import numpy as np

from ._mpeds import VecEnv, scene

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(
        "mpeds.pettingzoo needs pettingzoo and gymnasium: pip install pettingzoo"
    ) from e

__all__ = ["MpedsParallelEnv", "parallel_env"]


class MpedsParallelEnv(ParallelEnv):
    """One mpeds environment behind PettingZoo's parallel API."""

    metadata = {"name": "mpeds", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        env: str,
        seed: Optional[int] = None,
        prey: Optional[str] = None,
        render_mode: Optional[str] = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: mpeds renders None or 'rgb_array'")
        self._name = env
        self._seed = 0 if seed is None else int(seed)
        self._env = VecEnv(env, 1, seed=self._seed, prey=prey)
        self.possible_agents = list(self._env.agents)
        self.agents: list = []
        self.render_mode = render_mode
        self._last = None
        self._widths = dict(zip(self.possible_agents, self._env.obs_dims))
        self._started = False
        self._next = None
        self.metadata = dict(self.metadata, name=f"mpeds_{env}")

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(self._widths[agent],), dtype=np.float32)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(self._env.actions[self.possible_agents.index(agent)])

    @property
    def horizon(self) -> int:
        return self._env.horizon

    def _split(self, obs: np.ndarray) -> Dict[str, np.ndarray]:
        """Each agent's own, unpadded observation; keeps the step for ``render``."""
        self._last = obs[0].copy()
        return {a: obs[0, i, : self._widths[a]].copy() for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        if seed is not None:
            self._seed = int(seed)
            obs = self._env.reset(seed=self._seed)
        elif self._next is not None:
            # The last episode ended and the VecEnv has already started the next one.
            obs = self._next
        elif self._started:
            obs = self._env.reset()
        else:
            obs = self._env.reset(seed=self._seed)
        self._started = True
        self._next = None
        self.agents = list(self.possible_agents)
        return self._split(obs), {a: {} for a in self.agents}

    def step(self, actions: Dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        row = np.array([[int(actions[a]) for a in self.possible_agents]], dtype=np.int64)
        obs, rewards, dones, infos = self._env.step(row)
        done = bool(dones[0])
        observations = self._split(infos["final_obs"] if done else obs)
        reward = {a: float(rewards[0, i]) for i, a in enumerate(self.possible_agents)}
        terminations = {a: False for a in self.possible_agents}
        truncations = {a: done for a in self.possible_agents}
        info = {a: {} for a in self.possible_agents}
        if done:
            self.agents = []
            self._next = obs.copy()
        return observations, reward, terminations, truncations, info

    def render(self):
        """With ``render_mode="rgb_array"``: the current step as a (400, 400, 3) uint8
        image, the entities the labelling page draws (positions in [-1.5, 1.5]²)."""
        if self.render_mode is None or self._last is None:
            return None
        return rasterize(scene(self._name, self._last.tolist()))

    def close(self):
        pass


def rasterize(entities, size: int = 400, extent: float = 1.5) -> np.ndarray:
    """The entities as filled circles on white, in the scene's order (agents, then
    landmarks), world coordinates [-extent, extent]² with y up."""
    img = np.full((size, size, 3), 255, dtype=np.uint8)
    ys, xs = np.mgrid[0:size, 0:size]
    # pixel centres in world coordinates, y up
    wx = (xs + 0.5) / size * 2 * extent - extent
    wy = extent - (ys + 0.5) / size * 2 * extent
    for _kind, (x, y), r, colour in entities:
        img[(wx - x) ** 2 + (wy - y) ** 2 <= r * r] = colour
    return img


def parallel_env(
    env: str,
    seed: Optional[int] = None,
    prey: Optional[str] = None,
    render_mode: Optional[str] = None,
) -> MpedsParallelEnv:
    """A PettingZoo ``ParallelEnv`` of mpeds env ``env`` (one of ``mpeds.envs()``);
    ``render_mode="rgb_array"`` makes ``render()`` return the step as an image."""
    return MpedsParallelEnv(env, seed=seed, prey=prey, render_mode=render_mode)
