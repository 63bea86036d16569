"""Shard directories read as one table by DuckDB and polars, without a concat.

Makes 3 shards of one `generate` run and the unsharded run, then checks that a glob
over the shards' steps.parquet and episodes.parquet gives the unsharded tables (the
same rows; polars: the same frame once sorted by episode and t). Not part of `cargo
test`; needs the interop venv:

    PY=$(tools/setup_interop_venv.sh) && $PY tools/shards_glob_check.py [MPEDS_BINARY]
"""

import os
import subprocess
import sys
import tempfile

import duckdb
import polars as pl

mpeds = sys.argv[1] if len(sys.argv) > 1 else "mpeds"
with tempfile.TemporaryDirectory() as tmp:
    common = ["generate", "--env", "spread", "--policy", "random", "--episodes", "3000", "--seed", "11"]
    for i in range(3):
        subprocess.run([mpeds, *common, "--shard", f"{i}/3", "-o", f"{tmp}/shards/{i}"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run([mpeds, *common, "-o", f"{tmp}/whole"], check=True, stdout=subprocess.DEVNULL)
    for table, order in [("steps", ["episode", "t"]), ("episodes", ["episode"])]:
        glob, whole = f"{tmp}/shards/*/{table}.parquet", f"{tmp}/whole/{table}.parquet"
        both = f"(select * from read_parquet('{glob}') except all select * from read_parquet('{whole}'))"
        rows = duckdb.sql(f"select count(*) from read_parquet('{glob}')").fetchall()[0][0]
        extra = duckdb.sql(f"select count(*) from {both}").fetchall()[0][0]
        assert rows == duckdb.sql(f"select count(*) from read_parquet('{whole}')").fetchall()[0][0], table
        assert extra == 0, f"{table}: {extra} rows of the shards are not in the whole"
        assert pl.scan_parquet(glob).sort(order).collect().equals(pl.read_parquet(whole)), table
        print(f"{table}: {rows} rows, the shards' glob equals the unsharded table (DuckDB, polars)")
