"""Batched environment steps against a numpy + scipy loop doing the same work.

    .venv/bin/python benches/python/bench_envs.py [--quick] [--gpu]

1. 64 environments x 16 agents on a 128 x 128 grid, random actions: one
   `CoverageVecEnv.step` (one native call, environments in parallel with rayon) against a
   Python loop over the environments doing the same per-environment work with numpy and
   scipy's cKDTree: move and clip, the density (a 3-term Gaussian mixture plus a floor) at
   every cell centre, the nearest agent of every cell, bincount masses and centroids, and
   the cost. The loop is timed twice: evaluating the density every step, and with each
   environment's density grid cached (what the engine does for a static density).
2. Environment-steps per second of `CoverageVecEnv` for 1, 64 and 1024 environments on the
   CPU backend (and with --gpu on the first wgpu adapter: one device and one submit a step for
   the whole batch, `swarmcover::BatchEngine`).

Timings are the median of repeated steps after a warm-up; the machine is printed first.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
from scipy.spatial import cKDTree

import swarmcover as sc
from swarmcover.envs import CoverageVecEnv

GRID = 128
AGENTS = 16
WORLD = 10.0


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


class NumpyCoverage:
    """The per-environment work of one step in numpy + scipy, looped over environments."""

    def __init__(self, num_envs: int, seed: int, cache_density: bool) -> None:
        rng = np.random.default_rng(seed)
        self.pos = rng.uniform(0.5, 9.5, size=(num_envs, AGENTS, 2))
        self.means = rng.uniform(1, 9, size=(num_envs, 3, 2))
        self.sigma2 = rng.uniform(0.3, 2.0, size=(num_envs, 3))
        self.weight = rng.uniform(0.5, 1.5, size=(num_envs, 3))
        c = (np.arange(GRID) + 0.5) * WORLD / GRID
        x, y = np.meshgrid(c, c)
        self.cells = np.stack([x.ravel(), y.ravel()], axis=1)
        self.area = (WORLD / GRID) ** 2
        self.cache = [self.density(b) for b in range(num_envs)] if cache_density else None

    def density(self, b: int) -> np.ndarray:
        q = self.cells
        psi = np.full(len(q), 0.01)
        for m, s2, w in zip(self.means[b], self.sigma2[b], self.weight[b]):
            d2 = np.sum((q - m) ** 2, axis=1)
            psi += w / (2 * np.pi * s2) * np.exp(-d2 / (2 * s2))
        return psi

    def step(self, actions: np.ndarray) -> np.ndarray:
        costs = np.empty(len(self.pos))
        for b in range(len(self.pos)):
            p = np.clip(self.pos[b] + np.clip(actions[b], -1, 1) * 0.1, 0, WORLD)
            self.pos[b] = p
            psi = self.cache[b] if self.cache is not None else self.density(b)
            d, owner = cKDTree(p).query(self.cells)
            wgt = psi * self.area
            mass = np.bincount(owner, weights=wgt, minlength=AGENTS)
            cx = np.bincount(owner, weights=wgt * self.cells[:, 0], minlength=AGENTS) / mass
            cy = np.bincount(owner, weights=wgt * self.cells[:, 1], minlength=AGENTS) / mass
            cost = np.bincount(owner, weights=wgt * d * d, minlength=AGENTS)
            costs[b] = cost.sum() / (mass.sum() * WORLD * WORLD)
            _ = (cx, cy)
        return costs


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, swarmcover {sc.__version__}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--gpu", action="store_true", help="also time backend='gpu'")
    args = ap.parse_args()
    repeats = 5 if args.quick else 20
    print(f"machine: {machine()}")

    rng = np.random.default_rng(0)
    b = 64
    env = CoverageVecEnv(b, AGENTS, grid=GRID, seed=0, backend="cpu", max_steps=10**9)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, size=(b, AGENTS, 2))
    t_batch = median_time(lambda: env.step(actions), repeats)
    np_fresh = NumpyCoverage(b, 0, cache_density=False)
    t_np = median_time(lambda: np_fresh.step(actions), max(3, repeats // 4))
    np_cached = NumpyCoverage(b, 0, cache_density=True)
    t_np_cached = median_time(lambda: np_cached.step(actions), max(3, repeats // 4))
    print(f"\n64 envs x {AGENTS} agents, {GRID}^2, one step:")
    print(f"  CoverageVecEnv.step (cpu)            {t_batch * 1e3:8.2f} ms")
    print(f"  numpy + cKDTree loop, density/step   {t_np * 1e3:8.2f} ms   ({t_np / t_batch:5.1f}x slower)")
    print(f"  numpy + cKDTree loop, cached density {t_np_cached * 1e3:8.2f} ms   ({t_np_cached / t_batch:5.1f}x slower)")

    backends = ["cpu"] + (["gpu"] if args.gpu else [])
    print("\nenvironment-steps per second (random actions):")
    print("| backend | envs | step (ms) | env-steps/s |")
    print("|---|---:|---:|---:|")
    for backend in backends:
        for n in (1, 64, 1024):
            try:
                e = CoverageVecEnv(n, AGENTS, grid=GRID, seed=1, backend=backend, max_steps=10**9)
            except sc.NoAdapterError as err:
                print(f"| gpu | - | no adapter: {err} | |")
                break
            e.reset(seed=1)
            a = rng.uniform(-1, 1, size=(n, AGENTS, 2))
            t = median_time(lambda: e.step(a), repeats if n < 1024 else max(3, repeats // 4))
            name = backend if backend == "cpu" else f"gpu ({e.batch.adapter})"
            print(f"| {name} | {n} | {t * 1e3:.2f} | {n / t:,.0f} |")
            del e


if __name__ == "__main__":
    main()
