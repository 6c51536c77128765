"""Coverage-control environments: Gymnasium (single and batched) and PettingZoo.

All three wrap the native :class:`swarmcover.CoverageBatch`, which holds B independent
environments (each with its own engine, density and seeded generator) and steps them all in
one call, in parallel across environments on the CPU, with the GIL released.

The task (every choice documented here is the same for all three classes):

* **World and dynamics.** A 10 x 10 m world (``world=``), ``dt = 0.1`` s per step.
  ``dynamics="holonomic"`` (default): each agent's action ``a`` in [-1, 1]^2 is the velocity
  ``a * max_speed`` (m/s per axis, ``max_speed = 1``). ``dynamics="unicycle"``: the paper's
  robots, ``a = (u / max_speed, w / max_turn)`` (forward m/s, turn rad/s, ``max_turn = 2``),
  driven through true actuator gains ``gains=(b1, b2)`` (default (1, 1); e.g. (0.7, 1.3) as
  in ``sc.run``) that a policy is not told. Actions are clipped to [-1, 1] (NaN -> 0);
  positions are clamped to the world.
* **Density.** By default a random isotropic Gaussian mixture per episode, drawn from the
  environment's seeded generator: ``components=(1, 4)`` terms (uniform count), each with
  variance ``sigma2`` uniform in (0.3, 2.0) m^2, weight uniform in ``weight=(0.5, 1.5)``,
  mean uniform in the world less ``mixture_margin = 1`` m, plus a uniform ``floor = 0.01``.
  ``density=`` a SPEC string, a :class:`swarmcover.Density` or ``Density.from_image(...)``
  fixes it for every episode.
* **Start.** Positions uniform in the world less ``spawn_margin = 0.5`` m, headings uniform.
* **Observation** (float32, one row of D values per agent): own position (2, m); for
  unicycles ``cos(phi), sin(phi)`` (2); own Voronoi centroid (2, m); own cell mass as a
  fraction of the total (1); for each of the ``k_neighbours = 4`` nearest Voronoi neighbours
  (nearest first) its relative position (2, m) and a 1, zero-padded when there are fewer
  (3 each); with ``patch=(side, extent)`` the density on a side x side lattice spanning
  ``extent`` m centred on the agent, over its upper bound (0 outside the world).
* **Reward** (shared by the team): the decrease of the normalised coverage cost
  ``H = J / (M A)`` (the locational cost over the total mass over the world's area: a
  dimensionless mean squared distance to the nearest agent) relative to the episode's start:
  ``r_t = (H_{t-1} - H_t) / H_0``, so an episode's rewards add up to ``1 - H_T / H_0``.
* **End.** No termination; truncation after ``max_steps = 200`` steps (20 s).
* **info** (for the state the observation describes): ``"position"`` (N, 2),
  ``"centroid"`` (N, 2), ``"coverage_cost"`` (H), and ``"heading"`` (N,) for unicycles;
  batched with a leading B axis in :class:`CoverageVecEnv` (plus gymnasium's ``"_key"``
  masks).
* ``render_mode="rgb_array"``: the project's frame (density heat map, Voronoi borders,
  agents, centroids) as an (H, W, 3) uint8 array, ``render_size=(512, 512)``.

Other options (passed to :class:`swarmcover.CoverageBatch`): ``backend`` ("cpu" default,
"gpu", "auto"), ``grid`` (cells, default 128 x 128).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import gymnasium
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._swarmcover import CoverageBatch

__all__ = ["CoverageEnv", "CoverageVecEnv", "CoverageParallelEnv"]

_METADATA = {"render_modes": ["rgb_array"], "render_fps": 10}


def _spaces(batch: CoverageBatch) -> tuple[spaces.Box, spaces.Box]:
    lo, hi = batch.obs_bounds()
    n = batch.num_agents
    obs = spaces.Box(
        low=np.tile(lo, (n, 1)), high=np.tile(hi, (n, 1)), dtype=np.float32
    )
    act = spaces.Box(low=-1.0, high=1.0, shape=(n, 2), dtype=np.float32)
    return obs, act


def _seeds(seed: int | list[int] | None, num_envs: int) -> list[int] | None:
    """gymnasium's vector convention: an int seeds environment i with seed + i."""
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(num_envs)]
    seeds = [int(s) for s in seed]
    if len(seeds) != num_envs:
        raise ValueError(f"seed list must have {num_envs} entries, got {len(seeds)}")
    return seeds


def _check_render_mode(render_mode: str | None) -> None:
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f'render_mode must be None or "rgb_array", got {render_mode!r}')


class CoverageVecEnv(VectorEnv):
    """B coverage environments stepped in one native call (see the module docs).

    Autoreset follows gymnasium 1.x's default next-step mode
    (``metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP``): the step after an
    environment returns ``truncated`` (or ``terminated``) resets it, ignoring its action and
    returning its first observation with reward 0 and both flags False. ``reset(options=
    {"reset_mask": mask})`` resets only the environments in the mask.
    """

    metadata = {**_METADATA, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        num_agents: int = 8,
        grid: int | tuple[int, int] = 128,
        seed: int | None = None,
        *,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (512, 512),
        **options: Any,
    ) -> None:
        _check_render_mode(render_mode)
        self.batch = CoverageBatch(num_envs, num_agents, grid, seed, **options)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.render_size = render_size
        self.single_observation_space, self.single_action_space = _spaces(self.batch)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def _info(self, info: tuple) -> dict[str, Any]:
        position, centroid, cost, heading = info
        out: dict[str, Any] = {
            "position": position,
            "centroid": centroid,
            "coverage_cost": cost,
        }
        if self.batch.dynamics == "unicycle":
            out["heading"] = heading
        mask = np.ones(self.num_envs, dtype=bool)
        for key in list(out):
            out[f"_{key}"] = mask
        return out

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
        obs, info = self.batch.reset(mask, _seeds(seed, self.num_envs))
        if mask is None:
            self._autoreset[:] = False
        else:
            self._autoreset[mask] = False
        return obs, self._info(info)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.batch.step(actions, self._autoreset)
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, self._info(info)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One (H, W, 3) uint8 frame per environment, with ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        w, h = self.render_size
        return tuple(self.batch.render(i, w, h) for i in range(self.num_envs))


class _OneWorld:
    """What the single-world environments share: one ``CoverageBatch`` world and its frames."""

    def _open_world(
        self,
        num_agents: int,
        grid: int | tuple[int, int],
        seed: int | None,
        render_mode: str | None,
        render_size: tuple[int, int],
        options: dict[str, Any],
    ) -> None:
        _check_render_mode(render_mode)
        self.batch = CoverageBatch(1, num_agents, grid, seed, **options)
        self.render_mode = render_mode
        self.render_size = render_size

    def render(self) -> np.ndarray | None:
        """The current frame as (H, W, 3) uint8, with ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        w, h = self.render_size
        return self.batch.render(0, w, h)


class CoverageEnv(_OneWorld, gymnasium.Env):
    """One coverage environment as a ``gymnasium.Env`` (see the module docs).

    Observations are (N, D) float32 and actions (N, 2) in [-1, 1], one row per agent.
    """

    metadata = _METADATA

    def __init__(
        self,
        num_agents: int = 8,
        grid: int | tuple[int, int] = 128,
        seed: int | None = None,
        *,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (512, 512),
        **options: Any,
    ) -> None:
        self._open_world(num_agents, grid, seed, render_mode, render_size, options)
        self.observation_space, self.action_space = _spaces(self.batch)

    def _info(self, info: tuple) -> dict[str, Any]:
        position, centroid, cost, heading = info
        out: dict[str, Any] = {
            "position": position[0],
            "centroid": centroid[0],
            "coverage_cost": float(cost[0]),
        }
        if self.batch.dynamics == "unicycle":
            out["heading"] = heading[0]
        return out

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.batch.reset(None, None if seed is None else [int(seed)])
        return obs[0], self._info(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        obs, reward, terminated, truncated, info = self.batch.step(action[None])
        return (
            obs[0],
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            self._info(info),
        )


def _parallel_base():
    try:
        from pettingzoo import ParallelEnv
    except ImportError:  # pragma: no cover - pettingzoo is optional
        return object
    return ParallelEnv


class CoverageParallelEnv(_OneWorld, _parallel_base()):
    """One coverage environment as a PettingZoo ``ParallelEnv`` (see the module docs).

    Agents are ``"agent_0" ... "agent_{N-1}"``; each observes its own (D,) row and acts with
    a (2,) action; every agent gets the team reward. All agents are truncated together after
    ``max_steps``, after which ``agents`` is empty until the next ``reset``. Each agent's info
    holds its ``"position"`` (2,), ``"centroid"`` (2,) and the team's ``"coverage_cost"``.
    """

    metadata = {**_METADATA, "name": "swarmcover_coverage_v0", "is_parallelizable": True}

    def __init__(
        self,
        num_agents: int = 8,
        grid: int | tuple[int, int] = 128,
        seed: int | None = None,
        *,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (512, 512),
        **options: Any,
    ) -> None:
        self._open_world(num_agents, grid, seed, render_mode, render_size, options)
        self.possible_agents = [f"agent_{i}" for i in range(num_agents)]
        self.agents: list[str] = []
        obs, act = _spaces(self.batch)
        self._observation_space = spaces.Box(obs.low[0], obs.high[0], dtype=np.float32)
        self._observation_spaces = {
            a: spaces.Box(obs.low[0], obs.high[0], dtype=np.float32) for a in self.possible_agents
        }
        self._action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents
        }
        self.observation_spaces = self._observation_spaces
        self.action_spaces = self._action_spaces

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    def _split(self, obs: np.ndarray, info: tuple) -> tuple[dict, dict]:
        position, centroid, cost, heading = info
        observations = {a: obs[0, i] for i, a in enumerate(self.possible_agents)}
        infos = {}
        for i, a in enumerate(self.possible_agents):
            infos[a] = {
                "position": position[0, i],
                "centroid": centroid[0, i],
                "coverage_cost": float(cost[0]),
            }
            if self.batch.dynamics == "unicycle":
                infos[a]["heading"] = float(heading[0, i])
        return observations, infos

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        obs, info = self.batch.reset(None, None if seed is None else [int(seed)])
        self.agents = list(self.possible_agents)
        return self._split(obs, info)

    def step(self, actions: dict[str, np.ndarray]):
        if not self.agents:
            raise ValueError("the episode is over: call reset() first")
        a = np.zeros((1, len(self.possible_agents), 2))
        for i, agent in enumerate(self.possible_agents):
            if agent in actions:
                a[0, i] = actions[agent]
        obs, reward, terminated, truncated, info = self.batch.step(a)
        observations, infos = self._split(obs, info)
        r, term, trunc = float(reward[0]), bool(terminated[0]), bool(truncated[0])
        live = self.agents
        rewards = {ag: r for ag in live}
        terms = {ag: term for ag in live}
        truncs = {ag: trunc for ag in live}
        observations = {ag: observations[ag] for ag in live}
        infos = {ag: infos[ag] for ag in live}
        if term or trunc:
            self.agents = []
        return observations, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """The global state: every agent's observation row, (N, D)."""
        return self.batch.observe()[0]

    def close(self) -> None:
        pass
