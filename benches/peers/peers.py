#!/usr/bin/env python3
"""Times swarmcover's integration step against the standard alternatives, same inputs, same run.

Peers (each computes every agent's Voronoi mass and centroid on the grid):
  numpy   brute-force nearest agent + np.bincount: one vectorised pass per agent keeping the
          running nearest for N <= 64, else chunked argmin of |p|^2 - 2 q.p through BLAS
  ckdtree scipy.spatial.cKDTree built on the agents each step, query(workers=-1) + np.bincount
  cc      KumarRobotics CoverageControl: CoverageSystem.ComputeVoronoiCells() (CGAL Voronoi
          polygons, then a walk over the map pixels inside each), its WorldIDF map built once
          beforehand (holding the same sampled mixture as the other peers; see class CC)
and swarmcover through `swarmcover bench --json --positions` on the CPU and the GPU backend:
by default its full simulation step (masses, centroids, costs and neighbour pairs), with
`--masses-only` just what the peers compute (`bench --no-neighbours --no-costs`).

Inputs follow CoverageControl's conventions: a side x side map at 1 m resolution (world
[0, side]^2 m: CoverageControl's Voronoi assumes pResolution = 1; other resolutions abort in
CGAL), and its default random IDF: 32 isotropic Gaussians, sigma ~ U(40, 50) m, scale (total
mass) ~ U(6, 10), means ~ U(0, side). Agents are uniform in the world, seeded.

Before a peer's time counts, its masses and centroids are checked against swarmcover's
(`swarmcover cells --backend cpu` on the same agents and density); a peer that disagrees is
reported and its time not used. See BENCHMARKS.md for how the conventions were matched.

Usage: env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python3 benches/peers/peers.py \
           [--swarmcover target/release/swarmcover] [--grids 512,1024] [--agents 5,32,100,1000]
"""

import argparse
import importlib.util
import json
import os
import pathlib
import site
import subprocess
import sys
import tempfile
import time
import types

import numpy as np
from scipy.spatial import cKDTree

# Tolerances of the agreement check, relative to swarmcover's f64 CPU result.
# numpy / cKDTree evaluate the same density at the same cell centres: only label ties and
# summation order differ.
TOL_EXACT = dict(mass=1e-9, centroid=1e-6)  # centroid in cell widths (metres here)
# CoverageControl integrates the same map, stored as float32 (relative rounding 6e-8 per cell).
TOL_CC = dict(mass=1e-6, centroid=1e-4)
# CoverageControl against the numpy reference run on CoverageControl's own map.
TOL_OWN = dict(mass=1e-6, centroid=1e-4)
# swarmcover's GPU backend: f32 density, fixed-point reduction (README: 1e-6 relative in mass,
# 1e-4 cell widths in centroid, plus rounding); above 512 agents it labels by jump flooding,
# which may mislabel a few grid cells (README: under 5e-3 of them), so one grid cell of a
# 100-cell Voronoi cell (1% of its mass) is allowed.
TOL_GPU = dict(mass=1e-2, centroid=0.1)


def mixture(side, seed):
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(0, side), rng.uniform(0, side), rng.uniform(40, 50), rng.uniform(6, 10))
        for _ in range(32)
    ]


def spec_of(gaussians):
    # swarmcover's gauss term is w times the normalised isotropic pdf: CoverageControl's
    # BivariateNormalDistribution(mean, sigma, scale) has the same meaning.
    return " + ".join(
        f"gauss:cx={mx!r},cy={my!r},sigma2={s * s!r},w={a!r}" for mx, my, s, a in gaussians
    )


def psi_at(gaussians, x, y):
    out = np.zeros(np.broadcast(x, y).shape)
    for mx, my, s, a in gaussians:
        out += a / (2 * np.pi * s * s) * np.exp(-((x - mx) ** 2 + (y - my) ** 2) / (2 * s * s))
    return out


class Grid:
    """Cell centres (i + 0.5, j + 0.5) m, row-major with row 0 at y = 0 (swarmcover's order)."""

    def __init__(self, side, gaussians, weights=None):
        c = np.arange(side) + 0.5
        self.side = side
        self.x = np.tile(c, side)
        self.y = np.repeat(c, side)
        self.q = np.stack([self.x, self.y], axis=1)
        self.q2 = (self.q**2).sum(axis=1)
        # psi * dA (dA = 1 m^2), or given weights (row-major)
        self.w = psi_at(gaussians, self.x, self.y) if weights is None else weights
        self.wx = self.w * self.x
        self.wy = self.w * self.y


def moments(grid, labels, n):
    m = np.bincount(labels, grid.w, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        cx = np.bincount(labels, grid.wx, n) / m
        cy = np.bincount(labels, grid.wy, n) / m
    return m, np.stack([cx, cy], axis=1)


def numpy_step(grid, p):
    n = len(p)
    if n <= 64:
        # Few agents: one vectorised pass per agent keeping the running nearest.
        best = np.full(len(grid.q), np.inf)
        labels = np.zeros(len(grid.q), dtype=np.intp)
        for k, (px, py) in enumerate(p):
            d = (grid.x - px) ** 2 + (grid.y - py) ** 2
            closer = d < best
            best[closer] = d[closer]
            labels[closer] = k
        return moments(grid, labels, n)
    p2 = (p**2).sum(axis=1)
    labels = np.empty(len(grid.q), dtype=np.intp)
    chunk = max(1024, (1 << 22) // n)
    for a in range(0, len(grid.q), chunk):
        # |q - p|^2 = |q|^2 - 2 q.p + |p|^2; |q|^2 does not change the argmin.
        d = p2[None, :] - 2.0 * (grid.q[a : a + chunk] @ p.T)
        labels[a : a + chunk] = d.argmin(axis=1)
    return moments(grid, labels, n)


def ckdtree_step(grid, p):
    _, labels = cKDTree(p).query(grid.q, workers=-1)
    return moments(grid, labels, len(p))


def load_cc_core():
    """Imports coverage_control._core without the package __init__ (which imports torch)."""
    roots = site.getsitepackages() + [site.getusersitepackages()] + sys.path
    for root in roots:
        d = pathlib.Path(root) / "coverage_control"
        so = sorted(d.glob("_core*.so"))
        if so:
            break
    else:
        raise ImportError("coverage_control/_core*.so not found (pip install coverage-control)")
    if "coverage_control" not in sys.modules:
        pkg = types.ModuleType("coverage_control")
        pkg.__path__ = [str(d)]
        sys.modules["coverage_control"] = pkg
    spec = importlib.util.spec_from_file_location("coverage_control._core", so[0])
    core = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(core)
    return core


class CC:
    """A CoverageSystem holding the density map, built once; positions are set per step.

    Two WorldIDFs are built: the Gaussian-mixture one (AddNormalDistribution + GenerateMap,
    CoverageControl's own map of the mixture), used only to report how far that map is from
    the mixture; and the one the CoverageSystem times, holding the mixture sampled at cell
    centres (swarmcover's and the other peers' map, as float32), so that every peer
    integrates the same numbers. ComputeVoronoiCells' cost does not depend on the values.
    """

    def __init__(self, core, side, gaussians, p, truncation, grid):
        self.core = core
        par = core.Parameters()
        par.pWorldMapSize = side
        par.pRobotMapSize = side  # smaller robot maps crash the constructor (segfault)
        par.pResolution = 1.0
        par.pTruncationBND = truncation
        par.pNumRobots = len(p)
        for k in ("pUpdateRobotMap", "pUpdateSensorView", "pUpdateExplorationMap", "pUpdateSystemMap"):
            if hasattr(par, k):
                setattr(par, k, False)
        mix = core.WorldIDF(par)
        for mx, my, s, a in gaussians:
            mix.AddNormalDistribution(core.BivariateNormalDistribution(core.Point2(mx, my), s, a))
        mix.GenerateMap()
        # Its map holds each Gaussian integrated over each pixel, scaled to a maximum of 1, and
        # is indexed [x][y]: transposed and unscaled, it is row-major psi * dA like ours.
        self.mix_map = np.asarray(mix.GetWorldMap(), dtype=np.float64).T.ravel() / mix.GetNormalizationFactor()
        del mix
        ours = np.ascontiguousarray(grid.w.reshape(side, side).T.astype(np.float32))
        idf = core.WorldIDF(par, ours)
        self.map = np.asarray(idf.GetWorldMap(), dtype=np.float64).T.ravel()
        self.sys = core.CoverageSystem(par, idf, self.points(p))

    def points(self, p):
        return self.core.PointVector([self.core.Point2(float(x), float(y)) for x, y in p])

    def step(self):
        self.sys.ComputeVoronoiCells()

    def result(self):
        cells = self.sys.GetVoronoiCells()
        return np.array([c.mass for c in cells]), np.array([c.centroid for c in cells])


def swarmcover_cells(exe, side, spec, csv, backend):
    out = subprocess.run(
        [exe, "cells", "--backend", backend, "--world", f"0,0,{side},{side}",
         "--grid", str(side), "--density", spec, "--agents", csv],
        check=True, capture_output=True, text=True,
    ).stdout
    rows = np.array([[float(f) for f in line.split(",")] for line in out.splitlines()[1:]])
    return rows[:, 1], rows[:, 2:4]


# `bench` flags that leave swarmcover's step with what the peers compute: masses and centroids.
MASSES_ONLY = ["--no-neighbours", "--no-costs"]


def swarmcover_bench(exe, side, spec, csv, backend, repeats, masses_only):
    out = subprocess.run(
        [exe, "bench", "--json", "--backend", backend, "--world", f"0,0,{side},{side}",
         "--grid", str(side), "--density", spec, "--positions", csv,
         "--repeats", str(repeats), "--budget", "120"] + (MASSES_ONLY if masses_only else []),
        check=True, capture_output=True, text=True,
    ).stdout
    r = json.loads(out)["results"][0]
    if r["ms_per_step"] is None:
        raise RuntimeError(r["skipped"])
    return r["ms_per_step"] / 1e3, r["backend_name"]


# Cells holding less than this fraction of the mean cell mass lie in the density's tails, where
# float32 maps (CoverageControl's, swarmcover's GPU) keep few significant digits: their
# errors are reported but do not decide agreement.
SIGNIFICANT = 1e-3


def disagreement(ref, got, significant=SIGNIFICANT):
    """Largest relative mass error and centroid error (m = cells) over the significant cells,
    and how many non-empty cells were left out as insignificant."""
    (m0, c0), (m1, c1) = ref, got
    nonempty = m0 > 0
    keep = m0 >= significant * m0.sum() / len(m0)
    dm = np.max(np.abs(m1[keep] - m0[keep]) / m0[keep])
    dc = np.max(np.abs(c1[keep] - c0[keep]))
    return dm, dc, int(nonempty.sum() - keep.sum())


def timed(f, repeats, budget):
    f()  # warm-up
    ts = []
    while len(ts) < repeats:
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
        if sum(ts) > budget:
            break
    return float(np.median(ts)), len(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_exe = os.environ.get("SWARMCOVER", "target/release/swarmcover")
    ap.add_argument("--swarmcover", default=default_exe, help="the swarmcover binary")
    ap.add_argument("--grids", default="512,1024")
    ap.add_argument("--agents", default="5,32,100,1000")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--own-repeats", type=int,
                    help="timed steps of swarmcover's own step (default --repeats): a step of a few ms is "
                         "cheap to repeat, and its median over more steps drifts less on a shared machine")
    ap.add_argument("--rounds", type=int, default=1,
                    help="time the cKDTree peer and swarmcover's CPU step this many times each, alternated, "
                         "and keep every round (a ratio from one round drifts with a shared machine's load)")
    ap.add_argument("--budget", type=float, default=20.0, help="seconds of timed steps per peer and config")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--truncation", type=float, default=8.0,
                    help="CoverageControl pTruncationBND (its default 2 cuts the Gaussians; 8 matches the untruncated pdf)")
    ap.add_argument("--cc-max-agents", type=int, default=1000,
                    help="CoverageSystem keeps a side^2 map per robot: about 12 GB at 1024^2 x 1000")
    ap.add_argument("--no-cc", action="store_true")
    ap.add_argument("--peers", default="numpy,ckdtree,cc",
                    help="which peers to time (the brute-force numpy peer is hopeless at 10^5 agents and up)")
    ap.add_argument("--no-gpu", action="store_true")
    ap.add_argument("--masses-only", action="store_true",
                    help="time swarmcover's step without neighbour pairs and costs (bench "
                         + " ".join(MASSES_ONLY) + "), computing only what the peers do")
    ap.add_argument("--json", help="also write the results here")
    a = ap.parse_args()
    for var in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
        if var in os.environ:
            print(f"note: {var}={os.environ[var]} is set (run with env -u {var})", file=sys.stderr)

    core, cc_error = None, None
    wanted = set(a.peers.split(","))
    if not a.no_cc and "cc" in wanted:
        try:
            core = load_cc_core()
        except Exception as e:  # report exactly why, keep the other peers
            cc_error = f"{type(e).__name__}: {e}"
            print(f"coverage-control unavailable: {cc_error}", file=sys.stderr)

    results = []
    tmp = tempfile.mkdtemp(prefix="swarmcover-peers-")
    for side in [int(s) for s in a.grids.split(",")]:
        gaussians = mixture(side, a.seed)
        spec = spec_of(gaussians)
        t = time.perf_counter()
        grid = Grid(side, gaussians)
        print(f"{side}^2: density grid built in {time.perf_counter() - t:.2f} s (untimed)", file=sys.stderr)
        for n in [int(s) for s in a.agents.split(",")]:
            rng = np.random.default_rng([a.seed, side, n])
            p = rng.uniform(0, side, (n, 2))
            csv = os.path.join(tmp, f"agents-{side}-{n}.csv")
            np.savetxt(csv, p, delimiter=",", fmt="%.17g")
            ref = swarmcover_cells(a.swarmcover, side, spec, csv, "cpu")
            row = dict(grid=side, n=n, peers={})

            def record(name, step, check, tol, budget=a.budget, extra=None):
                got = check()
                dm, dc, left = disagreement(ref, got)
                ok = dm <= tol["mass"] and dc <= tol["centroid"]
                entry = dict(mass_rel_err=dm, centroid_err_cells=dc, insignificant_cells=left)
                note = ""
                if extra is not None:
                    # The peer against the numpy reference on the peer's own density map,
                    # every non-empty cell: the Voronoi step itself must be exact.
                    em, ec, _ = disagreement(extra, got, significant=1e-300)
                    entry.update(own_map_mass_rel_err=em, own_map_centroid_err_cells=ec)
                    ok = ok and em <= TOL_OWN["mass"] and ec <= TOL_OWN["centroid"]
                    note = f" (on its own map, every cell: mass {em:.2e}, centroid {ec:.2e})"
                entry["agrees"] = bool(ok)
                if ok:
                    entry["s_per_step"], entry["steps"] = timed(step, a.repeats, budget)
                row["peers"][name] = entry
                print(f"{side}^2 N={n} {name}: mass {dm:.2e}, centroid {dc:.2e} cells "
                      f"({left} insignificant cells left out){note}: "
                      f"{'agrees' if ok else 'DISAGREES (time not counted)'}"
                      + (f", {entry['s_per_step'] * 1e3:.2f} ms/step" if ok else ""), file=sys.stderr)

            if "numpy" in wanted:
                record("numpy", lambda: numpy_step(grid, p), lambda: numpy_step(grid, p), TOL_EXACT)
            if "ckdtree" in wanted:
                record("ckdtree", lambda: ckdtree_step(grid, p), lambda: ckdtree_step(grid, p), TOL_EXACT)
            if core is not None and n <= a.cc_max_agents:
                t = time.perf_counter()
                cc = CC(core, side, gaussians, p, a.truncation, grid)
                print(f"{side}^2 N={n} cc: CoverageSystem + map built in {time.perf_counter() - t:.1f} s (untimed)",
                      file=sys.stderr)

                def cc_check():
                    cc.step()
                    return cc.result()

                own = Grid(side, None, weights=cc.map)
                _, own_labels = cKDTree(p).query(own.q)
                record("cc", cc.step, cc_check, TOL_CC, extra=moments(own, own_labels, n))
                # How far CoverageControl's own map of the mixture is from the mixture.
                mix = Grid(side, None, weights=cc.mix_map)
                mm, mc, left = disagreement(ref, moments(mix, own_labels, n))
                peak = grid.w.max()
                row["peers"]["cc"]["own_mixture_map"] = dict(
                    max_err_over_peak=float(np.abs(cc.mix_map - grid.w).max() / peak),
                    mass_rel_err=mm, centroid_err_cells=mc)
                print(f"{side}^2 N={n} cc: its own GenerateMap() of the mixture differs from the mixture by up to "
                      f"{np.abs(cc.mix_map - grid.w).max() / peak:.1e} of the peak; cells integrated on it would "
                      f"differ by {mm:.2e} in mass, {mc:.2e} cells in centroid", file=sys.stderr)
                del cc
            elif core is None and "cc" in wanted:
                row["peers"]["cc"] = dict(error=cc_error)
            for backend in ["cpu"] + ([] if a.no_gpu else ["gpu"]):
                name = f"swarmcover-{backend}"
                try:
                    if backend != "cpu":
                        dm, dc, _ = disagreement(ref, swarmcover_cells(a.swarmcover, side, spec, csv, backend))
                        if dm > TOL_GPU["mass"] or dc > TOL_GPU["centroid"]:
                            raise RuntimeError(f"disagrees with cpu: mass {dm:.2e}, centroid {dc:.2e}")
                        row["peers"][name] = dict(mass_rel_err=dm, centroid_err_cells=dc)
                        print(f"{side}^2 N={n} {name}: vs cpu mass {dm:.2e}, centroid {dc:.2e} cells",
                              file=sys.stderr)
                    s, where = swarmcover_bench(a.swarmcover, side, spec, csv, backend,
                                                a.own_repeats or a.repeats,
                                                a.masses_only)
                    row["peers"].setdefault(name, {}).update(s_per_step=s, where=where)
                    print(f"{side}^2 N={n} {name} ({where}): {s * 1e3:.2f} ms/step", file=sys.stderr)
                except (subprocess.CalledProcessError, RuntimeError) as e:
                    msg = getattr(e, "stderr", None) or str(e)
                    row["peers"][name] = dict(error=msg.strip())
                    print(f"{side}^2 N={n} {name}: {msg.strip()}", file=sys.stderr)
            alternate_rounds(a, row, lambda: ckdtree_step(grid, p),
                             lambda: swarmcover_bench(a.swarmcover, side, spec, csv, "cpu",
                                                      a.own_repeats or a.repeats, a.masses_only)[0])
            results.append(row)

    step = swarmcover_step(a.masses_only)
    print_table(results, step)
    if cc_error:
        print(f"\nCoverageControl not timed: {cc_error}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(results=results, cc_error=cc_error, swarmcover_step=step), f, indent=1)


def alternate_rounds(a, row, peer_step, own_seconds):
    """With --rounds R > 1: R - 1 more rounds of (the cKDTree peer, then swarmcover's CPU step)
    after the first, kept in row["rounds"] with each round's ratio (peer / swarmcover)."""
    peer, own = row["peers"].get("ckdtree", {}), row["peers"].get("swarmcover-cpu", {})
    if a.rounds <= 1 or "s_per_step" not in peer or "s_per_step" not in own:
        return
    peer_s, own_s = [peer["s_per_step"]], [own["s_per_step"]]
    for _ in range(a.rounds - 1):
        peer_s.append(timed(peer_step, a.repeats, a.budget)[0])
        own_s.append(own_seconds())
    ratios = [x / y for x, y in zip(peer_s, own_s)]
    row["rounds"] = dict(peer="ckdtree", peer_s=peer_s, own_s=own_s, ratios=ratios)
    print(f"{row['grid']}^2 N={row['n']}: {a.rounds} alternated rounds, cKDTree / swarmcover "
          + ", ".join(f"{r:.1f}x" for r in ratios), file=sys.stderr)


def swarmcover_step(masses_only):
    """What swarmcover's timed step computed, in words (for the table and the JSON)."""
    if masses_only:
        return "masses and centroids only, as the peers (bench " + " ".join(MASSES_ONLY) + ")"
    return "masses, centroids, costs and neighbour pairs (the peers: masses and centroids only)"


def ms(entry):
    if entry is None or "s_per_step" not in entry:
        return None
    return entry["s_per_step"] * 1e3


def print_table(results, step):
    print(f"swarmcover's step: {step}.\n")
    peers = ["numpy", "ckdtree", "cc"]
    ours = ["swarmcover-cpu", "swarmcover-gpu"]
    head = ["grid", "N"] + [f"{p} ms" for p in peers + ours] + [
        "cpu vs best peer", "cpu vs cc", "gpu vs best peer", "gpu vs cc"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in results:
        t = {k: ms(r["peers"].get(k)) for k in peers + ours}
        fmt = lambda v: "-" if v is None else f"{v:.2f}"
        best = min([t[p] for p in peers if t[p] is not None], default=None)
        cells = [f"{r['grid']}^2", str(r["n"])] + [fmt(t[k]) for k in peers + ours]
        for k in ours:
            for ref in (best, t["cc"]):
                cells.append("-" if ref is None or t[k] is None else f"{ref / t[k]:.2f}x")
        print("| " + " | ".join(cells) + " |")
    print("\nRatios: peer time / swarmcover time (above 1: swarmcover is faster). "
          "Peers whose masses or centroids disagreed are not timed ('-').")


if __name__ == "__main__":
    main()
