"""Regenerates every measured figure of BENCHMARKS.md and the README's speed lines, in one run.

    .venv/bin/pip install -r benches/peers/requirements.txt   # once: the peers
    .venv/bin/python benches/regenerate.py            # measure everything (about 15 min on 2 cores)
    .venv/bin/python benches/regenerate.py --quick    # small sizes only, to try the script
    .venv/bin/python benches/regenerate.py --only machine,frames

The venv is the one `scripts/test` builds (numpy and scipy for the cKDTree peer). The script
builds the release binary, runs each measurement below through the `swarmcover` CLI (and the
peer script, `benches/peers/peers.py`), keeps every raw result as JSON under
`benches/results/` (`latest/` is the newest run), and rewrites the blocks between

    <!-- BEGIN MEASURED name (benches/regenerate.py) -->
    <!-- END MEASURED name -->

in BENCHMARKS.md and README.md; the prose around them is untouched. A block it did not
measure this time (`--only`, or a measurement that failed) keeps its old text, and the run
fails naming it, so a table is never half new. Every block names the machine, the commit and
the load average while it was measured: timings on a shared machine are noisy, and ratios are
only ever taken between figures of the same run.

`swarmcover docs` owns the `GENERATED` blocks (deterministic figures, checked in CI); this
script owns the `MEASURED` ones (timings, which no test can check).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXE = ROOT / "target" / "release" / "swarmcover"
DOCS = [ROOT / "BENCHMARKS.md", ROOT / "README.md"]

# The `rooms` preset's floor plan (src/scenario/presets/rooms.toml), the geodesic bench map.
ROOMS = (
    "rect:x0=4.9,y0=0,x1=5.1,y1=2 + rect:x0=4.9,y0=3,x1=5.1,y1=7 + rect:x0=4.9,y0=8,x1=5.1,y1=10 + "
    "rect:x0=0,y0=4.9,x1=2,y1=5.1 + rect:x0=3,y0=4.9,x1=4.9,y1=5.1 + "
    "rect:x0=5.1,y0=4.9,x1=7,y1=5.1 + rect:x0=8,y0=4.9,x1=10,y1=5.1"
)

# Issue 13's targets: the CPU step's speed-up over the cKDTree step, per (grid, N).
SCALE_TARGETS = {(1024, 100_000): 30.0, (1024, 1_000_000): 30.0, (4096, 1_000_000): 60.0}
# Issue 12's target: a geodesic step within this factor of an obstacle-free one.
GEODESIC_TARGET = 5.0
# Alternated rounds (obstacle-free, then geodesic) that decide that target, and the steps each
# way per round, per backend.
GEODESIC_ROUNDS = {"cpu": (15, 25), "gpu": (5, 3)}
# The budget (s) of the geodesic table's GPU rows that do not fit the usual one: one step each.
GEODESIC_LATE_BUDGET = 150
# Alternated rounds (cKDTree, then swarmcover) behind each scale row.
SCALE_ROUNDS = 5
# Issue 13's frame target: CPU time (ms) to draw and encode one 800^2 paper frame.
FRAME_TARGET_MS = 2.0
# Alternated rounds (with frames, then without) behind that figure.
FRAME_ROUNDS = 5


def sizes(quick: bool) -> dict:
    """What each measurement covers; `--quick` keeps only sizes that take seconds."""
    if quick:
        return dict(
            cpu_grids="256,512", cpu_agents="5,32,1000,100000", gpu_grids="256", gpu_agents="5,1000",
            peer_grids="256", peer_agents="5,1000", scale_grids="512", scale_agents="100000",
            geo_grids="256", geo_agents="5,100", batches=[1, 8], repeats=3, budget=5,
        )
    return dict(
        cpu_grids="256,512,1024,2048,4096", cpu_agents="5,32,1000,100000,1000000",
        gpu_grids="256,512,1024", gpu_agents="5,32,1000,100000",
        peer_grids="512,1024", peer_agents="5,32,100,1000",
        scale_grids="1024,4096", scale_agents="100000,1000000",
        geo_grids="256,512,1024,2048", geo_agents="5,100,1000,10000", batches=[1, 8, 64],
        repeats=5, budget=20,
    )


def sh(args: list[str], **kw) -> str:
    """Runs a command, returning stdout; a failure raises with its stderr's tail."""
    r = subprocess.run([str(a) for a in args], cwd=ROOT, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        tail = "\n".join(r.stderr.strip().splitlines()[-5:])
        raise RuntimeError(f"`{' '.join(map(str, args[:3]))} ...` exited {r.returncode}: {tail}")
    return r.stdout


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


class Run:
    """One regeneration: the raw results directory and the context every block cites."""

    def __init__(self, out: Path, quick: bool):
        self.out = out
        self.quick = quick
        self.size = sizes(quick)
        self.commit = sh(["git", "rev-parse", "--short", "HEAD"]).strip()
        # The documents and figure this script writes do not make the code measured "changed".
        own = [str(d.relative_to(ROOT)) for d in DOCS] + ["docs/img/scaling.png", "docs/img/scaling-bench.json"]
        dirty = sh(["git", "status", "--porcelain", "--untracked-files=no", "--", "."]
                   + [f":(exclude){o}" for o in own]).strip()
        if dirty:
            self.commit += " + local changes"
        self.date = datetime.date.today().isoformat()

    def save(self, name: str, data) -> None:
        (self.out / f"{name}.json").write_text(json.dumps(data, indent=1))

    def bench(self, *args: str) -> dict:
        """`swarmcover bench --json ARGS`, with the load average before and after."""
        before = load()
        data = json.loads(sh([EXE, "bench", "--json", *args]))
        data["load"] = f"{before} -> {load()}"
        return data

    def stamp(self, load_text: str) -> str:
        return f"_Measured {self.date} at `{self.commit}`, load average {load_text} (1, 5, 15 min)._"


def fmt_ms(ms: float) -> str:
    return f"{ms:.3g}" if ms < 100 else f"{ms:.0f}"


def fmt_n(n: int) -> str:
    """An agent count as people write it: 10^5 and 10^6 rather than 100000 and 1e+06."""
    return f"10^{len(str(n)) - 1}" if n >= 100_000 and str(n).strip("0") == "1" else str(n)


def rows_by(results: list[dict]) -> dict:
    """(backend, width, n) -> result, skipping configurations the bench skipped."""
    return {(r["backend"], r["width"], r["n"]): r for r in results if r.get("skipped") is None}


# ---------------------------------------------------------------- measurements


def measure_machine(run: Run) -> tuple[dict, str]:
    cpu = next((l.split(":", 1)[1].strip() for l in Path("/proc/cpuinfo").read_text().splitlines()
                if l.startswith("model name")), "unknown CPU")
    mem_kb = int(next(l.split()[1] for l in Path("/proc/meminfo").read_text().splitlines()
                      if l.startswith("MemTotal")))
    info = sh([EXE, "info"]).strip().splitlines()
    adapters = [l for l in info if l.startswith("[")]
    data = dict(cpu=cpu, nproc=os.cpu_count(), mem_gib=mem_kb / 2**20, adapters=adapters, load=load())
    lines = [
        f"- CPU: {cpu}, {data['nproc']} logical cores (`nproc`), {data['mem_gib']:.0f} GiB RAM.",
        "- GPU adapters (`swarmcover info`): " + ("; ".join(f"`{a}`" for a in adapters) or "none") + ".",
        "- " + run.stamp(data["load"]),
    ]
    return data, "\n".join(lines)


def measure_step(run: Run) -> tuple[dict, str]:
    s = run.size
    common = ["--repeats", str(s["repeats"]), "--budget", str(s["budget"] // 2)]
    cpu = run.bench("--backend", "cpu", "--grid", s["cpu_grids"], "--agents", s["cpu_agents"], *common)
    gpu = run.bench("--backend", "gpu", "--grid", s["gpu_grids"], "--agents", s["gpu_agents"], *common)
    return dict(cpu=cpu, gpu=gpu), step_table(run, cpu, gpu)


def step_table(run: Run, cpu: dict, gpu: dict) -> str:
    c, g = rows_by(cpu["results"]), rows_by(gpu["results"])
    grids = sorted({w for (_, w, _) in c} | {w for (_, w, _) in g})
    ns = sorted({n for (_, _, n) in c} | {n for (_, _, n) in g})
    gpu_name = next((r["backend_name"] for r in gpu["results"]), "gpu").removeprefix("gpu: ")
    out = [
        f"Median ms per step (density + labels + integrals + neighbours), agents uniform at random, "
        f"world 10 x 10 m, density `{cpu['density']}`. `cpu`: the f64 backend on both cores; "
        f"`gpu`: {gpu_name}. A dash: skipped (its warm-up exceeded the budget, or the adapter's limits).",
        "",
        "| grid | backend | " + " | ".join(f"N={fmt_n(n)}" for n in ns) + " |",
        "|---|---|" + "---:|" * len(ns),
    ]
    for w in grids:
        for name, rows in (("cpu", c), ("gpu", g)):
            cells = [fmt_ms(rows[(name, w, n)]["ms_per_step"]) if (name, w, n) in rows else "-" for n in ns]
            if any(x != "-" for x in cells):
                out.append(f"| {w}^2 | {name} | " + " | ".join(cells) + " |")
    ratios = [g[k]["ms_per_step"] / c[("cpu",) + k[1:]]["ms_per_step"] for k in g if ("cpu",) + k[1:] in c]
    if ratios:
        out += ["", f"The CPU backend is {min(ratios):.1f}x to {max(ratios):.0f}x faster than this adapter "
                f"on the configurations both ran."]
    out += ["", f"CPU rows: {run.stamp(cpu['load'])} GPU rows: load {gpu['load']}."]
    return "\n".join(out)


def peers(run: Run, name: str, grids: str, agents: str, which: str, extra: list[str]) -> dict:
    path = run.out / f"{name}-raw.json"
    before = load()
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}
    r = subprocess.run([sys.executable, "benches/peers/peers.py", "--swarmcover", str(EXE), "--grids", grids,
                        "--agents", agents, "--peers", which, "--repeats", "3",
                        "--budget", str(run.size["budget"]), "--json", str(path), *extra],
                       cwd=ROOT, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"peers.py exited {r.returncode}: {r.stderr.strip().splitlines()[-3:]}")
    data = json.loads(path.read_text())
    data["load"] = f"{before} -> {load()}"
    return data


def peer_ms(row: dict, name: str):
    p = row["peers"].get(name, {})
    return p["s_per_step"] * 1e3 if "s_per_step" in p and p.get("agrees", True) else None


def measure_peers(run: Run) -> tuple[dict, str]:
    s = run.size
    data = peers(run, "peers", s["peer_grids"], s["peer_agents"], "numpy,ckdtree,cc", [])
    names = ["numpy", "ckdtree", "cc", "swarmcover-cpu", "swarmcover-gpu"]
    out = ["| grid | N | numpy ms | cKDTree ms | CoverageControl ms | swarmcover cpu ms | swarmcover gpu ms "
           "| cpu vs fastest peer |", "|---|---|" + "---:|" * 6]
    for row in data["results"]:
        ms = {n: peer_ms(row, n) for n in names}
        best = min((v for k, v in ms.items() if not k.startswith("swarmcover") and v), default=None)
        ratio = f"{best / ms['swarmcover-cpu']:.1f}x" if best and ms["swarmcover-cpu"] else "-"
        out.append(f"| {row['grid']}^2 | {row['n']} | " + " | ".join(
            fmt_ms(ms[n]) if ms[n] else "-" for n in names) + f" | {ratio} |")
    if data.get("cc_error"):
        out += ["", f"CoverageControl not timed here: {data['cc_error']}"]
    out += ["", "Every peer's masses and centroids were checked against swarmcover's before it was timed "
            "(`benches/peers/peers.py`). " + run.stamp(data["load"])]
    return data, "\n".join(out)


def measure_scale(run: Run) -> tuple[dict, str]:
    s = run.size
    data = peers(run, "scale", s["scale_grids"], s["scale_agents"], "ckdtree",
                 ["--no-cc", "--no-gpu", "--masses-only", "--own-repeats", "15", "--rounds", str(SCALE_ROUNDS)])
    out = [f"swarmcover's step: {data['swarmcover_step']}.", "",
           "| grid | N | cKDTree ms | swarmcover cpu ms | ratio | target |", "|---|---|---:|---:|---:|---:|"]
    for row in data["results"]:
        k, c = peer_ms(row, "ckdtree"), peer_ms(row, "swarmcover-cpu")
        target = SCALE_TARGETS.get((row["grid"], row["n"]))
        ratio = k / c if k and c else None
        if "rounds" in row:
            # Alternated rounds: the medians, and the ratio is the median of the per-round ratios.
            rounds = row["rounds"]
            k, c = median(rounds["peer_s"]) * 1e3, median(rounds["own_s"]) * 1e3
            ratio = median(rounds["ratios"])
        spread = (f" ({min(row['rounds']['ratios']):.1f}-{max(row['rounds']['ratios']):.1f})"
                  if "rounds" in row else "")
        verdict = "-" if target is None else f"{target:.0f}x ({'met' if ratio and ratio >= target else 'not met'})"
        out.append(f"| {row['grid']}^2 | {fmt_n(row['n'])} | {fmt_ms(k) if k else '-'} | {fmt_ms(c) if c else '-'} | "
                   f"{f'{ratio:.1f}x' if ratio else '-'}{spread} | {verdict} |")
    if any("rounds" in row for row in data["results"]):
        out += ["", f"Each row: {SCALE_ROUNDS} alternated rounds (the cKDTree step over 3 steps, then swarmcover's "
                "over 15), the medians of each column, and the median of the per-round ratios with their range."]
    out += ["", run.stamp(data["load"])]
    return data, "\n".join(out)


def measure_geodesic(run: Run) -> tuple[dict, str]:
    s = run.size
    common = ["--grid", s["geo_grids"], "--agents", s["geo_agents"], "--repeats", "3",
              "--budget", str(s["budget"])]
    free = run.bench("--backend", "all", *common)
    geo = run.bench("--backend", "all", "--obstacles", ROOMS, *common)
    f, g = rows_by(free["results"]), rows_by(geo["results"])
    # A software adapter's largest grids take longer a step than the budget allows for a warm-up
    # and 3 steps: those rows get one timed step each under a larger budget instead.
    late = sorted({r["width"] for r in geo["results"] if r.get("skipped") and r["backend"] == "gpu"})
    single = set()
    if late and not run.quick:
        extra = ["--backend", "gpu", "--grid", ",".join(map(str, late)), "--agents", s["geo_agents"],
                 "--repeats", "1", "--budget", str(GEODESIC_LATE_BUDGET)]
        f2, g2 = rows_by(run.bench(*extra)["results"]), rows_by(run.bench(*extra, "--obstacles", ROOMS)["results"])
        single = {k for k in g2 if k not in g}
        f.update({k: v for k, v in f2.items() if k not in f})
        g.update({k: v for k, v in g2.items() if k in single})
        geo["results"] = [r for r in geo["results"] if (r["backend"], r["width"], r["n"]) not in single]
    out = ["Median ms per step on the `rooms` preset's floor plan against the same step without "
           f"obstacles (same grid, agents and run); target: within {GEODESIC_TARGET:.0f}x at 1024^2, N = 100.",
           "", "| backend | grid | N | obstacle-free ms | geodesic ms | ratio |", "|---|---|---|---:|---:|---:|"]
    for key in sorted(g, key=lambda k: (k[0], k[1], k[2])):
        if key in f:
            a, b = f[key]["ms_per_step"], g[key]["ms_per_step"]
            mark = " (1 step)" if key in single else ""
            out.append(f"| {key[0]} | {key[1]}^2 | {key[2]} | {fmt_ms(a)} | {fmt_ms(b)}{mark} | {b / a:.1f}x |")
    skipped = sorted({(r["backend"], r["width"], r["n"]) for r in geo["results"] if r.get("skipped")})
    if skipped:
        out += ["", "Skipped (over the budget or unsupported): " + ", ".join(
            f"{b} {w}^2 N={n}" for b, w, n in skipped) + "."]
    backends = ["cpu"] + (["gpu"] if any(r["backend"] == "gpu" for r in free["results"]) else [])
    targets = {b: geodesic_target_rounds(run, b) for b in backends}
    for t in targets.values():
        out += ["", t["text"]]
    out += ["", run.stamp(geo["load"])]
    return dict(free=free, geodesic=geo, target=targets["cpu"], targets=targets), "\n".join(out)


def geodesic_target_rounds(run: Run, backend: str) -> dict:
    """Issue 12's target row on one backend, timed in alternated rounds: obstacle-free, then geodesic.

    The table's two columns come from two runs minutes apart, and on a shared VM the same step's
    time drifts by 2x within minutes, so their quotient is noisy. Each round here times both
    steps back to back (same binary, backend, grid, agents and seed), and the verdict is the
    median of the per-round ratios, with their range beside it. A GPU step takes seconds on a
    software adapter, so the GPU row has fewer rounds of fewer steps.
    """
    rounds, repeats = GEODESIC_ROUNDS.get(backend, GEODESIC_ROUNDS["cpu"])
    grid, n = ("256", "100") if run.quick else ("1024", "100")
    if run.quick:
        rounds = 3
    common = ["--backend", backend, "--grid", grid, "--agents", n, "--repeats", str(repeats),
              "--budget", "120"]
    before, free, geo, adapter = load(), [], [], ""
    for _ in range(rounds):
        row = run.bench(*common)["results"][0]
        free.append(row["ms_per_step"])
        geo.append(run.bench(*common, "--obstacles", ROOMS)["results"][0]["ms_per_step"])
        adapter = f", {row['adapter']}" if backend == "gpu" and row.get("adapter") else ""
    ratios = sorted(g / f for f, g in zip(free, geo))
    med = median(ratios)
    verdict = ("met" if med <= GEODESIC_TARGET else "not met") if not run.quick else "not judged (--quick)"
    text = (f"Target row ({backend.upper()}{adapter}, {grid}^2, N = {n}), {rounds} alternated rounds of "
            f"{repeats} steps each way: "
            f"obstacle-free {fmt_ms(median(free))} ms, geodesic {fmt_ms(median(geo))} ms (medians); "
            f"the per-round ratio's median is **{med:.2f}x** (range {ratios[0]:.2f}x to {ratios[-1]:.2f}x): "
            f"target {GEODESIC_TARGET:.0f}x, {verdict}. Load average {before} -> {load()}.")
    return dict(backend=backend, grid=int(grid), n=int(n), free_ms=free, geodesic_ms=geo, ratios=ratios,
                median_ratio=med, met=med <= GEODESIC_TARGET, text=text)


def median(xs: list[float]) -> float:
    ys = sorted(xs)
    mid = len(ys) // 2
    return ys[mid] if len(ys) % 2 else (ys[mid - 1] + ys[mid]) / 2


def timed_run(args: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the child: user + sys) of one `swarmcover run`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    sh([EXE, "run", *args])
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure_frames(run: Run) -> tuple[dict, str]:
    """The quick start's job, `swarmcover run` (the paper preset), with and without frames.

    A frame's CPU time is the difference of the two runs' CPU times over the frames. The two
    runs alternate for FRAME_ROUNDS rounds (the VM's speed drifts between minutes), and the
    verdict is the median of the per-round figures, with their range; the table shows the
    medians of each column.
    """
    tmp = Path(tempfile.mkdtemp(prefix="swarmcover-regen-"))
    rounds = 1 if run.quick else FRAME_ROUNDS
    try:
        before = load()
        with_frames, without = [], []
        for k in range(rounds):
            with_frames.append(timed_run(["--out", tmp / f"frames{k}", "--force"]))
            without.append(timed_run(["--out", tmp / f"none{k}", "--force", "--no-frames"]))
        frames = len(list((tmp / "frames0" / "frames").glob("*.png")))
        wall_g, cpu_g = timed_run(["--out", tmp / "gpu", "--force", "--no-frames", "--backend", "gpu"])
        summary = json.loads((tmp / "none0" / "summary.json").read_text())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    duration = summary["time_reached"]
    per_round = sorted((f[1] - n[1]) / max(frames, 1) * 1e3 for f, n in zip(with_frames, without))
    per_frame = median(per_round)
    wall_f, cpu_f = (median([r[i] for r in with_frames]) for i in (0, 1))
    wall_n, cpu_n = (median([r[i] for r in without]) for i in (0, 1))
    data = dict(frames=frames, wall_frames=wall_f, cpu_frames=cpu_f, wall_no_frames=wall_n, cpu_no_frames=cpu_n,
                wall_gpu=wall_g, cpu_gpu=cpu_g, per_frame_cpu_ms=per_frame, per_frame_rounds_ms=per_round,
                duration=duration, load=f"{before} -> {load()}")
    verdict = "met" if per_frame <= FRAME_TARGET_MS else "not met"
    spread = f" (range {per_round[0]:.2f} to {per_round[-1]:.2f} ms)" if rounds > 1 else ""
    out = ["| `swarmcover run` (the `paper` preset, 256^2) | wall s | CPU s (user + sys) |", "|---|---:|---:|",
           f"| with its {frames} frames (the quick start) | {wall_f:.1f} | {cpu_f:.1f} |",
           f"| `--no-frames`, CPU backend | {wall_n:.2f} | {cpu_n:.2f} |",
           f"| `--no-frames`, `--backend gpu` | {wall_g:.2f} | {cpu_g:.2f} |", "",
           f"A frame (800^2) costs **{per_frame:.2f} ms** of CPU time to draw and encode{spread}: the difference "
           f"of the first two rows over {frames} frames, {rounds} alternated round{'s' if rounds > 1 else ''} "
           f"of both runs, the median; target {FRAME_TARGET_MS:.0f} ms, {verdict}. The CPU rows are the medians "
           f"of the rounds; the GPU row is one run. The simulation runs {duration / wall_n:.0f}x faster than "
           f"real time on the CPU backend. " + run.stamp(data["load"])]
    return data, "\n".join(out)


def measure_batch(run: Run) -> tuple[dict, str]:
    runs = {b: run.bench("--backend", "all", "--grid", "128", "--agents", "16", "--repeats", "5",
                         "--density", "gauss:cx=3,cy=6,sigma2=1,w=1 + uniform:value=0.01", "--batch", str(b))
            for b in run.size["batches"]}
    out = ["B worlds of 16 agents on 128^2 stepped in one call (as `CoverageVecEnv` does).", "",
           "| B | backend | ms per call | world-steps/s | submits / read-backs per call |", "|---:|---|---:|---:|---|"]
    for b, data in runs.items():
        for r in data["results"]:
            if r.get("skipped") is None:
                counts = (f"{r['submits_per_step']:g} / {r['readbacks_per_step']:g}"
                          if r.get("submits_per_step") is not None else "-")
                wps = r.get("world_steps_per_s") or b * 1e3 / r["ms_per_step"]
                out.append(f"| {b} | {r['backend_name']} | {fmt_ms(r['ms_per_step'])} | {wps:,.0f} | {counts} |")
    out += ["", run.stamp(runs[max(runs)]["load"])]
    return {str(b): d for b, d in runs.items()}, "\n".join(out)


def scaling_figure(run: Run, step: dict) -> None:
    """docs/img/scaling.png from the CPU step rows just measured (skipped with --quick)."""
    path = ROOT / "docs" / "img" / "scaling-bench.json"
    path.write_text(json.dumps(step["cpu"], indent=1))
    sh(["cargo", "run", "--release", "--quiet", "--example", "scaling_plot", "--", path,
        ROOT / "docs" / "img" / "scaling.png"])


MEASUREMENTS = {
    "machine": measure_machine,
    "step": measure_step,
    "peers": measure_peers,
    "scale": measure_scale,
    "geodesic": measure_geodesic,
    "frames": measure_frames,
    "batch": measure_batch,
}

def readme_quickstart(frames: dict) -> str:
    return (f"On this project's 2-core machine the first takes about {frames['wall_frames']:.0f} s (the "
            f"simulation itself about {frames['wall_no_frames']:.1f} s, the rest draws and encodes its "
            f"{frames['frames']} frames, {frames['per_frame_cpu_ms']:.1f} ms of CPU each; `cargo run --release "
            f"-- run --no-frames` skips them).")


def readme_speed(step_text: str, data: dict) -> str:
    """The step table, plus one line of peer ratios and the paper run's speed when measured."""
    lines = [step_text]
    if "peers" in data:
        ratios = []
        for row in data["peers"]["results"]:
            best = min((peer_ms(row, n) for n in ("numpy", "ckdtree", "cc") if peer_ms(row, n)), default=None)
            own = peer_ms(row, "swarmcover-cpu")
            if best and own:
                ratios.append((best / own, row["grid"], row["n"]))
        if ratios:
            lo, hi = min(ratios), max(ratios)
            lines.append(f"Against the fastest of numpy, scipy's cKDTree and CoverageControl on the same inputs, "
                         f"the CPU backend is {lo[0]:.1f}x ({lo[1]}^2, N = {lo[2]}) to {hi[0]:.0f}x "
                         f"({hi[1]}^2, N = {hi[2]}) faster.")
    if "frames" in data:
        f = data["frames"]
        lines.append(f"The `paper` run ({f['duration']:.0f} s simulated, no frames) takes {f['wall_no_frames']:.2f} s "
                     f"on the CPU backend, {f['duration'] / f['wall_no_frames']:.0f}x faster than real time.")
    return "\n\n".join(lines)


# ---------------------------------------------------------------- blocks


def markers(name: str) -> tuple[str, str]:
    return f"<!-- BEGIN MEASURED {name} (benches/regenerate.py) -->\n", f"<!-- END MEASURED {name} -->"


def replace_block(text: str, name: str, body: str) -> str:
    """The text with block `name`'s body replaced; refuses a missing or repeated marker."""
    begin, end = markers(name)
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise ValueError(f"block `{name}`: needs exactly one BEGIN and one END marker, in that order")
    a = text.index(begin) + len(begin)
    return text[:a] + body.rstrip("\n") + "\n" + text[text.index(end):]


def blocks_in(text: str) -> list[str]:
    return re.findall(r"<!-- BEGIN MEASURED (\S+) \(benches/regenerate.py\) -->", text)


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes only (seconds each); for trying the script")
    ap.add_argument("--only", help="comma-separated measurements: " + ",".join(MEASUREMENTS))
    ap.add_argument("--no-build", action="store_true", help="use target/release/swarmcover as it is")
    a = ap.parse_args()
    wanted = a.only.split(",") if a.only else list(MEASUREMENTS)
    unknown = [w for w in wanted if w not in MEASUREMENTS]
    if unknown:
        ap.error(f"unknown measurement(s) {unknown}: choose from {','.join(MEASUREMENTS)}")
    if not a.no_build:
        print("building the release binary ...", file=sys.stderr)
        sh(["cargo", "build", "--release", "--features", "cli"])
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = ROOT / "benches" / "results" / stamp
    out.mkdir(parents=True)
    run = Run(out, a.quick)
    bodies, data, failed = {}, {}, []
    for name in wanted:
        t = time.perf_counter()
        print(f"measuring {name} (load {load()}) ...", file=sys.stderr)
        try:
            data[name], bodies[name] = MEASUREMENTS[name](run)
            run.save(name, data[name])
            print(f"  {name}: {time.perf_counter() - t:.0f} s", file=sys.stderr)
        except (RuntimeError, KeyError, ValueError, json.JSONDecodeError) as e:
            failed.append(name)
            print(f"  {name} FAILED: {e}", file=sys.stderr)
    if "step" in data and not a.quick:
        scaling_figure(run, data["step"])
    if "frames" in data:
        bodies["readme-quickstart"] = readme_quickstart(data["frames"])
    if "step" in bodies:
        bodies["readme-speed"] = readme_speed(bodies["step"], data)
    latest = ROOT / "benches" / "results" / "latest"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(stamp)
    if a.quick:
        print("--quick: the documents are left as they are; results in " + str(out), file=sys.stderr)
        for name, body in bodies.items():
            print(f"\n## {name}\n{body}")
        return 1 if failed else 0
    for doc in DOCS:
        text = doc.read_text()
        for name in blocks_in(text):
            if name in bodies:
                text = replace_block(text, name, bodies[name])
        write_atomic(doc, text)
    missing = [n for n in bodies if not any(n in blocks_in(d.read_text()) for d in DOCS)]
    if missing:
        print(f"measured but no block in the documents: {missing}", file=sys.stderr)
    if failed:
        print(f"FAILED (their blocks keep the old text): {failed}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
