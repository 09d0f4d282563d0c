"""Detours around the singular set: a joint-space path to a regular configuration of a pose.

Where the straight joint path from the arm to a waypoint's joints crosses the singular set,
the filter holds the arm on the boundary sigma_min = sqrt(eps) and the run stalls (a local
deadlock). :class:`DetourPlanner` looks, once per waypoint or escape, for a way around:

1. **Goal configurations.** The waypoint's own joints and other inverse-kinematics solutions
   of its pose (damped least squares from seeded starts: the arm's state, the waypoint's
   joints, uniform draws in the ranges), each joint moved by +-2 pi toward the arm where its
   range allows; kept when inside the ranges with sigma_min >= :data:`GOAL_REGULAR` sqrt(eps).
   A 6R arm such as the UR5e has its solutions in different aspects, separated by the singular
   set; one in the arm's own aspect is the reachable one. A redundant arm (the Panda) has a
   self-motion family per pose: the seeds give several members.
2. **A clear path.** Straight to a goal where every sample on it stays inside the ranges at
   sigma_min >= :data:`PATH_CLEAR` sqrt(eps), nearest goal first; else a bidirectional RRT
   (RRT-connect: one tree from the arm, one rooted at the goals) of at most
   :data:`RRT_ITERATIONS` iterations and :data:`CHECK_BUDGET` sigma_min evaluations (so a
   search that finds nothing gives up in about a second), then shortcut. Seeded: the same
   call plans the same path.
3. The controller follows the via-points (:class:`JointPolyline`) through the same safety
   filter, so every row still holds while it does.

What it cannot promise: a sampling planner with a bounded budget may miss a path that exists,
and its path is checked at samples (:data:`CHECK_STEP` apart), not between them; where the
path dips between samples the filter holds the arm, as on any reference. A goal given as a
pose only (no joints) is not planned for.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mjcbf.systems.base import ControlAffineSystem

#: goal configurations: sigma_min >= GOAL_REGULAR sqrt(eps)
GOAL_REGULAR = 1.5
#: path samples: sigma_min >= PATH_CLEAR sqrt(eps)
PATH_CLEAR = 1.2
#: [rad or m] how far inside the ranges an IK goal must lie (a joint-range row slows the last
#: approach to its boundary at the rate gamma: a goal on it is reached only slowly)
GOAL_INSET = 0.1
#: [rad or m] the largest joint step between two checked samples of a path
CHECK_STEP = 0.04
#: inverse kinematics: random seeds (besides the arm's state and the waypoint's joints)
IK_SEEDS = 16
IK_ITERATIONS = 80
#: the pose error [task units] under which an IK solution is accepted
IK_TOLERANCE = 1e-6
#: the goals the straight check and the RRT consider (nearest first)
MAX_GOALS = 8
#: RRT-connect budget: iterations, and each extension's length [rad or m, speed-weighted]
RRT_ITERATIONS = 300
RRT_STEP = 0.5
#: shortcut attempts on a found path
SHORTCUTS = 40
#: sigma_min evaluations a path search may spend (about 50 us each): it gives up after them
CHECK_BUDGET = 20000
#: nodes a tree of the RRT may hold
MAX_NODES = 1500
#: a planned path squeezed into its waypoint's time peaks at most at this fraction of the limits
MAX_FIT_FRACTION = 0.9


@dataclass
class Plan:
    """A planned detour.

    Attributes:
        points: The via-points, the arm's state first and a goal configuration last (n,) each.
        goal: 'waypoint' (the waypoint's own joints) or 'ik' (another solution of its pose).
        method: 'straight' or 'rrt'.
        planning_time_s: The wall time the plan took [s].
        goals_found: How many regular goal configurations were found.
    """

    points: list[np.ndarray]
    goal: str
    method: str
    planning_time_s: float
    goals_found: int


@dataclass
class PlanAttempt:
    """What one call to :meth:`DetourPlanner.plan` did (found or not), for the metrics."""

    found: bool
    planning_time_s: float
    goals_found: int
    method: str = ""
    points: int = 0
    extra: dict = field(default_factory=dict)


class DetourPlanner:
    """Plans a joint-space path to a regular configuration of a waypoint's pose.

    Args:
        kinematics: A copy of the arm whose state the planner may set (never the simulated
            one): ``task``, ``task_jacobian``, ``task_error``, ``phi_svd``.
        lower: The joints' lower bounds (n,) the path keeps to [rad or m] (the ranges less
            the barrier's margin).
        upper: The upper bounds (n,).
        threshold: sqrt(eps), the filter's sigma_min floor.
        speed_limit: The joints' speed limits (n,) [rad/s or m/s], which weigh the joints in
            the planner's distance (None: all alike).
        seed: The random generator's seed (the same seed and call give the same plan).

    Attributes:
        attempts (list[PlanAttempt]): Every call's outcome.
    """

    def __init__(
        self,
        kinematics: ControlAffineSystem,
        lower: np.ndarray,
        upper: np.ndarray,
        threshold: float,
        speed_limit: np.ndarray | None = None,
        seed: int = 0,
    ) -> None:
        self.kin = kinematics
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.maximum(np.asarray(upper, dtype=float), self.lower)
        self.threshold = float(threshold)
        n = self.lower.size
        v = np.ones(n) if speed_limit is None else np.broadcast_to(speed_limit, (n,))
        self.weight = float(np.min(v)) / np.asarray(v, dtype=float)  # time-like distance
        self.seed = int(seed)
        self.attempts: list[PlanAttempt] = []
        self._checks = 0
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        self._draw_lo, self._draw_hi = lo, hi
        self._wide = (hi - lo) > 2 * math.pi  # a revolute joint that turns more than once
        inset = np.minimum(GOAL_INSET, 0.25 * (hi - lo))
        self._ik_lo, self._ik_hi = lo + inset, hi - inset

    # --- checks ----------------------------------------------------------------------------
    def sigma(self, q: np.ndarray) -> float:
        """sigma_min of phi at q."""
        return float(self.kin.phi_svd(q)[1][-1])

    def inside(self, q: np.ndarray) -> bool:
        """Whether q is inside the ranges the path keeps to."""
        return bool(np.all((q >= self.lower) & (q <= self.upper)))

    def regular_goal(self, q: np.ndarray, inset: float = 0.0) -> bool:
        """Inside the ranges (less ``inset``) and sigma_min >= GOAL_REGULAR sqrt(eps)."""
        inside = bool(np.all((q >= self.lower + inset) & (q <= self.upper - inset)))
        return inside and self.sigma(q) >= GOAL_REGULAR * self.threshold

    def clear(self, a: np.ndarray, b: np.ndarray, floor: float | None = None) -> bool:
        """Whether every sample of the straight path a -> b (not a itself) is inside the
        ranges at sigma_min >= ``floor`` (default PATH_CLEAR sqrt(eps))."""
        floor = PATH_CLEAR * self.threshold if floor is None else floor
        steps = max(1, int(math.ceil(float(np.max(np.abs(b - a), initial=0.0)) / CHECK_STEP)))
        # the far end first: most blocked edges fail there or in the middle
        for s in (1.0, *np.linspace(0.0, 1.0, steps + 1)[1:-1]):
            q = a + s * (b - a)
            self._checks += 1
            if not self.inside(q) or self.sigma(q) < floor:
                return False
        return True

    def _distance(self, a: np.ndarray, b: np.ndarray) -> float:
        return float(np.linalg.norm(self.weight * (b - a)))

    # --- goals -----------------------------------------------------------------------------
    def _ik(self, q: np.ndarray, z_goal: np.ndarray) -> np.ndarray | None:
        kin, lam2 = self.kin, 1e-4
        lo, hi = self._ik_lo, self._ik_hi
        q = np.clip(q, lo, hi)
        for _ in range(IK_ITERATIONS):
            e = kin.task_error(z_goal, kin.task(q))
            if float(np.linalg.norm(e)) < IK_TOLERANCE:
                return q
            jac = kin.task_jacobian(q)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(len(e)), e)
            step = float(np.max(np.abs(dq), initial=0.0))
            if step > 0.5:
                dq *= 0.5 / step
            q = np.clip(q + dq, lo, hi)
        e = kin.task_error(z_goal, kin.task(q))
        return q if float(np.linalg.norm(e)) < IK_TOLERANCE else None

    def _toward(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        """q with each wide joint moved by a multiple of 2 pi nearest to x, inside its range."""
        out = q.copy()
        for j in np.flatnonzero(self._wide):
            best = out[j]
            for k in range(-2, 3):
                c = q[j] + 2 * math.pi * k
                if self.lower[j] <= c <= self.upper[j] and abs(c - x[j]) < abs(best - x[j]):
                    best = c
            out[j] = best
        return out

    def goals(
        self, x: np.ndarray, q_goal: np.ndarray | None, z_goal: np.ndarray
    ) -> list[tuple[np.ndarray, str]]:
        """Regular goal configurations of the pose ``z_goal``, nearest to x first, each with
        where it came from ('waypoint' or 'ik')."""
        rng = np.random.default_rng(self.seed)
        found: list[tuple[np.ndarray, str]] = []

        def add(q: np.ndarray | None, source: str) -> None:
            if q is None:
                return
            q = self._toward(q, x)
            if not self.regular_goal(q, 0.0 if source == "waypoint" else GOAL_INSET - 1e-9):
                return
            if any(float(np.max(np.abs(q - g))) < 1e-2 for g, _ in found):
                return
            found.append((q, source))

        if q_goal is not None:
            add(np.asarray(q_goal, dtype=float), "waypoint")
        seeds = [x] + ([] if q_goal is None else [np.asarray(q_goal, dtype=float)])
        seeds += [rng.uniform(self._draw_lo, self._draw_hi) for _ in range(IK_SEEDS)]
        for s in seeds:
            add(self._ik(np.asarray(s, dtype=float), z_goal), "ik")
        if self.lower.size >= 6:  # each solution's wrist flipped: a seed for another aspect
            for q, _ in list(found):
                add(self._ik(wrist_flip(q), z_goal), "ik")
        found.sort(key=lambda g: self._distance(x, g[0]))
        return found[:MAX_GOALS]

    # --- the path --------------------------------------------------------------------------
    def plan(self, x: np.ndarray, q_goal: np.ndarray | None, z_goal: np.ndarray) -> Plan | None:
        """A clear path from x to a regular configuration of ``z_goal`` (None: none found).

        Args:
            x: The arm's joints (n,).
            q_goal: The waypoint's joints (n,), or None.
            z_goal: The waypoint's pose (d,).
        """
        started = time.perf_counter()
        self._checks = 0
        x = np.asarray(x, dtype=float)
        goals = self.goals(x, q_goal, z_goal)
        # the arm may be on the boundary (stuck): paths leave it without losing sigma_min
        start_floor = min(PATH_CLEAR * self.threshold, self.sigma(x) - 1e-3)
        result: tuple[list[np.ndarray], str, str] | None = None
        for g, source in goals:
            if self.clear(x, g, start_floor):
                result = ([x, g], source, "straight")
                break
        if result is None and goals:
            found = self._rrt_connect(x, goals, start_floor)
            if found is not None:
                points, source = found
                result = (self._shortcut(points, start_floor), source, "rrt")
        elapsed = time.perf_counter() - started
        self.attempts.append(
            PlanAttempt(
                found=result is not None,
                planning_time_s=elapsed,
                goals_found=len(goals),
                method="" if result is None else result[2],
                points=0 if result is None else len(result[0]),
            )
        )
        if result is None:
            return None
        return Plan(result[0], result[1], result[2], elapsed, len(goals))

    def _floor(self, a_is_start: bool, start_floor: float) -> float:
        return start_floor if a_is_start else PATH_CLEAR * self.threshold

    def _rrt_connect(
        self, x: np.ndarray, goals: list[tuple[np.ndarray, str]], start_floor: float
    ) -> tuple[list[np.ndarray], str] | None:
        """RRT-connect: tree A from x, tree B rooted at the goals; the joined path."""
        rng = np.random.default_rng(self.seed + 1)
        # each tree: nodes, parent indices (-1: a root), and for B each root's goal source
        a_nodes, a_parent = [x], [-1]
        b_nodes = [g for g, _ in goals]
        b_parent = [-1] * len(goals)
        b_source = [s for _, s in goals]
        trees = [(a_nodes, a_parent, True), (b_nodes, b_parent, False)]

        def extend(nodes: list, parent: list, from_start: bool, target: np.ndarray) -> int | None:
            """One step of the tree toward target; the new node's index (None: blocked)."""
            if self._checks > CHECK_BUDGET or len(nodes) >= MAX_NODES:
                return None
            d = np.linalg.norm(self.weight * (np.asarray(nodes) - target), axis=1)
            i = int(np.argmin(d))
            q = nodes[i]
            gap = float(d[i])
            new = target if gap <= RRT_STEP else q + (target - q) * (RRT_STEP / gap)
            a_end = from_start and parent[i] == -1  # an edge from the arm's own state
            if not self.clear(q, new, self._floor(a_end, start_floor)):
                return None
            nodes.append(new)
            parent.append(i)
            return len(nodes) - 1

        def connect(nodes: list, parent: list, from_start: bool, target: np.ndarray) -> int | None:
            while True:
                k = extend(nodes, parent, from_start, target)
                if k is None:
                    return None
                if self._distance(nodes[k], target) < 1e-9:
                    return k

        def branch(nodes: list, parent: list, k: int) -> list[np.ndarray]:
            out = []
            while k != -1:
                out.append(nodes[k])
                k = parent[k]
            return out

        for it in range(RRT_ITERATIONS):
            if self._checks > CHECK_BUDGET:
                return None
            (n1, p1, s1), (n2, p2, s2) = trees if it % 2 == 0 else trees[::-1]
            target = rng.uniform(self._draw_lo, self._draw_hi)
            k = extend(n1, p1, s1, target)
            if k is None:
                continue
            j = connect(n2, p2, s2, n1[k])
            if j is None:
                continue
            ka, kb = (k, j) if s1 else (j, k)
            path_a = branch(a_nodes, a_parent, ka)[::-1]  # x ... joint
            path_b = branch(b_nodes, b_parent, kb)  # joint ... goal root
            root = kb
            while b_parent[root] != -1:
                root = b_parent[root]
            return path_a + path_b[1:], b_source[root]
        return None

    def _shortcut(self, points: list[np.ndarray], start_floor: float) -> list[np.ndarray]:
        """Drop via-points where the straight path between their neighbours is clear."""
        rng = np.random.default_rng(self.seed + 2)
        pts = list(points)
        for _ in range(SHORTCUTS):
            if len(pts) <= 2:
                break
            i, j = sorted(rng.choice(len(pts), 2, replace=False).tolist())
            if j - i < 2:
                continue
            if self.clear(pts[i], pts[j], self._floor(i == 0, start_floor)):
                pts = pts[: i + 1] + pts[j:]
        return pts


def wrist_flip(q: np.ndarray) -> np.ndarray:
    """(.., q_{n-2} + pi, -q_{n-1}, q_n + pi): for a wrist whose last three axes meet (or,
    like the UR's, nearly), the same pose in the other wrist aspect; a seed for IK."""
    out = np.asarray(q, dtype=float).copy()
    out[-3] += math.pi
    out[-2] = -out[-2]
    out[-1] += math.pi
    return out


class JointPolyline:
    """q(t) along the via-points ``points`` (a polyline in joint space), with one smooth time
    profile s(r) = 3 r^2 - 2 r^3 over its whole length (zero speed at both ends; the direction
    turns at the via-points). Length is speed-weighted: a segment's is max_j |dq_j| / v_j.

    Args:
        points: The via-points (k >= 2, each (n,)) [rad or m].
        t0: When it starts [s].
        speed_limit: The joints' speed limits (n,) [rad/s or m/s] (None: 1).
        fraction: The peak speed as a fraction of the limits.
        latest: Where given, the time [s] by which it should end: the peak speed rises up to
            :data:`MAX_FIT_FRACTION` of the limits to end by then.
    """

    def __init__(
        self,
        points: list[np.ndarray],
        t0: float,
        speed_limit: np.ndarray | None,
        fraction: float = 0.5,
        latest: float | None = None,
    ) -> None:
        self.points = np.array([np.asarray(p, dtype=float) for p in points])
        n = self.points.shape[1]
        v = np.ones(n) if speed_limit is None else np.broadcast_to(speed_limit, (n,))
        seg = np.max(np.abs(np.diff(self.points, axis=0)) / v, axis=1)  # [s] at the limits
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        length = float(self._cum[-1])
        # the cubic's peak speed: 1.5 length / T
        duration = 1.5 * length / fraction
        if latest is not None and latest > t0 and duration > latest - t0:
            duration = max(latest - t0, 1.5 * length / MAX_FIT_FRACTION)
        self.t0, self.duration = float(t0), max(duration, 1e-3)
        self.length = length

    @property
    def end(self) -> np.ndarray:
        """The last via-point (n,)."""
        return self.points[-1].copy()

    @property
    def t_end(self) -> float:
        """When it ends [s]."""
        return self.t0 + self.duration

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q(t) (n,), qdot(t) (n,))."""
        r = (t - self.t0) / self.duration
        if r <= 0.0:
            return self.points[0].copy(), np.zeros(self.points.shape[1])
        if r >= 1.0 or self.length <= 0.0:
            return self.points[-1].copy(), np.zeros(self.points.shape[1])
        s = r * r * (3.0 - 2.0 * r) * self.length
        ds = 6.0 * r * (1.0 - r) / self.duration * self.length
        i = min(int(np.searchsorted(self._cum, s, side="right")) - 1, len(self.points) - 2)
        span = max(float(self._cum[i + 1] - self._cum[i]), 1e-12)
        a, b = self.points[i], self.points[i + 1]
        f = (s - self._cum[i]) / span
        return a + f * (b - a), (b - a) * (ds / span)
