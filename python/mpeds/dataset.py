"""``mpeds.Dataset``: a dataset directory, checked as the CLI checks it, read as Arrow."""

from __future__ import annotations

import json
import os
from typing import Dict, Iterator, Optional, Sequence

import numpy as np

from ._mpeds import DatasetCore

TABLES = ("steps", "episodes", "pairs")
# The steps columns `sequences` gives unless told otherwise: what a learner may see.
# The true_* columns are ground truth: ask for them by name, for evaluation only.
DEFAULT_COLUMNS = ("obs", "action")


class TableStream:
    """One table of a dataset as an Arrow C stream (``__arrow_c_stream__``).

    polars (``pl.DataFrame(stream)``), pyarrow (``pa.table(stream)``) and DuckDB take it
    directly; each consumer gets the buffers Rust decoded from the Parquet file, not a
    copy.
    """

    def __init__(self, core: DatasetCore, table: str, columns: Optional[Sequence[str]]):
        self._core, self._table = core, table
        self._columns = None if columns is None else list(columns)

    def __arrow_c_stream__(self, requested_schema=None):
        return self._core.stream(self._table, self._columns)

    def __repr__(self) -> str:
        return f"TableStream({self._table!r}, columns={self._columns!r})"


class Dataset:
    """A dataset directory (``manifest.json``, ``episodes.parquet``, ``steps.parquet``,
    and ``pairs.parquet`` once labelled).

    Opening it checks every table against the manifest's hashes and row counts, as
    every verb does: a table changed outside mpeds raises ``mpeds.Error`` with the
    CLI's message.
    """

    def __init__(self, path: "str | os.PathLike[str]"):
        self.path = os.fspath(path)
        self._core = DatasetCore(self.path)
        self.manifest: dict = json.loads(self._core.manifest_json())

    # ---- what it is -------------------------------------------------------------

    @property
    def spec(self) -> dict:
        """The env's spec as the manifest records it: name, agents, obs_dims, obs_dim
        (the padded width of ``obs``), num_actions, episode_len."""
        return dict(self.manifest["env"])

    @property
    def horizon(self) -> int:
        return int(self.manifest["env"]["episode_len"])

    def __len__(self) -> int:
        """The number of episodes."""
        return int(self.manifest["counts"]["episodes"])

    @property
    def has_pairs(self) -> bool:
        return self._core.has_pairs()

    def __repr__(self) -> str:
        pairs = self.manifest["counts"].get("pairs")
        tail = f", {pairs} pairs" if pairs is not None else ""
        return f"Dataset({self.path!r}: {self.spec['name']}, {len(self)} episodes{tail})"

    # ---- the tables -------------------------------------------------------------

    def stream(self, table: str, columns: Optional[Sequence[str]] = None) -> TableStream:
        """``table`` (steps, episodes or pairs) as an Arrow C stream, for polars or DuckDB."""
        if table not in TABLES:
            raise ValueError(f"unknown table {table!r}: steps, episodes or pairs")
        return TableStream(self._core, table, columns)

    def _table(self, table: str, columns: Optional[Sequence[str]]):
        try:
            import pyarrow as pa
        except ImportError as e:
            raise ImportError("Dataset tables need pyarrow: pip install pyarrow") from e
        return pa.RecordBatchReader.from_stream(self.stream(table, columns)).read_all()

    def steps(self, columns: Optional[Sequence[str]] = None):
        """steps.parquet as a ``pyarrow.Table`` (schemas/steps.md), optionally only ``columns``."""
        return self._table("steps", columns)

    def episodes(self, columns: Optional[Sequence[str]] = None):
        """episodes.parquet as a ``pyarrow.Table`` (schemas/episodes.md)."""
        return self._table("episodes", columns)

    def pairs(self, columns: Optional[Sequence[str]] = None):
        """pairs.parquet as a ``pyarrow.Table`` (schemas/pairs.md); raises before labelling."""
        return self._table("pairs", columns)

    # ---- for training -----------------------------------------------------------

    def sequences(
        self,
        batch_episodes: int,
        seed: Optional[int] = None,
        columns: Sequence[str] = DEFAULT_COLUMNS,
    ) -> Iterator[Dict[str, np.ndarray]]:
        """Whole episodes in batches, for recurrent training.

        Yields dicts of numpy arrays with a leading (batch, horizon) shape: ``obs``
        (batch, horizon, agents, obs_dim) float32, ``action`` (batch, horizon, agents)
        uint8, per-agent columns (batch, horizon, agents), scalar columns (batch,
        horizon), and ``episode`` (batch,) the episode ids. Episodes come in the
        dataset's order, or shuffled by episode when ``seed`` is given (the same seed,
        the same order); the last batch may be smaller. Reads the steps table once.
        """
        if batch_episodes < 1:
            raise ValueError("batch_episodes must be at least 1")
        columns = list(columns)
        table = self.steps(["episode", *[c for c in columns if c != "episode"]])
        h, agents = self.horizon, len(self.spec["agents"])
        n = table.num_rows // h
        arrays = {c: _column_array(table.column(c), n, h, agents) for c in columns if c != "episode"}
        episode = table.column("episode").to_numpy().reshape(n, h)[:, 0]
        order = np.arange(n) if seed is None else np.random.default_rng(seed).permutation(n)
        for start in range(0, n, batch_episodes):
            idx = order[start : start + batch_episodes]
            batch = {c: a[idx] for c, a in arrays.items()}
            batch["episode"] = episode[idx]
            yield batch


def _column_array(column, n: int, h: int, agents: int) -> np.ndarray:
    """A steps column as a numpy array shaped (episodes, horizon, ...)."""
    import pyarrow as pa

    column = column.combine_chunks()
    if pa.types.is_fixed_size_list(column.type):
        width = column.type.list_size
        values = column.flatten().to_numpy(zero_copy_only=False)
        if width == agents:
            return values.reshape(n, h, agents)
        return values.reshape(n, h, agents, width // agents)
    return column.to_numpy(zero_copy_only=False).reshape(n, h)
