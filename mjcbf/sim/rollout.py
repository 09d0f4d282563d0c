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
    """A run's record: one row per control step (N steps), plain arrays.

    ``simulate`` returns it; ``save`` and ``load`` write and read it as ``rollout.npz``.

    Attributes:
        t (numpy.ndarray): The time at the start of each control step [s], shape (N,).
        x (numpy.ndarray): The state, shape (N, n).
        u (numpy.ndarray): The applied input, shape (N, m).
        u_ref (numpy.ndarray): The nominal input, shape (N, m).
        z (numpy.ndarray): The task output, shape (N, d).
        z_ref (numpy.ndarray): The task reference, shape (N, d).
        h (numpy.ndarray): The barrier values, shape (N, k).
        sigma_min (numpy.ndarray): The smallest singular value of phi, shape (N,).
        qpos (numpy.ndarray): MuJoCo's positions, for rendering, shape (N, nq) (nq = 0 for a
            system without MuJoCo).
        filter_status (numpy.ndarray): The filter's status per step (int8, see
            ``STATUS_CODES``), shape (N,).
        filter_time_us (numpy.ndarray): The whole filter call [us], NaN without a filter,
            shape (N,).
        active (numpy.ndarray): The barrier rows tight at the solution (bool), shape (N, k).
        slack (numpy.ndarray): The QP's slack, shape (N,).
        max_violation (numpy.ndarray): The largest normalized CBF-row violation, shape (N,).
        substep_min_h (numpy.ndarray): Each barrier row's least value over control step i,
            its sample and every physics substep after it (= ``h`` where the plant has no
            substeps), shape (N, k); default empty (0, 0).
        substep_min_sigma (numpy.ndarray): The least sigma_min over control step i, the same
            way, shape (N,); default empty (0,).
        u_command (numpy.ndarray): With faults, the filter's command (``u`` is what the plant
            applied), shape (N, m); default empty (0, 0), and (0, m) without faults.
        dt (float): The control step [s]; default 0.0.
        barrier_labels (list[str]): A label per barrier row (k); default empty.
        complete (bool): Whether every step ran; default True.
        stop_reason (str): Why the run stopped early, in words; default ``""``.
        interrupted (bool): Whether Ctrl-C (or SIGTERM) stopped it; default False.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_ref: np.ndarray
    z: np.ndarray
    z_ref: np.ndarray
    h: np.ndarray
    sigma_min: np.ndarray
    qpos: np.ndarray
    filter_status: np.ndarray
    filter_time_us: np.ndarray
    active: np.ndarray
    slack: np.ndarray
    max_violation: np.ndarray
    substep_min_h: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    substep_min_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_command: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    dt: float = 0.0
    barrier_labels: list[str] = field(default_factory=list)
    complete: bool = True
    stop_reason: str = ""
    interrupted: bool = False

    @classmethod
    def allocate(
        cls, steps: int, n: int, m: int, d: int, labels: list[str], nq: int, dt: float
    ) -> Rollout:
        """Zeroed arrays for a run, filled in by the loop (no allocation there).

        Args:
            steps: The number of control steps N.
            n: The state dimension.
            m: The input dimension.
            d: The task dimension.
            labels: A label per barrier row (k of them).
            nq: MuJoCo's position count (0 without MuJoCo).
            dt: The control step [s].

        Returns:
            The rollout, ``t`` filled in, ``filter_time_us`` NaN.
        """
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
        """Keep the first control steps of every per-step array (in place).

        Args:
            steps: How many to keep.
        """
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                setattr(self, f.name, value[:steps])

    @property
    def steps(self) -> int:
        """The number of control steps recorded, N."""
        return len(self.t)

    def save(self, path: str | Path) -> None:
        """Write the rollout as a compressed ``.npz`` atomically (temporary file, then rename).

        Args:
            path: The file to write.

        Raises:
            OSError: The file cannot be written.
        """
        arrays = {}
        for f in fields(self):
            value = getattr(self, f.name)
            arrays[f.name] = np.asarray(value)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, allow_pickle=False, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Rollout:
        """Read a rollout that ``save`` wrote (fields it lacks take their defaults).

        Args:
            path: The ``.npz`` file.

        Returns:
            The rollout.

        Raises:
            OSError: The file cannot be read.
        """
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
