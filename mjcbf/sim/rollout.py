"""A finished (or interrupted) simulation: plain arrays, saved as rollout.npz."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from mjcbf.storage.io import atomic_path

# Filter status codes stored per step in ``filter_status``.
STATUS_CODES = {"nominal": 0, "inactive": 1, "solved": 2, "relaxed": 3, "failed": 4}


@dataclass
class Rollout:
    t: np.ndarray  # (N,) [s] time at the start of each control step
    x: np.ndarray  # (N, n) state
    u: np.ndarray  # (N, m) applied input
    u_ref: np.ndarray  # (N, m) nominal input
    z: np.ndarray  # (N, d) task output
    z_ref: np.ndarray  # (N, d) task reference
    h: np.ndarray  # (N, k) barrier values
    sigma_min: np.ndarray  # (N,) smallest singular value of phi
    qpos: np.ndarray  # (N, nq) MuJoCo positions, for rendering
    filter_status: np.ndarray  # (N,) int, see STATUS_CODES
    filter_time_us: np.ndarray  # (N,) whole filter call [us] (NaN without filter)
    active: np.ndarray  # (N, k) bool, rows tight at the solution
    slack: np.ndarray  # (N,)
    max_violation: np.ndarray  # (N,) largest normalized CBF-row violation
    #: (N, k) each barrier row's least value over control step i: its sample and every
    #: physics substep after it (= h where the plant has no substeps)
    substep_min_h: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    #: (N,) the least sigma_min over control step i, the same way
    substep_min_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (N, m) with faults: the filter's command (``u`` is what the plant applied); else (0, m)
    u_command: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    dt: float = 0.0
    barrier_labels: list[str] = field(default_factory=list)
    complete: bool = True
    stop_reason: str = ""
    interrupted: bool = False  # stopped by Ctrl-C (or SIGTERM)

    @classmethod
    def allocate(
        cls, steps: int, n: int, m: int, d: int, labels: list[str], nq: int, dt: float
    ) -> Rollout:
        """Arrays for ``steps`` control steps, filled in by the loop (no allocation there)."""
        k = len(labels)
        return cls(
            t=np.arange(steps) * dt,
            x=np.zeros((steps, n)),
            u=np.zeros((steps, m)),
            u_ref=np.zeros((steps, m)),
            z=np.zeros((steps, d)),
            z_ref=np.zeros((steps, d)),
            h=np.zeros((steps, k)),
            sigma_min=np.zeros(steps),
            qpos=np.zeros((steps, nq)),
            filter_status=np.zeros(steps, dtype=np.int8),
            filter_time_us=np.full(steps, np.nan),
            active=np.zeros((steps, k), dtype=bool),
            slack=np.zeros(steps),
            max_violation=np.zeros(steps),
            substep_min_h=np.zeros((steps, k)),
            substep_min_sigma=np.zeros(steps),
            dt=dt,
            barrier_labels=list(labels),
        )

    def truncate(self, steps: int) -> None:
        """Keep the first ``steps`` control steps of every per-step array."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                setattr(self, f.name, value[:steps])

    @property
    def steps(self) -> int:
        return len(self.t)

    def save(self, path: str | Path) -> None:
        """Write rollout.npz atomically (temporary file, then rename)."""
        arrays = {}
        for f in fields(self):
            value = getattr(self, f.name)
            arrays[f.name] = np.asarray(value)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, allow_pickle=False, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Rollout:
        with np.load(path, allow_pickle=False) as data:
            kwargs = {}
            for f in fields(cls):
                if f.name not in data:
                    continue
                value = data[f.name]
                if f.name in ("dt",):
                    value = float(value)
                elif f.name in ("complete", "interrupted"):
                    value = bool(value)
                elif f.name == "stop_reason":
                    value = str(value)
                elif f.name == "barrier_labels":
                    value = [str(s) for s in value]
                kwargs[f.name] = value
        return cls(**kwargs)
