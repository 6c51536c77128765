"""`sweep(...)`: the same sweep as `swarmcover sweep`, locally or as Ray tasks.

Both executors write the same `out/runs/<id>/` directories, `out/sweep.toml` and
`out/results.csv`, through the native sweep: `"local"` runs it in this process on a pool of
`jobs` threads (the GIL released); `"ray"` submits one task per unfinished run (each builds
its engine inside the worker and runs just that run, like `swarmcover sweep --only ID`),
then rebuilds the table. Ray is optional: `pip install ./python[ray]`.

Where pyarrow is installed, `out/results.parquet` is written beside `results.csv` after
every sweep: the same columns in the same order and the same rows, types as Arrow's CSV
reader infers them (numbers as int64 or float64, parsed exactly; empty cells as nulls; text
as strings), readable by pyarrow, polars and pandas. It is written under a temporary name and
renamed, so it is whole or absent; without pyarrow a `results.parquet` of an earlier sweep is
removed rather than left stale (`pip install ./python[parquet]`).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Mapping
from typing import Any

from . import _swarmcover as _native


def _set_text(key: str, values: Any) -> str:
    # A string is taken as written (`"0.7,1.3"`, like the CLI); a list gives one value per
    # element, each as JSON (valid TOML for numbers, strings, booleans and lists).
    if isinstance(values, str):
        return f"{key}={values}"
    if isinstance(values, Iterable):
        return f"{key}=" + ",".join(json.dumps(v) for v in values)
    return f"{key}={json.dumps(values)}"


def _read_table(out: str) -> list[dict[str, str]]:
    with open(os.path.join(out, "results.csv"), newline="") as f:
        return list(csv.DictReader(f))


def _write_parquet(out: str) -> str | None:
    """`out/results.parquet` from `out/results.csv` (see the module docs); its path, or None
    without pyarrow."""
    dest = os.path.join(out, "results.parquet")
    try:
        import pyarrow.csv as pa_csv
        import pyarrow.parquet as pq
    except ImportError:
        if os.path.exists(dest):
            os.remove(dest)
        return None
    table = pa_csv.read_csv(
        os.path.join(out, "results.csv"),
        convert_options=pa_csv.ConvertOptions(strings_can_be_null=False),
    )
    tmp = os.path.join(out, ".results.parquet.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, dest)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return dest


def sweep(
    preset: str | None = None,
    *,
    scenario: str | os.PathLike[str] | None = None,
    controllers: Iterable[str] = (),
    seeds: Iterable[int] = (),
    set: Mapping[str, Any] | None = None,  # noqa: A002 - the CLI's --set
    duration: float | None = None,
    agents: int | None = None,
    grid: int | None = None,
    dt: float | None = None,
    record_every: int | None = None,
    frames: bool = False,
    out: str | os.PathLike[str],
    executor: str = "local",
    jobs: int = 0,
    backend: str = "auto",
    force: bool = False,
    plots: bool = True,
) -> dict[str, Any]:
    """Runs the product of `controllers` x `seeds` x every `set` list into `out`.

    `set` maps scenario keys (dotted TOML paths, or `agents`, `gains`, `grid`) to values: a
    string as on the command line (`{"gains": "0.7,1.3"}` is one value, b = (0.7, 1.3)) or a
    list (`{"agents": [5, 20], "agents.gains": [[0.7, 1.3], [1, 1]]}`). Every run is validated
    before any runs (`ValueError` naming the key). Runs already finished in `out` are not
    run again; a changed definition in `out` is a `ValueError` unless `force`. `frames=True`
    draws every run's frames; `plots=False` skips every run's `plots/` (four figures, about
    0.5 MB a run: worth it for sweeps of thousands of runs).

    Returns a dict: `out`, `ids` (every run, in order), `ran`, `skipped` (finished before),
    `failed` (id, message) pairs, `missing` (ids without a row), `rows`, the rows of
    `results.csv` as dicts of strings, and `parquet`, the path of `results.parquet` (None
    without pyarrow).
    """
    out = os.fspath(out)
    definition = _native.sweep_definition(
        preset,
        scenario=scenario,
        controllers=list(controllers),
        seeds=[int(s) for s in seeds],
        sets=[_set_text(k, v) for k, v in (set or {}).items()],
        duration=duration,
        agents=agents,
        grid=grid,
        dt=dt,
        record_every=record_every,
    )
    ids = _native.sweep_ids(definition)
    if executor == "local":
        report = _native.sweep_run(
            definition, out, jobs=jobs, backend=backend, frames=frames, force=force, plots=plots
        )
    elif executor == "ray":
        report = _ray_sweep(definition, ids, out, backend, frames, force, plots)
    else:
        raise ValueError(f"unknown executor {executor!r} (known: local, ray)")
    report["ids"] = ids
    report["rows"] = _read_table(out)
    report["parquet"] = _write_parquet(out)
    return report


def _ray_sweep(
    definition: str, ids: list[str], out: str, backend: str, frames: bool, force: bool, plots: bool
) -> dict[str, Any]:
    try:
        import ray
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            'executor="ray" needs Ray: pip install "./python[ray]" (or pip install ray)'
        ) from e
    if not ray.is_initialized():
        ray.init()
    # The definition is checked (and stored) once here, so that a changed one fails before
    # any task starts; each task then sees the same sweep.toml.
    _native.sweep_prepare(definition, out, force=force)

    @ray.remote
    def one(run_id: str) -> dict[str, Any]:
        from swarmcover import _swarmcover as native

        return native.sweep_run(definition, out, only=run_id, jobs=1, backend=backend,
                                frames=frames, force=force, plots=plots)

    reports = ray.get([one.remote(i) for i in ids])
    missing = _native.sweep_collect(out)
    merged: dict[str, Any] = {"out": out, "total": len(ids), "missing": missing}
    for key in ("ran", "skipped", "interrupted", "failed"):
        merged[key] = [x for r in reports for x in r[key]]
    return merged
