"""Joint-space objectives of the nominal controller: a posture, joint paths, the escape.

- :class:`Posture`: the null-space term ``(I - phi^+ phi) k (q_p - q)`` that pulls a redundant
  arm's free joints toward a posture without moving the task (mink's ``PostureTask`` with
  strict priority); its weight in the safety filter's cost is the filter's Gamma.
- :class:`JointPath`: a smooth straight path in joint space between two joint vectors, timed
  at a fraction of the rated speeds; its forward kinematics is a task reference that never
  asks for a pose the ranges forbid.
- :class:`StallDetector`: the task error has stopped shrinking while it is still above the
  tolerance: the nominal controller then follows the joint path to the waypoint's joints
  through the same filter (the escape; see docs/robustness.md for what it can and cannot do).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: A joint path's peak speed as a fraction of each joint's speed limit
PATH_SPEED_FRACTION = 0.5
#: [rad/s or m/s] the speed limit assumed for a joint path where none is given
DEFAULT_PATH_SPEED = 1.0
#: A joint path ends at most at this fraction of its segment's time
PATH_TIME_FRACTION = 0.7
#: [s] the window over which the stall detector looks for progress
STALL_WINDOW_S = 0.5
#: Progress: the task error shrinks over the window by at least this fraction of what the
#: nominal's gain alone would shrink it by (1 - exp(-kp window): 63 % at kp = 2 /s); a run
#: that creeps along a boundary at a tenth of that counts as stalled
STALL_PROGRESS = 0.25


@dataclass
class Posture:
    """A posture the free joints are pulled toward.

    Attributes:
        target: The posture q_p (n,) [rad or m], or a function of (t [s], segment index)
            giving it (or None: no posture in that segment).
        gain: k [1/s], > 0.
    """

    target: np.ndarray | Callable[[float, int], np.ndarray | None]
    gain: float = 1.0

    def at(self, t: float, segment: int) -> np.ndarray | None:
        """q_p at time t [s] in waypoint segment ``segment`` (None: no posture there)."""
        return self.target(t, segment) if callable(self.target) else self.target


def null_space_term(vt: np.ndarray, s: np.ndarray, u_posture: np.ndarray) -> np.ndarray:
    """``(I - phi^+ phi) u_posture``: the part of ``u_posture`` (m,) that moves no task row,
    from phi's thin SVD (rows of ``vt`` (k, m) with singular values ``s`` above numpy's
    pinv cutoff span phi's row space)."""
    cutoff = 1e-15 * max(vt.shape) * (float(s[0]) if s.size else 0.0)
    rows = vt[s > cutoff]
    return u_posture - rows.T @ (rows @ u_posture)


class JointPath:
    """q(t) = q0 + (q1 - q0) s((t - t0) / T), s(r) = 3 r^2 - 2 r^3 (zero speed at both ends).

    Args:
        q0: The start (n,) [rad or m].
        q1: The end (n,).
        t0: When it starts [s].
        duration: T [s], > 0.
    """

    def __init__(self, q0: np.ndarray, q1: np.ndarray, t0: float, duration: float) -> None:
        self.q0 = np.asarray(q0, dtype=float).copy()
        self.delta = np.asarray(q1, dtype=float) - self.q0
        self.t0, self.duration = float(t0), max(float(duration), 1e-9)

    @classmethod
    def timed(
        cls,
        q0: np.ndarray,
        q1: np.ndarray,
        t0: float,
        speed_limit: np.ndarray | None,
        latest: float | None = None,
    ) -> JointPath:
        """A path whose peak joint speed is :data:`PATH_SPEED_FRACTION` of ``speed_limit``
        (n,) [rad/s or m/s] (default :data:`DEFAULT_PATH_SPEED`), ending by ``latest`` [s]
        at the latest where given."""
        delta = np.abs(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))
        limit = DEFAULT_PATH_SPEED if speed_limit is None else np.asarray(speed_limit)
        # peak speed of the cubic profile: 1.5 |dq| / T
        duration = float(np.max(1.5 * delta / (PATH_SPEED_FRACTION * limit), initial=0.0))
        if latest is not None and latest > t0:
            duration = min(duration, latest - t0)
        return cls(q0, q1, t0, max(duration, 1e-3))

    @property
    def end(self) -> np.ndarray:
        """q1 (n,)."""
        return self.q0 + self.delta

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q(t) (n,), qdot(t) (n,)) [rad or m, per s]."""
        r = (t - self.t0) / self.duration
        if r <= 0.0:
            return self.q0.copy(), np.zeros_like(self.q0)
        if r >= 1.0:
            return self.q0 + self.delta, np.zeros_like(self.q0)
        s = r * r * (3.0 - 2.0 * r)
        ds = 6.0 * r * (1.0 - r) / self.duration
        return self.q0 + s * self.delta, ds * self.delta


class StallDetector:
    """Whether the task error has stopped shrinking: some group of task rows (the positions,
    the orientations) is above its tolerance and smaller than :data:`STALL_WINDOW_S` ago by
    less than :data:`STALL_PROGRESS` of what the gain ``kp`` alone would have taken off. (Per
    group: an orientation error that converges must not hide a position held short.)

    Args:
        dt: The control step [s].
        tolerance: The error norm below which a target counts as reached [task units], one
            per group.
        kp: The nominal's task gain [1/s] (its smallest row).
    """

    def __init__(self, dt: float, tolerance: float | tuple[float, ...], kp: float = 2.0) -> None:
        self.window = max(1, int(round(STALL_WINDOW_S / dt)))
        self.tolerance = np.atleast_1d(np.asarray(tolerance, dtype=float))
        expected = 1.0 - math.exp(-float(kp) * self.window * dt)
        self.progress = STALL_PROGRESS * expected
        self._errors = np.full((self.window, self.tolerance.size), math.inf)
        self._i = 0

    def reset(self) -> None:
        """A new target: forget the errors seen."""
        self._errors[:] = math.inf
        self._i = 0

    def stalled(self, error: float | np.ndarray) -> bool:
        """Record this step's error norm (one per group); whether the run has stalled."""
        e = np.broadcast_to(np.asarray(error, dtype=float), self.tolerance.shape)
        slot = self._i % self.window
        before = self._errors[slot].copy()  # one window ago (inf until the window is full)
        self._errors[slot] = e
        self._i += 1
        return bool(np.any((e > self.tolerance) & (e > (1.0 - self.progress) * before)))
