"""Type stubs of the native module `swarmcover._swarmcover` (re-exported by `swarmcover`)."""

from os import PathLike
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
World = tuple[float, float, float, float]
GridArg = int | tuple[int, int]

class NoAdapterError(RuntimeError):
    """No GPU adapter was found although backend="gpu" asked for one."""

class GpuError(RuntimeError):
    """The GPU device could not be opened, was lost, or hit a limit."""

class Density:
    """A density field Psi, parsed once from a SPEC or built from an image array."""

    def __init__(self, spec: str, world: World | None = None) -> None: ...
    @staticmethod
    def from_image(image: ArrayLike, world: World | None = None, scale: float = 1.0) -> Density: ...
    def values(self, points: ArrayLike, t: float = 0.0) -> npt.NDArray[np.float64]: ...

class CellResult:
    """One integration: per-agent read-only arrays in input order."""

    @property
    def mass(self) -> npt.NDArray[np.float64]: ...
    @property
    def centroid(self) -> npt.NDArray[np.float64]: ...
    @property
    def cost(self) -> npt.NDArray[np.float64]: ...
    @property
    def cells(self) -> npt.NDArray[np.int64]: ...
    @property
    def empty(self) -> npt.NDArray[np.bool_]: ...
    @property
    def neighbours(self) -> npt.NDArray[np.int64]: ...
    @property
    def total_mass(self) -> float: ...
    @property
    def total_cost(self) -> float: ...
    def __len__(self) -> int: ...

class Engine:
    """Density -> Voronoi labels -> per-cell mass, centroid and cost, on a GPU or the CPU."""

    def __init__(
        self,
        world: World | None = None,
        grid: GridArg | None = None,
        backend: str = "auto",
        labels: str = "auto",
        neighbours: bool = True,
        keep_labels: bool = True,
    ) -> None: ...
    def integrate(self, density: str | Density, positions: ArrayLike, t: float = 0.0) -> CellResult: ...
    def labels(self) -> npt.NDArray[np.int32]: ...
    def sample_density(self, density: str | Density, t: float = 0.0) -> npt.NDArray[np.float32]: ...
    @property
    def backend(self) -> str: ...
    @property
    def adapter(self) -> str: ...
    @property
    def world(self) -> World: ...
    @property
    def grid(self) -> tuple[int, int]: ...

class Simulation:
    """A closed-loop run of one scenario, stepped from Python."""

    def __init__(
        self,
        preset: str | None = None,
        *,
        scenario: str | PathLike[str] | None = None,
        controller: str | None = None,
        agents: int | None = None,
        grid: int | None = None,
        duration: float | None = None,
        dt: float | None = None,
        seed: int | None = None,
        gains: tuple[float, float] | None = None,
        backend: str = "auto",
    ) -> None: ...
    def step(self, n: int = 1) -> int: ...
    def run(self, until: float | None = None) -> int: ...
    def summary(self) -> dict[str, Any]: ...
    @property
    def t(self) -> float: ...
    @property
    def steps_done(self) -> int: ...
    @property
    def total_steps(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def poses(self) -> npt.NDArray[np.float64]: ...
    @property
    def targets(self) -> npt.NDArray[np.float64]: ...
    @property
    def estimates(self) -> npt.NDArray[np.float64]: ...
    @property
    def truth(self) -> npt.NDArray[np.float64]: ...
    @property
    def distance_errors(self) -> npt.NDArray[np.float64]: ...
    @property
    def coverage_cost(self) -> float: ...
    @property
    def consensus_error(self) -> float: ...
    @property
    def adapter(self) -> str: ...
    @property
    def scenario_toml(self) -> str: ...

def run(
    preset: str | None = None,
    *,
    scenario: str | PathLike[str] | None = None,
    out: str | PathLike[str] | None = None,
    frames: bool = False,
    duration: float | None = None,
    controller: str | None = None,
    gains: tuple[float, float] | None = None,
    seed: int | None = None,
    backend: str = "auto",
    agents: int | None = None,
    grid: int | None = None,
    dt: float | None = None,
    record_every: int | None = None,
    force: bool = False,
    video: bool = False,
    mcap: bool = False,
    plots: bool = True,
) -> dict[str, Any]: ...
def presets() -> list[str]: ...
def sweep_definition(
    preset: str | None = None,
    *,
    scenario: str | PathLike[str] | None = None,
    controllers: list[str] = ...,
    seeds: list[int] = ...,
    sets: list[str] = ...,
    duration: float | None = None,
    agents: int | None = None,
    grid: int | None = None,
    dt: float | None = None,
    record_every: int | None = None,
) -> str: ...
def sweep_ids(definition: str) -> list[str]: ...
def sweep_prepare(definition: str, out: str | PathLike[str], *, force: bool = False) -> None: ...
def sweep_run(
    definition: str,
    out: str | PathLike[str],
    *,
    only: str | None = None,
    jobs: int = 0,
    backend: str = "auto",
    frames: bool = False,
    force: bool = False,
    plots: bool = True,
) -> dict[str, Any]: ...
def sweep_collect(out: str | PathLike[str]) -> list[str]: ...

Info = tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]
]

class CoverageBatch:
    """B coverage environments stepped in one native call (see `swarmcover.envs`)."""

    def __init__(
        self,
        num_envs: int,
        num_agents: int,
        grid: GridArg | None = None,
        seed: int | None = None,
        *,
        world: World | None = None,
        dynamics: str = "holonomic",
        dt: float = 0.1,
        max_speed: float = 1.0,
        max_turn: float = 2.0,
        gains: tuple[float, float] | None = None,
        density: str | Density | None = None,
        components: tuple[int, int] = (1, 4),
        sigma2: tuple[float, float] = (0.3, 2.0),
        weight: tuple[float, float] = (0.5, 1.5),
        floor: float = 0.01,
        mixture_margin: float = 1.0,
        k_neighbours: int = 4,
        patch: tuple[int, float] | None = None,
        max_steps: int = 200,
        spawn_margin: float = 0.5,
        backend: str = "cpu",
    ) -> None: ...
    def reset(
        self, mask: ArrayLike | None = None, seeds: Sequence[int] | None = None
    ) -> tuple[npt.NDArray[np.float32], Info]: ...
    def step(
        self, actions: ArrayLike, reset_mask: ArrayLike | None = None
    ) -> tuple[
        npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], Info
    ]: ...
    def observe(self) -> npt.NDArray[np.float32]: ...
    def info(self) -> Info: ...
    def obs_bounds(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]: ...
    def neighbours(self, env: int) -> npt.NDArray[np.int64]: ...
    def masses(self, env: int) -> npt.NDArray[np.float64]: ...
    def episode_steps(self) -> npt.NDArray[np.int64]: ...
    def density(self, env: int) -> Density: ...
    def render(self, env: int = 0, width: int = 512, height: int = 512) -> npt.NDArray[np.uint8]: ...
    num_envs: int
    num_agents: int
    obs_dim: int
    dt: float
    max_speed: float
    max_turn: float
    max_steps: int
    dynamics: str
    world: World
    grid: tuple[int, int]
    adapter: str

class BgfBatch:
    """BGF for every unicycle of a CoverageBatch."""

    def __init__(self, num_envs: int, num_agents: int, params: str = "tuned") -> None: ...
    def act(self, batch: CoverageBatch) -> npt.NDArray[np.float64]: ...
    def estimates(self) -> npt.NDArray[np.float64]: ...
