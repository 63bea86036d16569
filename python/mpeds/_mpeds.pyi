"""The Rust extension of mpeds (re-exported by ``mpeds``)."""

from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
EVAL_SEED: int
"""The default seed of test episodes (``mpeds eval --seed``)."""

class Error(ValueError):
    """An mpeds error: the one line the CLI prints (a file and what is wrong with it)."""

def envs() -> List[str]:
    """The env names ``VecEnv`` accepts: spread, reference, tag, tag-raw, tag-paper,
    simple, push, adversary, crypto, speaker-listener, spread:2, spread:4 … spread:8,
    world-comm."""

def env_spec(name: str) -> Dict[str, Any]:
    """The spec of env ``name`` without building it: name, jaxmarl_id, agents,
    obs_dims, max_obs_dim, num_actions, horizon."""

def scene(name: str, obs: Sequence[Sequence[float]]) -> List[Tuple[str, List[float], float, Tuple[int, int, int]]]:
    """One step of env ``name`` as drawn: ``obs`` is one env's (agents, max_obs_dim)
    observations; returns (kind, [x, y], radius, (r, g, b)) per entity."""

def cli(args: Sequence[str]) -> int:
    """Run one ``mpeds`` command line in this process (``args`` without the program
    name) and return its exit code: 0, 1 when the verb failed (one line on stderr), 2
    for a usage error. ``--help`` prints and returns 0; nothing ends the Python process.
    The dataset's lineage records ``args``. The GIL is released while the verb runs;
    Ctrl-C stops it at its next progress point, writes nothing and raises
    KeyboardInterrupt (the ``mpeds`` console script stops at once)."""

class VecEnv:
    """``num_envs`` environments stepped together on the Rust core, in parallel over
    the cores for large batches, with the GIL released.

    Env b starts episode b of the random stream ``seed`` (as ``mpeds generate --seed``
    numbers them), so the same seed gives the same numbers as the CLI. An env whose
    episode ends is reset at once (auto-reset, as JaxMARL's and mpeds' ``VecEnv``).

    Observations are (num_envs, agents, max_obs_dim) float32, zero-padded where the
    agents' widths differ (tag-raw's prey sees 14 of 16). ``reset`` and ``step``
    return this object's own buffers, written again by the next call: copy what you
    keep (``obs.copy()``).
    """

    def __init__(
        self,
        env: str,
        num_envs: int,
        seed: int = 0,
        prey: Optional[Union[str, PathLike]] = None,
    ) -> None:
        """``env`` is one of ``mpeds.envs()``; ``prey`` the prey checkpoint
        ``tag-paper`` runs against (default: $MPEDS_PREY, else
        datasets/external/tag-paper-prey)."""
    def reset(
        self, seed: Optional[int] = None, *, first_episode: Optional[int] = None
    ) -> npt.NDArray[np.float32]:
        """Start every env on a new episode; returns the observations. With ``seed``,
        env b starts episode b of that stream (``first_episode=k``: episode k + b);
        without, the envs go on to episodes of the current stream none of them has
        started."""
    def step(
        self, actions: npt.ArrayLike
    ) -> Tuple[
        npt.NDArray[np.float32],
        npt.NDArray[np.float32],
        npt.NDArray[np.bool_],
        Dict[str, Any],
    ]:
        """Advance every env one step with integer ``actions`` (num_envs, agents).
        Returns (obs, rewards (num_envs, agents), dones (num_envs,), infos);
        ``infos["final_obs"]`` holds the terminal observation of the envs whose episode
        ended (and were reset), ``infos["episode"]`` the episode each env is in now.
        Wrong shapes, non-integer dtypes and actions out of range raise ValueError /
        TypeError naming the expected and the given."""
    @property
    def episodes(self) -> npt.NDArray[np.uint64]:
        """The episode each env is in now (the same array as ``infos["episode"]``)."""
    @property
    def env(self) -> str: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def agents(self) -> List[str]:
        """The controlled agents, in JaxMARL order."""
    @property
    def obs_dims(self) -> List[int]:
        """Each agent's observation width (the arrays pad to the widest)."""
    @property
    def max_obs_dim(self) -> int: ...
    @property
    def actions(self) -> List[int]:
        """Each agent's number of discrete actions."""
    @property
    def num_actions(self) -> int:
        """The most discrete actions of any agent."""
    @property
    def horizon(self) -> int:
        """Steps per episode (every episode is this long)."""
    @property
    def spec(self) -> Dict[str, Any]:
        """The spec as a dict (as ``mpeds.env_spec(env)``)."""

class Policy:
    """A Rust policy as a batched actor (recurrent state and random streams inside)."""

    @staticmethod
    def load(
        policy: str, env: Optional[str] = None, sample: bool = False, spec: Optional[str] = None
    ) -> "Policy":
        """``random`` or ``heuristic`` (with ``env=``), or a checkpoint directory (vdn
        train, vdn finetune, bc train), greedy unless ``sample=True`` (BC only);
        ``spec``: a foreign env's spec as JSON text, in place of ``env``."""
    def reset(self, num_envs: int, seed: int = 0) -> None:
        """Start ``num_envs`` episodes: env b uses episode b's stream of ``seed``."""
    def act(
        self,
        obs: npt.NDArray[np.float32],
        episode: Optional[npt.NDArray[np.uint64]] = None,
    ) -> npt.NDArray[np.int64]:
        """Actions (num_envs, agents) for ``obs`` (num_envs, agents, max_obs_dim);
        ``episode``: the VecEnv's episode numbers, so an env on a new episode starts it
        afresh with that episode's stream."""
    @property
    def name(self) -> str: ...
    @property
    def env(self) -> str: ...
    @property
    def spec(self) -> Dict[str, Any]: ...
    @property
    def sample(self) -> bool: ...

def evaluate(env: Optional[str], policy: Any, episodes: int, seed: int) -> str:
    """``mpeds eval --json`` of ``policy`` (see ``mpeds.evaluate``), as JSON text."""

def generate(
    env: Optional[str], policy: Any, episodes: int, out: str, seed: int,
    epsilon: float, source: Optional[str], force: bool,
) -> str:
    """``mpeds generate`` of ``policy`` (see ``mpeds.generate``); its summary as JSON text."""

def write_recorded(
    out: str, spec: str, obs: npt.NDArray[np.float32], actions: npt.NDArray[np.uint8],
    rewards: npt.NDArray[np.float32], final_obs: npt.NDArray[np.float32],
    source: List[str], policy: List[str], seed: List[int], args: List[str], force: bool,
) -> str:
    """The dataset of episodes recorded in Python (see ``mpeds.record``); the import
    summary as JSON text."""

class RewardModel:
    """A reward model from ``mpeds reward train`` (one network or an ensemble)."""

    @staticmethod
    def load(path: Union[str, PathLike]) -> "RewardModel": ...
    def predict(
        self, obs: npt.NDArray[np.float32], actions: npt.NDArray[np.uint8]
    ) -> Dict[str, npt.NDArray[np.float32]]:
        """Per-step rewards of whole episodes: ``obs`` (episodes, horizon, agents,
        obs_dim) float32, ``actions`` (episodes, horizon, agents) uint8, as
        ``Dataset.sequences`` gives them. Returns ``reward`` (episodes, horizon),
        ``return`` (episodes,) and, for an ensemble, ``reward_std`` and ``return_std``:
        the bits ``mpeds score`` writes."""
    @property
    def env(self) -> str: ...
    @property
    def ensemble(self) -> int: ...

class DatasetCore:
    """The Rust half of ``mpeds.Dataset``."""

    def __init__(self, path: Union[str, PathLike]) -> None: ...
    def manifest_json(self) -> str: ...
    def has_pairs(self) -> bool: ...
    def stream(self, table: str, columns: Optional[Sequence[str]] = None) -> Any:
        """An ``arrow_array_stream`` PyCapsule of ``table``."""
