"""Shared helpers: the CLI binary (for comparisons), an f64 numpy reference of the engine."""

from __future__ import annotations

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def cli_path() -> pathlib.Path:
    """The `swarmcover` binary built from this checkout (`cargo build --release`)."""
    p = pathlib.Path(os.environ.get("SWARMCOVER_BIN", ROOT / "target" / "release" / "swarmcover"))
    if not p.exists():
        pytest.fail(f"{p} is missing: run `cargo build --release` first (scripts/test does)")
    return p


def run_cli(args: list[str], stdin: str = "", cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(cli_path()), *args], input=stdin, capture_output=True, text=True, cwd=cwd, timeout=300
    )


def cell_centres(world, grid):
    """(H, W) arrays of cell-centre x and y, row 0 at y0 (the library's convention)."""
    x0, y0, x1, y1 = world
    w, h = grid
    xs = x0 + (np.arange(w) + 0.5) * (x1 - x0) / w
    ys = y0 + (np.arange(h) + 0.5) * (y1 - y0) / h
    return np.meshgrid(xs, ys)


def gauss_pdf(x, y, cx, cy, sigma2, w):
    return w / (2 * np.pi * sigma2) * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sigma2))


def reference(world, grid, psi, positions):
    """Exact f64 Voronoi integrals by brute force: labels (lowest index on ties), mass,
    centroid (own position when empty), cost and cell counts."""
    x, y = cell_centres(world, grid)
    p = np.asarray(positions, dtype=np.float64)
    d2 = (x[..., None] - p[:, 0]) ** 2 + (y[..., None] - p[:, 1]) ** 2
    labels = np.argmin(d2, axis=-1)
    x0, y0, x1, y1 = world
    area = (x1 - x0) * (y1 - y0) / (grid[0] * grid[1])
    flat = labels.ravel()
    n = len(p)
    mass = np.bincount(flat, weights=(psi * area).ravel(), minlength=n)
    mx = np.bincount(flat, weights=(psi * area * x).ravel(), minlength=n)
    my = np.bincount(flat, weights=(psi * area * y).ravel(), minlength=n)
    dist2 = np.take_along_axis(d2, labels[..., None], axis=-1)[..., 0]
    cost = np.bincount(flat, weights=(psi * area * dist2).ravel(), minlength=n)
    cells = np.bincount(flat, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = np.stack([mx / mass, my / mass], axis=1)
    empty = (cells == 0) | (mass <= 0)
    centroid[empty] = p[empty]
    return labels, mass, centroid, cost, cells


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
