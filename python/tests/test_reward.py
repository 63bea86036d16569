"""mpeds.RewardModel: the bits `mpeds score` writes, from numpy arrays."""

import numpy as np
import pyarrow.parquet as pq
import pytest

import mpeds


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    root = tmp_path_factory.mktemp("rm")
    d, m = str(root / "d"), str(root / "m")
    assert mpeds.cli(["generate", "--env", "spread", "--policy", "random", "--episodes", "64",
                      "--seed", "2", "-o", d]) == 0
    assert mpeds.cli(["label", d, "--pairs-per-episode", "4", "--seed", "1"]) == 0
    assert mpeds.cli(["reward", "train", d, "-o", m, "--ensemble", "2", "--max-updates", "20",
                      "--seed", "3"]) == 0
    assert mpeds.cli(["score", d, "--reward-model", m]) == 0
    return d, m


def test_predict_gives_the_bits_of_score(scored):
    d, m = scored
    model = mpeds.RewardModel.load(m)
    assert model.env == "spread" and model.ensemble == 2
    ds = mpeds.Dataset(d)
    batch = next(ds.sequences(len(ds)))
    out = model.predict(batch["obs"], batch["action"])
    steps = pq.read_table(f"{d}/steps.parquet")
    episodes = pq.read_table(f"{d}/episodes.parquet")
    want = np.array(steps.column("pred_reward").to_pylist(), dtype=np.float32).reshape(64, 26)
    assert out["reward"].dtype == np.float32 and out["reward"].shape == (64, 26)
    assert out["reward"].tobytes() == want.tobytes()
    want_std = np.array(steps.column("pred_reward_std").to_pylist(), dtype=np.float32).reshape(64, 26)
    assert out["reward_std"].tobytes() == want_std.tobytes()
    want_ret = np.array(episodes.column("pred_return").to_pylist(), dtype=np.float32)
    assert out["return"].tobytes() == want_ret.tobytes()
    # A few episodes on their own: the same bits as within the whole table.
    few = model.predict(batch["obs"][5:8].copy(), batch["action"][5:8].copy())
    assert few["reward"].tobytes() == want[5:8].tobytes()


def test_bad_inputs_raise(scored):
    _, m = scored
    model = mpeds.RewardModel.load(m)
    with pytest.raises(ValueError, match=r"obs must have shape \(episodes, 26, 3, 18\)"):
        model.predict(np.zeros((2, 25, 3, 18), np.float32), np.zeros((2, 25, 3), np.uint8))
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 26, 3\)"):
        model.predict(np.zeros((2, 26, 3, 18), np.float32), np.zeros((2, 26, 2), np.uint8))
    with pytest.raises(mpeds.Error, match="out of range"):
        model.predict(np.zeros((1, 26, 3, 18), np.float32), np.full((1, 26, 3), 9, np.uint8))
    with pytest.raises(mpeds.Error, match="nowhere"):
        mpeds.RewardModel.load("nowhere")
