"""run.mcap read back with the `mcap` and `mcap-ros2-support` packages (what Foxglove's and
ROS 2's Python tooling use): every channel decodes with its ros2msg schema, and the decoded
poses, targets, metrics and grids equal metrics.csv and the run at the same times."""

import csv
import json
import math

import numpy as np
import pytest

import swarmcover as sc

from conftest import cell_centres, run_cli

mcap_reader = pytest.importorskip(
    "mcap.reader", reason="the `mcap` package is not installed (pip install mcap)")
mcap_ros2 = pytest.importorskip(
    "mcap_ros2.decoder", reason="`mcap-ros2-support` is not installed (pip install mcap-ros2-support)")

TINY = dict(preset="paper", grid=32, duration=0.6, backend="cpu", record_every=2)
TYPES = {
    "/swarm/poses": "geometry_msgs/msg/PoseArray",
    "/swarm/targets": "geometry_msgs/msg/PoseArray",
    "/swarm/metrics": "std_msgs/msg/String",
    "/swarm/density": "nav_msgs/msg/OccupancyGrid",
    "/swarm/cells": "nav_msgs/msg/OccupancyGrid",
}


def _read(path):
    """{topic: [(log_time_ns, decoded message)]}, checking schemas and encodings."""
    out = {t: [] for t in TYPES}
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {c.topic for c in summary.channels.values()} == set(TYPES)
        for c in summary.channels.values():
            assert c.message_encoding == "cdr"
            schema = summary.schemas[c.schema_id]
            assert (schema.name, schema.encoding) == (TYPES[c.topic], "ros2msg")
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert message.log_time == message.publish_time
            out[channel.topic].append((message.log_time, decoded))
        counts = summary.statistics.channel_message_counts
        for cid, n in counts.items():
            assert n == len(out[summary.channels[cid].topic])
    return out


def _stamp_ns(header):
    assert header.frame_id == "world"
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _rows(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def test_decoded_messages_equal_metrics_csv_and_the_run(tmp_path):
    run_dir = tmp_path / "run"
    summary = sc.run(**TINY, out=run_dir, mcap=True)
    assert not summary["interrupted"]
    topics = _read(run_dir / "run.mcap")
    rows = _rows(run_dir)
    n = 5
    assert len(rows) == 30  # 60 steps, a row every 2
    for t in ("/swarm/poses", "/swarm/targets", "/swarm/metrics"):
        assert len(topics[t]) == len(rows), t
    assert len(topics["/swarm/density"]) == len(topics["/swarm/cells"]) == 15  # every 4 steps

    for row, (log_ns, msg) in zip(rows, topics["/swarm/poses"]):
        assert _stamp_ns(msg.header) == log_ns == round(row["t"] * 1e9)
        assert len(msg.poses) == n
        for k, p in enumerate(msg.poses):
            assert (p.position.x, p.position.y, p.position.z) == (row[f"x_{k}"], row[f"y_{k}"], 0.0)
            q = p.orientation
            assert (q.x, q.y) == (0.0, 0.0)
            yaw = 2 * math.atan2(q.z, q.w)
            assert math.remainder(yaw - row[f"phi_{k}"], math.tau) == pytest.approx(0, abs=1e-12)
    for row, (_, msg) in zip(rows, topics["/swarm/metrics"]):
        m = json.loads(msg.data)
        assert (m["t"], m["J"], m["mass_total"], m["consensus_error"]) == (
            row["t"], row["J"], row["mass_total"], row["consensus_error"])
        for key in ("e", "psi", "aerr"):
            assert m[key] == [row[f"{key}_{k}"] for k in range(n)]
    for _, msg in topics["/swarm/targets"]:
        for c in msg.poses:
            assert (c.orientation.z, c.orientation.w, c.position.z) == (0.0, 1.0, 0.0)
            assert 0 <= c.position.x <= 10 and 0 <= c.position.y <= 10

    # The grids lie on the world (10 x 10 m, 32 x 32 cells, row 0 at y = 0); the cells are
    # the nearest agent of each cell centre (poses of the same step), owner k as 100 k / 4.
    poses_at = {ln: m.poses for ln, m in topics["/swarm/poses"]}
    xs, ys = cell_centres((0.0, 0.0, 10.0, 10.0), (32, 32))
    for (ln, dens), (cln, cells) in zip(topics["/swarm/density"], topics["/swarm/cells"]):
        assert ln == cln == _stamp_ns(dens.header) == _stamp_ns(cells.header)
        for g in (dens, cells):
            assert (g.info.width, g.info.height) == (32, 32)
            assert g.info.resolution == pytest.approx(10 / 32)
            assert (g.info.origin.position.x, g.info.origin.position.y) == (0.0, 0.0)
            assert len(g.data) == 32 * 32
        levels = np.array(dens.data, dtype=np.int8)
        assert levels.max() == 100 and levels.min() >= 0
        d2 = np.stack([(xs - p.position.x) ** 2 + (ys - p.position.y) ** 2
                       for p in poses_at[ln]])
        nearest = np.argmin(d2, axis=0).ravel()
        srt = np.sort(d2, axis=0)
        clear = (srt[1] - srt[0]).ravel() > 1e-9
        got = np.array(cells.data, dtype=np.int8)
        assert np.array_equal(got[clear], (100 * nearest[clear] // (n - 1)).astype(np.int8))
        assert set(np.unique(got)) == {0, 25, 50, 75, 100}

    # The CLI's --mcap writes the same messages; a run without it writes no file.
    cli_dir = tmp_path / "cli"
    r = run_cli(["run", "--preset", "paper", "--grid", "32", "--duration", "0.6", "--backend",
                 "cpu", "--record-every", "2", "--no-frames", "--quiet", "--mcap", "--out",
                 str(cli_dir)])
    assert r.returncode == 0, r.stderr
    cli = _read(cli_dir / "run.mcap")
    for t in TYPES:
        assert [ln for ln, _ in cli[t]] == [ln for ln, _ in topics[t]], t
    assert [[(p.position.x, p.position.y) for p in m.poses] for _, m in cli["/swarm/poses"]] == \
        [[(p.position.x, p.position.y) for p in m.poses] for _, m in topics["/swarm/poses"]]
    sc.run(**TINY, out=tmp_path / "plain")
    assert not (tmp_path / "plain" / "run.mcap").exists()
