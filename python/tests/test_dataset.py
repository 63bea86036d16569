"""mpeds.Dataset: the CLI's checks, Arrow tables without a copy, batches of episodes."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import mpeds


@pytest.fixture
def dataset(workdir):
    assert mpeds.cli(["generate", "--env", "tag-raw", "--policy", "random", "--episodes",
                      "10", "--seed", "3", "-o", "d"]) == 0
    return workdir / "d"


def test_what_it_is(dataset):
    ds = mpeds.Dataset(dataset)
    assert len(ds) == 10 and ds.horizon == 26
    assert ds.spec["name"] == "tag-raw"
    assert ds.spec["obs_dims"] == mpeds.env_spec("tag-raw")["obs_dims"]
    assert ds.manifest["counts"]["steps"] == 260
    assert not ds.has_pairs
    assert "10 episodes" in repr(ds)


def test_tables_are_the_parquet_files(dataset):
    ds = mpeds.Dataset(dataset)
    steps = ds.steps()
    assert isinstance(steps, pa.Table)
    on_disk = pq.read_table(dataset / "steps.parquet")
    assert steps.num_rows == 260
    for name in ["episode", "t", "obs", "action", "true_reward"]:
        assert steps.column(name).to_pylist() == on_disk.column(name).to_pylist()
    assert ds.episodes(["episode", "true_return"]).column_names == ["episode", "true_return"]


def test_polars_takes_the_stream(dataset):
    pl = pytest.importorskip("polars", reason="the polars extra is not installed")
    df = pl.DataFrame(mpeds.Dataset(dataset).stream("episodes"))
    assert df.height == 10 and "true_return" in df.columns


def test_a_changed_table_raises_the_clis_message(dataset, capfd):
    table = pq.read_table(dataset / "episodes.parquet")
    pq.write_table(table.slice(0, 9), dataset / "episodes.parquet")
    with pytest.raises(mpeds.Error) as raised:
        mpeds.Dataset(dataset)
    assert "episodes.parquet" in str(raised.value)
    assert "changed since the manifest was written" in str(raised.value)
    capfd.readouterr()
    assert mpeds.cli(["card", str(dataset)]) == 1
    assert capfd.readouterr().err.strip() == f"mpeds: error: {raised.value}"


def test_not_a_dataset_raises(workdir):
    with pytest.raises(mpeds.Error, match="not a dataset directory"):
        mpeds.Dataset(workdir / "nowhere")


def test_bad_requests_raise(dataset):
    ds = mpeds.Dataset(dataset)
    with pytest.raises(mpeds.Error, match="no pairs yet"):
        ds.pairs()
    with pytest.raises(mpeds.Error, match=r"steps.parquet: no column \"reward\""):
        ds.steps(["reward"])
    with pytest.raises(ValueError, match="unknown table"):
        ds.stream("moves")


def test_pairs_after_label(dataset):
    assert mpeds.cli(["label", str(dataset), "--pairs-per-episode", "2", "--seed", "1"]) == 0
    ds = mpeds.Dataset(dataset)
    pairs = ds.pairs()
    assert pairs.num_rows == ds.manifest["counts"]["pairs"] > 0


def test_sequences_shapes_and_values(dataset):
    ds = mpeds.Dataset(dataset)
    agents, width = len(ds.spec["agents"]), ds.spec["obs_dim"]
    batches = list(ds.sequences(4))
    assert [len(b["episode"]) for b in batches] == [4, 4, 2]
    first = batches[0]
    assert set(first) == {"obs", "action", "episode"}, "no ground truth unless asked for"
    assert first["obs"].shape == (4, 26, agents, width) and first["obs"].dtype == np.float32
    assert first["action"].shape == (4, 26, agents)
    steps = pq.read_table(dataset / "steps.parquet")
    obs = np.array(steps.column("obs").to_pylist(), dtype=np.float32).reshape(10, 26, agents, width)
    np.testing.assert_array_equal(np.concatenate([b["obs"] for b in batches]), obs)
    ids = pq.read_table(dataset / "episodes.parquet").column("episode").to_pylist()
    assert np.concatenate([b["episode"] for b in batches]).tolist() == ids


def test_sequences_shuffled_by_seed(dataset):
    ds = mpeds.Dataset(dataset)
    cols = ["obs", "true_reward", "true_agent_reward"]
    a = list(ds.sequences(3, seed=7, columns=cols))
    b = list(ds.sequences(3, seed=7, columns=cols))
    c = list(ds.sequences(3, seed=8, columns=cols))
    order = lambda bs: np.concatenate([x["episode"] for x in bs]).tolist()
    assert order(a) == order(b) != order(c)
    assert sorted(order(a)) == sorted(order(list(ds.sequences(3))))
    assert a[0]["true_reward"].shape == (3, 26)
    assert a[0]["true_agent_reward"].shape == (3, 26, len(ds.spec["agents"]))
    with pytest.raises(ValueError, match="at least 1"):
        next(ds.sequences(0))


def test_tables_arrive_without_a_copy(workdir):
    """pyarrow allocates nothing for the table: its buffers are the ones Rust decoded."""
    assert mpeds.cli(["generate", "--env", "spread", "--policy", "random", "--episodes",
                      "300", "--seed", "0", "-o", "big"]) == 0
    ds = mpeds.Dataset("big")
    before = pa.total_allocated_bytes()
    steps = ds.steps()
    grown = pa.total_allocated_bytes() - before
    assert steps.nbytes > 1_000_000
    assert grown < steps.nbytes / 100, f"pyarrow allocated {grown} bytes for {steps.nbytes}"
    # Reading the file with pyarrow itself allocates the table in pyarrow's pool.
    before = pa.total_allocated_bytes()
    copy = pq.read_table(workdir / "big/steps.parquet")
    assert pa.total_allocated_bytes() - before > steps.nbytes / 2
    del copy
