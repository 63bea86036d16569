"""mpeds from Python: the Multi-Agent Particle Environment, datasets of multi-agent
trajectories, preferences and reward models, on a Rust core.

>>> import mpeds, numpy as np
>>> env = mpeds.VecEnv("spread", num_envs=64, seed=0)
>>> obs = env.reset()                        # (64, 3, 18) float32
>>> actions = np.zeros((64, 3), dtype=np.int64)
>>> obs, rewards, dones, infos = env.step(actions)

``mpeds.Policy.load(dir)`` acts like the Rust policies; ``mpeds.evaluate(env, policy)``
and ``mpeds.generate(env, policy, episodes, out)`` are ``mpeds eval`` and ``mpeds
generate`` for them and for any Python policy; ``mpeds.RewardModel.load(dir)``
predicts rewards as ``mpeds score`` does; ``mpeds.Dataset(dir)`` opens a dataset (its tables as pyarrow tables or Arrow
streams, its episodes as numpy batches); ``mpeds.cli([...])`` runs any verb of the
``mpeds`` command in process; ``mpeds.pettingzoo.parallel_env(env)`` is a PettingZoo
``ParallelEnv``; ``mpeds.record(env, policy, episodes, out)`` writes a dataset from
any PettingZoo ``ParallelEnv`` (MPE2, your own game), and ``mpeds.evaluate`` runs a
policy in one. Guide: docs/python.md.
"""

from ._mpeds import Error, Policy, RewardModel, VecEnv, __version__, cli, env_spec, envs
from .dataset import Dataset, TableStream
from .evaluate import evaluate, generate
from .record import record, spec_of

__all__ = [
    "Dataset", "Error", "Policy", "RewardModel", "TableStream", "VecEnv",
    "cli", "env_spec", "envs", "evaluate", "generate", "record", "spec_of", "__version__",
]


def _console() -> None:
    """The ``mpeds`` command that ``pip install`` puts on the PATH."""
    import signal
    import sys

    # As the native binary: Ctrl-C ends the process at once (every verb writes its
    # outputs to a temporary path and renames them into place, so nothing is lost), and
    # so does a closed pipe (`mpeds inspect DIR | head`).
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    sys.exit(cli(sys.argv[1:]))
