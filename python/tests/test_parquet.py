"""results.parquet beside results.csv (written by sc.sweep where pyarrow is installed): the
same columns in the same order, the same rows, every cell the CSV's value (numbers exactly,
empty numeric cells as nulls); polars reads it too where installed."""

import csv
import importlib.util
import math

import pytest

import swarmcover as sc

from conftest import run_cli

pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is not installed (pip install pyarrow)")

TINY = dict(preset="paper", grid=32, duration=1.0, backend="cpu")


def _same(cell: str, value) -> bool:
    if cell == "":
        return value is None or value == ""
    if isinstance(value, str):
        return value == cell
    if isinstance(value, bool):
        return cell.lower() == str(value).lower()
    if isinstance(value, float) and math.isnan(value):
        return cell.lower() == "nan"
    return float(cell) == value


def test_parquet_equals_the_csv(tmp_path):
    out = tmp_path / "s"
    rep = sc.sweep(**TINY, controllers=["fl", "bgf"], seeds=[0, 1],
                   set={"gains": "0.7,1.3"}, out=out, jobs=2)
    assert rep["parquet"] == str(out / "results.parquet")
    with open(out / "results.csv", newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    assert len(rows) == 4
    table = pq.read_table(out / "results.parquet")
    assert table.column_names == header
    assert table.num_rows == len(rows)
    records = table.to_pylist()
    for row, rec in zip(rows, records):
        for name, cell in zip(header, row):
            assert _same(cell, rec[name]), (name, cell, rec[name])
    # The figures are numbers, not text.
    assert table.schema.field("integral_e2").type == "double"
    assert table.schema.field("steps").type == "int64"
    assert not list(out.glob(".*.tmp"))

    # The CLI's --collect rewrites the CSV and removes the Parquet copy (never a stale one).
    r = run_cli(["sweep", "--collect", str(out)])
    assert r.returncode == 0, r.stderr
    assert (out / "results.csv").exists() and not (out / "results.parquet").exists()
    rep = sc.sweep(**TINY, controllers=["fl", "bgf"], seeds=[0, 1],
                   set={"gains": "0.7,1.3"}, out=out)
    assert rep["ran"] == [] and pq.read_table(out / "results.parquet").num_rows == 4

    if importlib.util.find_spec("polars") is not None:
        import polars as pl

        df = pl.read_parquet(out / "results.parquet")
        assert df.columns == header and df.height == len(rows)
        assert df["integral_e2"].to_list() == [float(r[header.index("integral_e2")]) for r in rows]
