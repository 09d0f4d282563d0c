"""Faults a real rig has, between the filter and the plant (the scenario's ``faults:``).

- measurement noise: the controller and the filter see x + n, n ~ N(0, diag(std^2)), drawn from
  a generator seeded by ``faults.seed`` (the same seed gives the same run);
- control delay: the plant applies the command of k control steps before (zero before the
  first k commands exist);
- actuator saturation: the plant clips each applied input to [-limit, limit];
- model mismatch: the plant is built with other parameters than the filter's model (the case
  says which: link lengths, coil moment, drag, coil model); see ``Case.build_plant``.

The rollout records the true state and the barrier values on the plant, the applied input as
``u`` and the filter's command as ``u_command``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FaultsConfig:
    """The ``faults`` section (every fault off by default; see mjcbf.sim.faults)."""

    seed: int = 0
    #: (n,) standard deviation of the state-measurement noise [state units]; None: none
    measurement_noise: np.ndarray | None = None
    #: [control steps] between the filter's command and the plant applying it
    control_delay: int = 0
    #: (m,) |u_j| <= limit_j at the plant [input units]; None: no saturation
    actuator_limit: np.ndarray | None = None
    #: the plant's parameters that differ from the filter's model (case-specific keys)
    model_mismatch: dict[str, float | str] = field(default_factory=dict)

    @property
    def on_the_loop(self) -> bool:
        """Whether the loop must measure, delay or clip (mismatch alone only changes the
        plant)."""
        return (
            self.measurement_noise is not None
            or self.control_delay > 0
            or self.actuator_limit is not None
        )

    def describe(self) -> dict:
        """For metrics.json: what was injected."""
        return {
            "seed": self.seed,
            "measurement_noise": _listed(self.measurement_noise),
            "control_delay": self.control_delay,
            "actuator_limit": _listed(self.actuator_limit),
            "model_mismatch": dict(self.model_mismatch),
        }


def _listed(a: np.ndarray | None) -> list[float] | None:
    return None if a is None else [float(v) for v in a]


__all__ = ["FaultInjector", "FaultsConfig"]


class FaultInjector:
    """One run's faults: a seeded noise generator and the queue of delayed commands."""

    @classmethod
    def of(cls, cfg: FaultsConfig | None, n_input: int) -> FaultInjector | None:
        """The injector of a scenario's ``faults`` (None where it has no noise, delay or
        saturation: the loop then runs as without faults)."""
        return cls(cfg, n_input) if cfg is not None and cfg.on_the_loop else None

    def __init__(self, cfg: FaultsConfig, n_input: int) -> None:
        self.cfg = cfg
        self._rng = np.random.default_rng(cfg.seed)
        self._noise = cfg.measurement_noise
        self._queue: deque[np.ndarray] = deque(np.zeros(n_input) for _ in range(cfg.control_delay))
        self._limit = cfg.actuator_limit

    def measure(self, x: np.ndarray) -> np.ndarray:
        """What the controller and the filter see of the true state x."""
        if self._noise is None:
            return x
        return x + self._noise * self._rng.standard_normal(x.shape)

    def actuate(self, u: np.ndarray) -> np.ndarray:
        """What the plant applies of the filter's command u this step."""
        if self._queue:
            self._queue.append(np.array(u, dtype=float))
            u = self._queue.popleft()
        if self._limit is not None:
            u = np.clip(u, -self._limit, self._limit)
        return u
