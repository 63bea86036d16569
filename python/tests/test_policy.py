"""mpeds.Policy and mpeds.evaluate: the Rust policies from Python, the numbers of the CLI."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import mpeds
from conftest import ROOT

EXPERT = ROOT / "datasets/policies/spread/expert"


def cli_eval(capfd, *args):
    assert mpeds.cli(["eval", *args, "--json"]) == 0
    return json.loads(capfd.readouterr().out.strip().splitlines()[-1])


def test_evaluate_is_mpeds_eval(capfd):
    p = mpeds.Policy.load(str(EXPERT))
    assert p.env == "spread"
    ours = mpeds.evaluate(p, episodes=64, seed=3)
    assert ours == cli_eval(capfd, "--env", "spread", "--policy", str(EXPERT), "--episodes", "64", "--seed", "3")


def test_a_callable_gives_the_same_numbers():
    p = mpeds.Policy.load("heuristic", env="tag")
    rust = mpeds.evaluate(p, episodes=40, seed=1)
    q = mpeds.Policy.load("heuristic", env="tag")
    python = mpeds.evaluate(lambda obs: q.act(obs), "tag", episodes=40, seed=1)
    for key in ("return_mean", "return_std", "agents", "episodes", "seed", "env"):
        assert python[key] == rust[key], key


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
        mpeds.evaluate(lambda obs: obs, episodes=1)
    with pytest.raises(ValueError, match="not tag"):
        mpeds.evaluate(p, "tag", episodes=1)
