"""swarmcover: multi-agent coverage control on dense grids, from Python.

A density Psi over a 2-D world is sampled on a grid, every agent owns its Voronoi cell, and
each cell's mass, centroid and cost drive the agents. The numerics (density, jump-flood or
exact Voronoi labels, per-cell reductions) run as wgpu compute shaders on a GPU or on an
exact multi-threaded f64 CPU backend; this package is a thin layer over the Rust library.

    >>> import numpy as np, swarmcover as sc
    >>> eng = sc.Engine(world=(0, 0, 10, 10), grid=(256, 256), backend="cpu")
    >>> res = eng.integrate("gauss:cx=3,cy=3,sigma2=1,w=1 + uniform:value=0.01",
    ...                     np.array([[2.0, 2.0], [7.0, 6.0]]))
    >>> res.mass.shape, res.centroid.shape, eng.labels().shape
    ((2,), (2, 2), (256, 256))

Names: `Engine`, `Density`, `CellResult` (one integration), `Simulation` (the closed loop of
a scenario), `run` (a whole run written to a directory, like `swarmcover run`), `sweep` (many runs, locally
or on Ray, like `swarmcover sweep`), `envs`
(Gymnasium / PettingZoo environments, batched), `policies` (Lloyd and BGF reference
policies). Bad input raises `ValueError` with the library's one-line message; a missing GPU
adapter for `backend="gpu"` raises `NoAdapterError`.

Every call that does real work releases the GIL.
"""

from ._swarmcover import (
    CellResult,
    CoverageBatch,
    Density,
    Engine,
    GpuError,
    NoAdapterError,
    Simulation,
    __version__,
    presets,
    run,
)
from ._sweep import sweep

__all__ = [
    "CellResult",
    "CoverageBatch",
    "Density",
    "Engine",
    "GpuError",
    "NoAdapterError",
    "Simulation",
    "__version__",
    "envs",
    "policies",
    "presets",
    "run",
    "sweep",
]


def __getattr__(name: str):
    # `envs` needs gymnasium (and pettingzoo for the parallel env); import it on first use so
    # that the core package works without them.
    if name in ("envs", "policies"):
        import importlib

        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    raise AttributeError(f"module 'swarmcover' has no attribute {name!r}")
