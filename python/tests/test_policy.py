"""mpeds.Policy, evaluate and generate: the Rust policies and Python ones, the CLI's numbers."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import mpeds
from conftest import ROOT

EXPERT = ROOT / "datasets/policies/spread/expert"


def cli_json(capfd, *args):
    capfd.readouterr()
    assert mpeds.cli([*args, "--json"]) == 0
    return json.loads(capfd.readouterr().out.strip().splitlines()[-1])


def test_evaluate_is_mpeds_eval(capfd):
    p = mpeds.Policy.load(str(EXPERT))
    assert p.env == "spread"
    ours = mpeds.evaluate("spread", p, episodes=64, seed=3)
    assert ours == cli_json(capfd, "eval", "--env", "spread", "--policy", str(EXPERT),
                            "--episodes", "64", "--seed", "3")
    assert mpeds.evaluate(None, p, episodes=64, seed=3) == ours


def test_a_callable_gives_the_same_numbers():
    rust = mpeds.evaluate("tag", mpeds.Policy.load("heuristic", env="tag"), episodes=1100, seed=1)
    q = mpeds.Policy.load("heuristic", env="tag")

    def heuristic(obs):
        q.reset(obs.shape[0])
        return q.act(obs)

    python = mpeds.evaluate("tag", heuristic, episodes=1100, seed=1)
    assert python["policy"] == "heuristic"
    for key in ("return_mean", "return_std", "agents", "episodes", "seed", "env"):
        assert python[key] == rust[key], key


def test_an_object_with_reset_and_act_is_reset_per_block():
    class Counting:
        def __init__(self):
            self.resets, self.calls = [], 0

        def reset(self, num_envs):
            self.resets.append(num_envs)

        def act(self, obs):
            self.calls += 1
            return np.zeros(obs.shape[:2], dtype=np.int32)

    c = Counting()
    r = mpeds.evaluate("spread", c, episodes=1500, seed=0)
    assert c.resets == [1024, 476] and c.calls == 2 * 26
    assert r["policy"] == "Counting" and r["episodes"] == 1500


def test_a_python_policys_error_is_raised_as_itself(workdir):
    def broken(obs):
        raise KeyError("no such layer")

    with pytest.raises(KeyError, match="no such layer"):
        mpeds.evaluate("spread", broken, episodes=4)
    with pytest.raises(ValueError, match=r"shape \[4, 2\], expected \(4, 3\)"):
        mpeds.evaluate("spread", lambda obs: np.zeros((4, 2), dtype=int), episodes=4)
    with pytest.raises(ValueError, match="action 7 for env 0, agent 0: out of range 0..5"):
        mpeds.evaluate("spread", lambda obs: np.full((4, 3), 7), episodes=4)
    with pytest.raises(KeyError):
        mpeds.generate("spread", broken, episodes=4, out="d")
    assert not (workdir / "d").exists(), "a failed generate leaves nothing behind"


def test_generate_writes_the_clis_bytes(workdir):
    assert mpeds.cli(["generate", "--env", "spread", "--policy", str(EXPERT), "--episodes",
                      "40", "--seed", "6", "--epsilon", "0.2", "-o", "cli"]) == 0
    summary = mpeds.generate("spread", mpeds.Policy.load(str(EXPERT)), 40, "py", seed=6, epsilon=0.2,
                             source=str(EXPERT))
    assert summary["episodes"] == 40
    for table in ("steps.parquet", "episodes.parquet"):
        assert (workdir / "cli" / table).read_bytes() == (workdir / "py" / table).read_bytes(), table
    assert mpeds.cli(["verify", "py"]) == 0
    lineage = json.loads((workdir / "py/manifest.json").read_text())["lineage"]
    assert lineage[-1]["args"][0] == "mpeds.generate"


def test_generate_from_a_callable_records_its_source(workdir):
    rng = np.random.default_rng(0)
    mpeds.generate("reference", lambda obs: rng.integers(0, 50, size=obs.shape[:2]), 12, "d",
                   source="my-jax-policy")
    ds = mpeds.Dataset("d")
    assert ds.manifest["composition"] == {"my-jax-policy": 12}
    assert "source=my-jax-policy" in ds.manifest["lineage"][-1]["args"]
    assert set(ds.episodes(["source"]).column("source").to_pylist()) == {"my-jax-policy"}


def test_a_random_policy_draws_what_generate_recorded(workdir):
    assert mpeds.cli(["generate", "--env", "reference", "--policy", "random", "--episodes", "5",
                      "--seed", "8", "-o", "d"]) == 0
    recorded = np.array(pq.read_table(workdir / "d/steps.parquet").column("action").to_pylist())
    recorded = recorded.reshape(5, 26, -1)
    env = mpeds.VecEnv("reference", 5, seed=8)
    p = mpeds.Policy.load("random", env="reference")
    p.reset(5, seed=8)
    obs = env.reset(seed=8)
    for t in range(26):
        a = p.act(obs, episode=env.episodes)
        assert a.dtype == np.int64 and a.shape == (5, 2)
        np.testing.assert_array_equal(a, recorded[:, t])
        obs, *_ = env.step(a)
    # The envs moved on to episodes 5..9: the policy switches to their streams.
    assert env.episodes.tolist() == [5, 6, 7, 8, 9]
    assert p.act(obs, episode=env.episodes).shape == (5, 2)


def test_bad_loads_and_calls_raise():
    with pytest.raises(ValueError, match="give env="):
        mpeds.Policy.load("random")
    with pytest.raises(mpeds.Error, match="unknown policy 'bogus'"):
        mpeds.Policy.load("bogus", env="spread")
    with pytest.raises(mpeds.Error, match="acts greedily"):
        mpeds.Policy.load(str(EXPERT), sample=True)
    p = mpeds.Policy.load("heuristic", env="spread")
    with pytest.raises(ValueError, match=r"shape \(num_envs, 3, 18\)"):
        p.act(np.zeros((2, 3, 17), dtype=np.float32))
    with pytest.raises(ValueError, match="float32"):
        p.act(np.zeros((2, 3, 18), dtype=np.float64))
    p.reset(2)
    with pytest.raises(ValueError, match="reset for 2"):
        p.act(np.zeros((3, 3, 18), dtype=np.float32))
    with pytest.raises(ValueError, match="name the env"):
        mpeds.evaluate(None, lambda obs: obs, episodes=1)
    with pytest.raises(ValueError, match="not tag"):
        mpeds.evaluate("tag", p, episodes=1)
    with pytest.raises(ValueError, match="epsilon must be in"):
        mpeds.generate("spread", p, 1, "x", epsilon=2.0)
