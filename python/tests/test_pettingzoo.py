"""mpeds.pettingzoo: PettingZoo's own API test, and the same episodes as VecEnv."""

import numpy as np
import pytest

pettingzoo = pytest.importorskip("pettingzoo", reason="the pettingzoo extra is not installed")
from pettingzoo.test import parallel_api_test  # noqa: E402

import mpeds  # noqa: E402
from mpeds.pettingzoo import parallel_env  # noqa: E402


@pytest.mark.parametrize("name", ["spread", "reference", "tag", "tag-raw", "simple", "push", "adversary", "crypto",
                                  "speaker-listener"])
def test_parallel_api(name):
    parallel_api_test(parallel_env(name, seed=0), num_cycles=60)


def test_spaces_are_each_agents_own():
    env = parallel_env("tag-raw")
    widths = [env.observation_space(a).shape[0] for a in env.possible_agents]
    assert widths == mpeds.env_spec("tag-raw")["obs_dims"]
    assert env.action_space(env.possible_agents[0]).n == 5


def test_truncated_at_the_horizon_with_the_terminal_observation():
    env = parallel_env("spread")
    vec = mpeds.VecEnv("spread", 1, seed=4)
    obs, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs["agent_0"], vec.reset(seed=4)[0, 0])
    steps = 0
    while env.agents:
        obs, rewards, terms, truncs, _ = env.step({a: 1 for a in env.agents})
        _, vr, vd, vinfo = vec.step(np.ones((1, 3), dtype=np.int64))
        steps += 1
        assert rewards["agent_1"] == vr[0, 1]
        assert not any(terms.values())
    assert steps == 26 and all(truncs.values())
    np.testing.assert_array_equal(obs["agent_2"], vinfo["final_obs"][0, 2])
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: 0 for a in env.possible_agents})


def test_reset_without_seed_moves_to_the_next_episode():
    env = parallel_env("spread", seed=7)
    first, _ = env.reset()
    second, _ = env.reset()
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(first["agent_0"], again["agent_0"])
    np.testing.assert_array_equal(second["agent_0"], mpeds.VecEnv("spread", 2, seed=7).reset(seed=7)[1, 0])


def test_episodes_follow_one_another_as_in_generate():
    env = parallel_env("spread", seed=3)
    vec = mpeds.VecEnv("spread", 3, seed=3).reset(seed=3)
    for k in range(3):
        obs, _ = env.reset() if k else env.reset(seed=3)
        np.testing.assert_array_equal(obs["agent_1"], vec[k, 1])
        while env.agents:
            env.step({a: 0 for a in env.agents})


def test_rgb_array_draws_the_scene():
    env = parallel_env("spread", render_mode="rgb_array")
    assert parallel_env("spread").render() is None
    obs, _ = env.reset(seed=2)
    img = env.render()
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    # agent_0 observes its own position at obs[2:4]: its pixel has the agent colour
    x, y = obs["agent_0"][2:4]
    col, row = int((x + 1.5) / 3 * 400), int((1.5 - y) / 3 * 400)
    assert tuple(img[row, col]) == (115, 243, 115)
    assert (img == 255).all(axis=2).mean() > 0.5, "mostly background"
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env("spread", render_mode="human")
    for name in mpeds.envs():
        if name != "tag-paper":
            e = parallel_env(name, render_mode="rgb_array")
            e.reset(seed=0)
            assert e.render().shape == (400, 400, 3), name
