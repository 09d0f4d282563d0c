"""Task-space references z_ref(t) and their rates zdot_ref(t)."""

from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: z_ref(t) and zdot_ref(t): a reference is any callable of time [s] giving both
Reference = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Waypoint:
    """One target of a :class:`WaypointReference`.

    Attributes:
        target (numpy.ndarray): The task-space target, shape (d,) [task units].
        until (float): When this target ends [s] (the next one starts).
    """

    target: np.ndarray
    until: float


class WaypointReference:
    """Piecewise-constant targets: target k holds until its ``until`` time (the last one after).

    Args:
        waypoints: The waypoints, their ``until`` times increasing.

    Raises:
        ValueError: ``waypoints`` is empty.

    Attributes:
        waypoints (list[Waypoint]): The waypoints.
    """

    def __init__(self, waypoints: Sequence[Waypoint]) -> None:
        if not waypoints:
            raise ValueError("at least one waypoint is required")
        self.waypoints = list(waypoints)
        self._ends = [float(w.until) for w in self.waypoints]
        # read-only: the loop records a target as it is, without a copy
        self._targets = np.array([w.target for w in self.waypoints], dtype=float)
        self._targets.flags.writeable = False
        self._zero = np.zeros(self._targets.shape[1])
        self._zero.flags.writeable = False

    def segment(self, t: float) -> int:
        """The active waypoint.

        Args:
            t: The time [s].

        Returns:
            Its index (the last one after the last ``until``).
        """
        return min(bisect.bisect_right(self._ends, t), len(self.waypoints) - 1)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference at a time.

        Args:
            t: The time [s].

        Returns:
            (z_ref (d,), zdot_ref = 0 (d,)), both read-only.
        """
        return self._targets[self.segment(t)], self._zero

    @property
    def targets(self) -> np.ndarray:
        """All targets, shape (number of waypoints, d), read-only."""
        return self._targets


class PathReference:
    """A polyline in the plane followed at constant speed, with a fixed reference orientation.

    z_ref(t) = (x(t), y(t), theta_ref) and zdot_ref = (vx, vy, 0): the needle's suturing path.
    Before ``start_time`` it holds the first point; after the end it holds the last.

    Args:
        points: The polyline's (x, y) points [m], shape (p, 2), p >= 2.
        speed: The speed along it [m/s], > 0.
        orientation: The fixed reference orientation theta_ref [rad].
        start_time: When the motion starts [s]; default 0.0.

    Raises:
        ValueError: Fewer than two (x, y) points, or ``speed`` not > 0.

    Attributes:
        points (numpy.ndarray): The points [m], shape (p, 2).
        speed (float): The speed [m/s].
        orientation (float): theta_ref [rad].
        start_time (float): The start [s].
        length (float): The polyline's length [m].
        end_time (float): When the last point is reached [s].
    """

    def __init__(self, points, speed: float, orientation: float, start_time: float = 0.0):
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError("a path needs at least two (x, y) points")
        if speed <= 0:
            raise ValueError("speed must be > 0")
        self.points, self.speed, self.orientation = pts, float(speed), float(orientation)
        self.start_time = float(start_time)
        seg = np.diff(pts, axis=0)
        self._lengths = np.linalg.norm(seg, axis=1)
        self._dirs = seg / np.where(self._lengths > 0, self._lengths, 1.0)[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._lengths)])
        self.length = float(self._cum[-1])
        self.end_time = self.start_time + self.length / self.speed

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference at a time.

        Args:
            t: The time [s].

        Returns:
            (z_ref = (x, y, theta_ref) [m, m, rad], zdot_ref = (vx, vy, 0) [m/s, m/s, rad/s]).
        """
        s = (t - self.start_time) * self.speed
        if s <= 0.0:
            p, v = self.points[0], np.zeros(2)
        elif s >= self.length:
            p, v = self.points[-1], np.zeros(2)
        else:
            k = min(int(np.searchsorted(self._cum, s, side="right")) - 1, len(self._lengths) - 1)
            p = self.points[k] + self._dirs[k] * (s - self._cum[k])
            v = self._dirs[k] * self.speed
        return np.array([p[0], p[1], self.orientation]), np.array([v[0], v[1], 0.0])

    def sample(self, n: int = 400) -> np.ndarray:
        """Points along the whole path, for plots and videos.

        Args:
            n: How many, evenly spaced in time; default 400.

        Returns:
            z_ref at each, shape (n, 3).
        """
        ts = np.linspace(self.start_time, self.end_time, n)
        return np.array([self(t)[0] for t in ts])
