"""Simulation and run(): the same closed loop and the same files as the CLI."""

from __future__ import annotations

import csv
import json
import pathlib

import numpy as np
import pytest

import swarmcover as sc
from conftest import run_cli

TIMING = {"wall_time_s", "steps_per_second"}


def files(d: pathlib.Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def test_run_writes_the_same_files_as_the_cli(tmp_path):
    cli_dir, py_dir = tmp_path / "cli", tmp_path / "py"
    out = run_cli(
        ["run", "--preset", "paper-tuned", "--gains", "0.7,1.3", "--duration", "3",
         "--backend", "cpu", "--no-frames", "--quiet", "--out", str(cli_dir)]
    )
    assert out.returncode == 0, out.stderr
    summary = sc.run(preset="paper-tuned", out=str(py_dir), duration=3.0, gains=(0.7, 1.3),
                     backend="cpu", frames=False)
    assert files(py_dir) == files(cli_dir)
    assert "metrics.csv" in files(py_dir) and any(f.startswith("plots/") for f in files(py_dir))
    for name in ["metrics.csv", "scenario.toml"]:
        assert (py_dir / name).read_bytes() == (cli_dir / name).read_bytes(), name
    cli_summary = json.loads((cli_dir / "summary.json").read_text())
    py_summary = json.loads((py_dir / "summary.json").read_text())
    strip = lambda s: {k: v for k, v in s.items() if k not in TIMING}
    assert strip(py_summary) == strip(cli_summary)
    assert strip(summary) == strip(py_summary)
    assert summary["steps"] == 300 and summary["controller"] == "bgf"


def test_run_from_scenario_file_and_output_refusal(tmp_path):
    first = tmp_path / "a"
    sc.run(preset="paper", out=first, duration=1.0, backend="cpu")
    again = tmp_path / "b"
    s = sc.run(scenario=first / "scenario.toml", out=again, backend="cpu", plots=False)
    assert (again / "metrics.csv").read_bytes() == (first / "metrics.csv").read_bytes()
    assert (first / "plots").is_dir() and not (again / "plots").exists()
    assert s["steps"] == 100
    with pytest.raises(ValueError, match="already holds files from another run"):
        sc.run(preset="paper", out=first, duration=1.0, backend="cpu")
    sc.run(preset="paper", out=first, duration=0.5, backend="cpu", force=True)
    assert len((first / "metrics.csv").read_text().splitlines()) == 1 + 50


def test_run_with_frames_writes_the_cli_frames(tmp_path):
    out = run_cli(["run", "--preset", "paper", "--duration", "0.2", "--backend", "cpu", "--quiet",
                   "--out", str(tmp_path / "cli")])
    assert out.returncode == 0, out.stderr
    sc.run(preset="paper", out=tmp_path / "py", duration=0.2, backend="cpu", frames=True)
    cli_frames = files(tmp_path / "cli" / "frames")
    assert cli_frames and files(tmp_path / "py" / "frames") == cli_frames


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"preset": "nope"}, "unknown preset `nope`"),
        ({"controller": "pid"}, "unknown controller"),
        ({"gains": (0.0, 1.0)}, "agents.gains"),
        ({"gains": (1.0, 2.0, 3.0)}, "gains must have shape (2,)"),
        ({"duration": -1.0}, "`duration` must be finite and > 0"),
        ({"backend": "fpga"}, "backend must be"),
    ],
)
def test_bad_scenarios_are_value_errors(tmp_path, kwargs, message):
    with pytest.raises(ValueError) as e:
        sc.Simulation(**kwargs)
    assert message in str(e.value)
    with pytest.raises(ValueError) as e:
        sc.run(out=tmp_path / "x", **{"preset": "paper", **kwargs})
    assert message in str(e.value)


def test_simulation_matches_the_cli_metrics(tmp_path):
    out = run_cli(["run", "--preset", "paper-tuned", "--gains", "0.7,1.3", "--duration", "2",
                   "--backend", "cpu", "--no-frames", "--quiet", "--out", str(tmp_path)])
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    sim = sc.Simulation("paper-tuned", gains=(0.7, 1.3), duration=2.0, backend="cpu")
    assert sim.poses.shape == (5, 3) and sim.estimates.shape == (5, 2)
    for n in [1, 57, 200]:
        sim.run(until=n * 0.01)
        assert sim.steps_done == n and sim.t == pytest.approx(n * 0.01)
        last = rows[n - 1]
        e = np.array([float(last[f"e_{k}"]) for k in range(5)])
        ahat = np.array([[float(last[f"ahat1_{k}"]), float(last[f"ahat2_{k}"])] for k in range(5)])
        np.testing.assert_array_equal(sim.distance_errors, e)
        assert sim.coverage_cost == float(last["J"])
        if n < 200:
            nxt = rows[n]
            poses = np.array([[float(nxt[f"{c}_{k}"]) for c in "x y phi".split()] for k in range(5)])
            np.testing.assert_array_equal(sim.poses, poses)
            # estimates after step n are what step n + 1 records
            np.testing.assert_array_equal(sim.estimates, np.array(
                [[float(nxt[f"ahat1_{k}"]), float(nxt[f"ahat2_{k}"])] for k in range(5)]))
        assert ahat.shape == (5, 2)
    assert sim.run() == 0  # at the end already
    summary = sim.summary()
    assert summary["steps"] == 200


def test_simulation_estimates_converge_and_seeds_reproduce():
    a = sc.Simulation("paper-tuned", gains=(0.7, 1.3), duration=10.0, backend="cpu")
    start = np.abs(a.estimates - a.truth).max()
    a.run()
    assert np.abs(a.estimates - a.truth).max() < 0.05 * start
    np.testing.assert_allclose(a.truth, np.tile([1 / 0.7, 1 / 1.3], (5, 1)))
    # the swarm preset places agents at random: the seed decides
    s1 = sc.Simulation("swarm", agents=20, grid=64, duration=0.5, seed=3, backend="cpu")
    s2 = sc.Simulation("swarm", agents=20, grid=64, duration=0.5, seed=3, backend="cpu")
    s3 = sc.Simulation("swarm", agents=20, grid=64, duration=0.5, seed=4, backend="cpu")
    for s in (s1, s2, s3):
        s.step(10)
    np.testing.assert_array_equal(s1.poses, s2.poses)
    assert not np.array_equal(s1.poses, s3.poses)


def test_ctrl_c_stops_a_run_with_whole_files(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "long"
    code = (
        "import signal, swarmcover as sc\n"
        "sc.run(preset='paper', out=r'%s', duration=0.2, backend='cpu')\n"
        "assert signal.getsignal(signal.SIGINT) is signal.default_int_handler\n"
        "print('ready', flush=True)\n"
        "sc.run(preset='paper', out=r'%s', duration=3000.0, backend='cpu', record_every=10)\n"
    ) % (tmp_path / "short", out)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    deadline = time.time() + 60
    # metrics.csv is written under a temporary name until the run ends
    while not (out / ".swarmcover-manifest.json").exists() and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and 0 < summary["steps"] < 300000
    rows = (out / "metrics.csv").read_text().splitlines()
    assert len(rows) >= 2 and all(r.count(",") == rows[0].count(",") for r in rows)
