"""sc.sweep: the local executor against the CLI's table, resume, bad keys; the Ray executor
against the local one where Ray is installed."""

import csv
import importlib.util

import pytest

import swarmcover as sc

from conftest import run_cli

TINY = dict(preset="paper", grid=32, duration=2.0, backend="cpu")
FIGURES = ("integral_e2", "ise_w0", "final_max_aerr", "final_consensus_error", "final_max_e",
           "max_abs_u", "max_abs_w", "reversals", "steps")


def _sweep(out, **kw):
    return sc.sweep(**TINY, controllers=["fl", "bgf"], seeds=range(2),
                    set={"gains": "0.7,1.3", "agents": [3, 4]}, out=out, **kw)


def _figures(rows):
    return {r["id"]: tuple(r[k] for k in FIGURES) for r in rows}


def test_local_sweep_runs_the_product_and_resumes(tmp_path):
    out = tmp_path / "s"
    rep = _sweep(out, jobs=2)
    want = [f"{c}-seed{s}-gains0.7_1.3-agents{a}" for c in ("fl", "bgf") for s in (0, 1)
            for a in (3, 4)]
    assert rep["ids"] == want
    assert sorted(rep["ran"]) == sorted(want) and rep["skipped"] == [] and rep["failed"] == []
    assert [r["id"] for r in rep["rows"]] == want
    for r in rep["rows"]:
        summary = (out / "runs" / r["id"] / "summary.json").read_text()
        assert f'"controller": "{r["controller"]}"' in summary
        assert r["agents"] in ("3", "4") and r["seed"] in ("0", "1")
    # Distinct parameters, distinct figures.
    assert len({r["integral_e2"] for r in rep["rows"]}) == len(want)
    again = _sweep(out)
    assert again["ran"] == [] and sorted(again["skipped"]) == sorted(want)
    assert _figures(again["rows"]) == _figures(rep["rows"])
    with pytest.raises(ValueError, match="sweep.toml"):
        sc.sweep(**TINY, seeds=[5], out=out)
    assert all((out / "runs" / i / "plots").is_dir() for i in want)
    bare = _sweep(tmp_path / "bare", plots=False)
    assert _figures(bare["rows"]) == _figures(rep["rows"])
    assert not any((tmp_path / "bare" / "runs" / i / "plots").exists() for i in want)


def test_bad_keys_fail_before_anything_runs(tmp_path):
    out = tmp_path / "bad"
    for bad, key in [({"agents.colour": [1]}, "colour"), ({"duration": [2, -1]}, "duration"),
                     ({"gains": [[1, 2, 3]]}, "gains")]:
        with pytest.raises(ValueError, match=key):
            sc.sweep(**TINY, set=bad, out=out)
    with pytest.raises(ValueError, match="executor"):
        sc.sweep(**TINY, out=out, executor="slurm")
    assert not out.exists() or not (out / "runs").exists()


def test_the_cli_writes_the_same_table(tmp_path):
    py = _sweep(tmp_path / "py")
    done = run_cli(["sweep", "--preset", "paper", "--grid", "32", "--duration", "2",
                    "--backend", "cpu", "--controllers", "fl,bgf", "--seeds", "0..1",
                    "--set", "gains=0.7,1.3", "--set", "agents=3,4", "--no-frames", "--quiet",
                    "--out", str(tmp_path / "cli")])
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "cli" / "results.csv", newline="") as f:
        cli_rows = list(csv.DictReader(f))
    assert _figures(cli_rows) == _figures(py["rows"])


@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="Ray is not installed (pip install './python[ray]')")
def test_ray_executor_gives_the_local_table(tmp_path):
    import ray

    local = _sweep(tmp_path / "local")
    ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True)
    try:
        remote = _sweep(tmp_path / "ray", executor="ray")
    finally:
        ray.shutdown()
    assert sorted(remote["ran"]) == sorted(local["ids"])
    assert [r["id"] for r in remote["rows"]] == local["ids"]
    assert _figures(remote["rows"]) == _figures(local["rows"])
