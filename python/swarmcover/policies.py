"""Batched reference policies for :mod:`swarmcover.envs`.

* :class:`Lloyd` (holonomic agents): each agent heads for its Voronoi centroid,
  ``v = gain * (centroid - position)``, the classic Lloyd / Cortes descent of the coverage
  cost, expressed as the action ``v / max_speed`` clipped to [-1, 1]. It reads only the
  ``info`` the environments return, so it works for any batch shape.
* :class:`BGF` (unicycles): the paper's bounded-gain-forgetting composite adaptive
  controller, one instance per agent with its own estimate of the unknown actuator gains,
  sharing estimates with its Voronoi neighbours; it runs natively over the whole batch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._swarmcover import BgfBatch

__all__ = ["Lloyd", "BGF"]


class Lloyd:
    """Move towards the centroid: actions from ``info["position"]`` and ``info["centroid"]``.

    ``gain`` is ``k`` of ``p' = -k (p - C)`` (1/s); ``max_speed`` must match the
    environment's (m/s per action unit). Works on a single env's (N, 2) info or a vector
    env's (B, N, 2).
    """

    def __init__(self, gain: float = 2.0, max_speed: float = 1.0) -> None:
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"gain must be finite and > 0, got {gain}")
        if not (np.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed must be finite and > 0, got {max_speed}")
        self.gain = float(gain)
        self.max_speed = float(max_speed)

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        step = np.asarray(info["centroid"]) - np.asarray(info["position"])
        return np.clip(self.gain * step / self.max_speed, -1.0, 1.0).astype(np.float32)


class BGF:
    """The paper's BGF controller for every unicycle of an environment from ``swarmcover.envs``.

    ``params`` is ``"tuned"`` (the ``paper-tuned`` preset's set, under which the estimates
    converge) or ``"paper"`` (the printed values). Controllers restart whenever their
    environment starts an episode. Call it with the observation and info like :class:`Lloyd`
    (they are not needed: it reads the environment's native state directly).
    """

    def __init__(self, env: Any, params: str = "tuned") -> None:
        self.batch = env.unwrapped.batch if hasattr(env, "unwrapped") else env.batch
        self._single = self.batch.num_envs == 1 and not hasattr(env, "num_envs")
        self._native = BgfBatch(self.batch.num_envs, self.batch.num_agents, params)

    def __call__(self, obs: Any = None, info: dict[str, Any] | None = None) -> np.ndarray:
        actions = self._native.act(self.batch).astype(np.float32)
        return actions[0] if self._single else actions

    @property
    def estimates(self) -> np.ndarray:
        """Every agent's estimate of a = (1/b1, 1/b2): (B, N, 2)."""
        return self._native.estimates()
