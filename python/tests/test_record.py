"""mpeds.record and mpeds.evaluate on PettingZoo envs mpeds does not simulate: MPE2's
speaker-listener (heterogeneous: 3 and 5 actions), and small fakes for the refusals."""

import json

import numpy as np
import pytest

import mpeds

mpe2 = pytest.importorskip("mpe2", reason="pip install mpe2 (in python[test])")
from gymnasium import spaces  # noqa: E402
from mpe2 import simple_speaker_listener_v4  # noqa: E402


def speaker_listener():
    return simple_speaker_listener_v4.parallel_env()


def scripted(obs):
    """The speaker names the goal's colour; the listener walks to the named landmark."""
    out = np.zeros((obs.shape[0], 2), dtype=np.int64)
    for b, (speaker, listener) in enumerate(obs):
        out[b, 0] = int(np.argmax(speaker[:3]))
        heard = int(np.argmax(listener[8:11])) if listener[8:11].any() else 0
        dx, dy = listener[2 + 2 * heard], listener[3 + 2 * heard]
        out[b, 1] = (2 if dx > 0 else 1) if abs(dx) >= abs(dy) else (4 if dy > 0 else 3)
    return out


def test_the_spec_is_read_from_the_spaces():
    spec = mpeds.spec_of(speaker_listener())
    assert spec["name"] == "simple_speaker_listener_v4"
    assert spec["agents"] == ["speaker_0", "listener_0"]
    assert spec["obs_dims"] == [3, 11]
    assert spec["actions"] == [3, 5]


def test_record_writes_a_dataset_every_verb_reads_and_is_deterministic(workdir):
    s = mpeds.record(speaker_listener(), "random", episodes=12, out="a", seed=3, epsilon=0.2)
    assert (s["episodes"], s["steps"]) == (12, 12 * 25)
    mpeds.record(speaker_listener(), "random", episodes=12, out="b", seed=3, epsilon=0.2)
    for table in ("steps.parquet", "episodes.parquet"):
        assert (workdir / "a" / table).read_bytes() == (workdir / "b" / table).read_bytes()
    env = json.loads((workdir / "a" / "manifest.json").read_text())["env"]
    assert (env["actions"], env["episode_len"], env["obs_dims"]) == ([3, 5], 25, [3, 11])
    ds = mpeds.Dataset("a")
    assert ds.manifest["lineage"][0]["verb"] == "record"
    assert mpeds.cli(["verify", "a"]) == 0


def test_the_loop_on_foreign_data_ends_in_a_policy_evaluated_in_that_env(workdir):
    env = speaker_listener()
    mpeds.record(env, scripted, episodes=60, out="ds", seed=0, epsilon=0.1, source="scripted")
    mpeds.record(env, "random", episodes=60, out="rnd", seed=100, source="random")
    steps = [
        ["concat", "ds", "rnd", "-o", "mix"],
        ["label", "mix", "--pairs-per-episode", "10", "--seed", "0"],
        ["reward", "train", "mix", "--max-updates", "300", "-o", "rm"],
        ["score", "--reward-model", "rm", "mix"],
        ["filter", "mix", "--ratio", "0.5", "-o", "best"],
        ["bc", "train", "best", "--epochs", "20", "-o", "bc"],
    ]
    for args in steps:
        assert mpeds.cli(args) == 0, args
    bc = mpeds.evaluate(env, "bc", episodes=40)
    rnd = mpeds.evaluate(env, "random", episodes=40)
    assert bc["env"] == "simple_speaker_listener_v4"
    assert [a["agent"] for a in bc["agents"]] == ["speaker_0", "listener_0"]
    # The filtered BC imitates the scripted pair: far better than random.
    assert bc["return_mean"] > rnd["return_mean"] + 10, (bc, rnd)
    policy = mpeds.Policy.load("bc")
    assert policy.spec["actions"] == [3, 5]


def test_evaluate_takes_python_policies_and_mpeds_policies_for_builtins_refuse():
    env = speaker_listener()
    r = mpeds.evaluate(env, scripted, episodes=10)
    assert r["episodes"] == 10 and r["policy"] == "scripted"
    with pytest.raises(mpeds.Error, match="the policy is for spread"):
        mpeds.evaluate(env, mpeds.Policy.load("random", env="spread"), episodes=1)
    with pytest.raises(mpeds.Error, match="out of range 0..3"):
        mpeds.evaluate(env, lambda obs: np.full((1, 2), 4), episodes=1)


class Fake:
    """A two-agent ParallelEnv whose episode lengths, action spaces and agent set the
    test chooses."""

    metadata = {"name": "fake"}

    def __init__(self, lengths=(5,), action_space=None, drop_at=None):
        self.possible_agents = ["a", "b"]
        self.lengths, self.drop_at = list(lengths), drop_at
        self._action = action_space or spaces.Discrete(2)
        self._k = -1

    def observation_space(self, agent):
        return spaces.Box(-1, 1, (2,), np.float32)

    def action_space(self, agent):
        return self._action

    def reset(self, seed=None, options=None):
        self._k += 1
        self._t = 0
        self.agents = list(self.possible_agents)
        return {a: np.zeros(2, np.float32) for a in self.agents}, {}

    def step(self, actions):
        self._t += 1
        length = self.lengths[min(self._k, len(self.lengths) - 1)]
        done = self._t >= length
        obs = {a: np.full(2, self._t / 10, np.float32) for a in self.agents}
        if self.drop_at == self._t:
            obs.pop("b")
        out = (obs, {a: 1.0 for a in self.agents}, {a: False for a in self.agents},
               {a: done for a in self.agents}, {a: {} for a in self.agents})
        if done:
            self.agents = []
        return out


def test_what_mpeds_cannot_hold_is_refused_with_the_reason(workdir):
    with pytest.raises(mpeds.Error, match="episode 1 is 4 steps long, the first was 5"):
        mpeds.record(Fake(lengths=(5, 4)), "random", episodes=3, out="x")
    with pytest.raises(mpeds.Error, match="not Discrete"):
        mpeds.record(Fake(action_space=spaces.Box(-1, 1, (2,))), "random", episodes=1, out="x")
    with pytest.raises(mpeds.Error, match="agent b has no observation at step 2"):
        mpeds.record(Fake(drop_at=2), "random", episodes=1, out="x")
    assert not (workdir / "x").exists()
    s = mpeds.record(Fake(), "random", episodes=2, out="x")
    assert (s["env"], s["steps"]) == ("fake", 10)
