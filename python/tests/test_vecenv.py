"""mpeds.VecEnv: shapes, buffers, errors, the GIL, and the same numbers as the CLI."""

import threading
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

import mpeds
from conftest import needs_prey

SIMULATED = ["spread", "reference", "tag", "tag-raw", "simple", "push", "adversary", "crypto",
             "speaker-listener", "spread:2", "spread:8", "world-comm"]


def test_envs_lists_every_env():
    assert mpeds.envs() == ["spread", "reference", "tag", "tag-raw", "tag-paper",
                            "simple", "push", "adversary", "crypto", "speaker-listener",
                            "spread:2", "spread:4", "spread:5", "spread:6", "spread:7", "spread:8",
                            "world-comm"]


@pytest.mark.parametrize("name", SIMULATED)
def test_shapes_and_dtypes(name):
    env = mpeds.VecEnv(name, 4, seed=1)
    spec = mpeds.env_spec(name)
    assert env.spec == spec
    n, d = len(spec["agents"]), max(spec["obs_dims"])
    assert (env.num_envs, env.max_obs_dim, env.horizon) == (4, d, 26)
    obs = env.reset(seed=1)
    assert obs.shape == (4, n, d) and obs.dtype == np.float32
    obs, rewards, dones, infos = env.step(np.zeros((4, n), dtype=np.int64))
    assert obs.shape == (4, n, d) and obs.dtype == np.float32
    assert rewards.shape == (4, n) and rewards.dtype == np.float32
    assert dones.shape == (4,) and dones.dtype == np.bool_
    assert infos["final_obs"].shape == (4, n, d)
    assert list(infos["episode"]) == [0, 1, 2, 3]


def test_padding_is_zero_where_widths_differ():
    env = mpeds.VecEnv("tag-raw", 3, seed=0)
    dims = env.obs_dims
    assert len(set(dims)) > 1, "tag-raw's prey sees fewer features than the adversaries"
    obs = env.reset(seed=0)
    for i, w in enumerate(dims):
        assert np.all(obs[:, i, w:] == 0.0)
        assert np.any(obs[:, i, :w] != 0.0)


def test_episodes_end_at_the_horizon_and_auto_reset():
    env = mpeds.VecEnv("spread", 5, seed=3)
    env.reset(seed=3)
    actions = np.ones((5, 3), dtype=np.int32)
    for t in range(env.horizon):
        obs, rewards, dones, infos = env.step(actions)
        if t < env.horizon - 1:
            assert not dones.any()
    assert dones.all()
    assert list(infos["episode"]) == [5, 6, 7, 8, 9]
    fresh = mpeds.VecEnv("spread", 10, seed=3).reset(seed=3)
    # After the auto-reset env b is in episode 5 + b: the same start as a fresh batch's.
    np.testing.assert_array_equal(obs, fresh[5:])
    assert not np.array_equal(infos["final_obs"], obs)


def test_buffers_are_reused():
    env = mpeds.VecEnv("spread", 2)
    obs0 = env.reset(seed=0)
    before = obs0.copy()
    obs1, *_ = env.step(np.zeros((2, 3), dtype=np.int64))
    assert obs1 is obs0, "step writes the same array reset returned"
    assert not np.array_equal(before, obs1)


def test_same_seed_same_episodes_and_reset_without_seed_moves_on():
    a = mpeds.VecEnv("tag", 4, seed=9)
    b = mpeds.VecEnv("tag", 4, seed=9)
    np.testing.assert_array_equal(a.reset(seed=9), b.reset(seed=9))
    first = a.reset(seed=9).copy()
    nxt = a.reset()
    assert not np.array_equal(first, nxt)
    np.testing.assert_array_equal(nxt, mpeds.VecEnv("tag", 8, seed=9).reset(seed=9)[4:])


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.uint8, np.int16, np.uint64])
def test_every_integer_dtype_is_taken(dtype):
    env = mpeds.VecEnv("spread", 2, seed=0)
    ref = mpeds.VecEnv("spread", 2, seed=0)
    acts = np.array([[0, 1, 2], [3, 4, 0]])
    np.testing.assert_array_equal(env.step(acts.astype(dtype))[0], ref.step(acts)[0])


def test_lists_are_taken():
    env = mpeds.VecEnv("spread", 1, seed=0)
    obs, *_ = env.step([[1, 2, 3]])
    assert obs.shape == (1, 3, 18)


def test_bad_actions_raise():
    env = mpeds.VecEnv("spread", 2)
    with pytest.raises(ValueError, match=r"shape \(num_envs, agents\) = \(2, 3\), got \(6,\)"):
        env.step(np.zeros(6, dtype=np.int64))
    with pytest.raises(ValueError, match="action 5 of env 1, agent 2 is out of range 0..5"):
        env.step(np.array([[0, 0, 0], [0, 0, 5]]))
    with pytest.raises(ValueError, match="out of range"):
        env.step(np.array([[0, 0, 0], [0, -1, 0]]))
    with pytest.raises(TypeError, match="must be integers"):
        env.step(np.zeros((2, 3), dtype=np.float32))
    # A refused step changes nothing.
    obs, *_ = env.step(np.zeros((2, 3), dtype=np.int64))
    np.testing.assert_array_equal(
        obs, mpeds.VecEnv("spread", 2).step(np.zeros((2, 3), dtype=np.int64))[0]
    )


def test_bad_constructor_arguments_raise():
    with pytest.raises(mpeds.Error, match="unknown env 'sprad'"):
        mpeds.VecEnv("sprad", 2)
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        mpeds.VecEnv("spread", 0)
    assert issubclass(mpeds.Error, ValueError)


def test_tag_paper_without_its_prey_is_one_clear_error(tmp_path):
    with pytest.raises(mpeds.Error, match="prey"):
        mpeds.VecEnv("tag-paper", 2, prey=str(tmp_path / "missing"))


@needs_prey
def test_tag_paper_steps():
    env = mpeds.VecEnv("tag-paper", 2, seed=0)
    obs, rewards, dones, infos = env.step(np.zeros((2, len(env.agents)), dtype=np.int64))
    assert obs.shape[0] == 2 and np.isfinite(rewards).all()


def test_step_releases_the_gil():
    """A Python thread keeps running while another is inside `step`.

    The ticker sleeps between ticks, so it needs the GIL back after every tick: if
    `step` held the GIL, the ticker could tick at most about once per call (when the
    interpreter forces a switch after the call), not dozens of times.
    """
    env = mpeds.VecEnv("spread", 200_000, seed=0)
    actions = np.zeros((200_000, 3), dtype=np.int64)
    ticks, stop = [0], threading.Event()

    def ticker():
        while not stop.is_set():
            ticks[0] += 1
            time.sleep(0.0001)

    thread = threading.Thread(target=ticker)
    thread.start()
    try:
        calls, inside = 10, 0
        for _ in range(calls):
            before = ticks[0]
            env.step(actions)
            inside += ticks[0] - before
    finally:
        stop.set()
        thread.join()
    assert inside > 5 * calls, f"{inside} ticks in {calls} steps: step holds the GIL"


def test_threads_give_the_same_numbers_as_one():
    def run(k, out):
        env = mpeds.VecEnv("spread", 512, seed=k)
        rng = np.random.default_rng(k)
        total = np.zeros((512, 3), dtype=np.float64)
        for _ in range(52):
            _, r, _, _ = env.step(rng.integers(0, 5, size=(512, 3)))
            total += r
        out[k] = total

    together, alone = {}, {}
    threads = [threading.Thread(target=run, args=(k, together)) for k in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in (1, 2):
        run(k, alone)
        np.testing.assert_array_equal(together[k], alone[k])


@pytest.mark.parametrize("name", ["spread", "reference", "tag-raw", "push", "adversary", "crypto"])
def test_same_numbers_as_mpeds_generate(workdir, name):
    """Replaying a dataset's actions in VecEnv gives its observations and rewards bit for bit."""
    episodes, seed = 6, 5
    code = mpeds.cli(["generate", "--env", name, "--policy", "random", "--episodes",
                      str(episodes), "--seed", str(seed), "-o", "d"])
    assert code == 0
    steps = pq.read_table(workdir / "d" / "steps.parquet").to_pydict()
    env = mpeds.VecEnv(name, episodes, seed=seed)
    n, h = len(env.agents), env.horizon
    obs_rec = np.array(steps["obs"], dtype=np.float32).reshape(episodes, h, n, -1)
    act_rec = np.array(steps["action"], dtype=np.int64).reshape(episodes, h, n)
    rew_rec = np.array(steps["true_agent_reward"], dtype=np.float32).reshape(episodes, h, n)
    obs = env.reset(seed=seed)
    width = obs_rec.shape[-1]
    for t in range(h):
        np.testing.assert_array_equal(obs[:, :, :width], obs_rec[:, t])
        obs, rewards, dones, _ = env.step(act_rec[:, t])
        np.testing.assert_array_equal(rewards, rew_rec[:, t])
    assert dones.all()
