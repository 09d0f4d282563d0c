"""Safe but stuck: when a filtered run stopped short of its target, and which rows held it.

A step is *stuck* when the task error is above the tolerance, the filtered input moves the
task at less than :data:`STUCK_FRACTION` of what the nominal asked for, and at least one row
is active: the filter, not the nominal, is what keeps the arm from its target. Per waypoint,
*reached* says whether the error fell under the tolerance before the waypoint ended.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from mjcbf.sim.rollout import Rollout

#: The filtered task speed, as a fraction of the nominal's, under which a step may be stuck
STUCK_FRACTION = 0.1
#: [m] and [rad]: the error under which a target counts as reached
POSITION_TOLERANCE = 5e-3
ROTATION_TOLERANCE = 0.02


def deadlock_metrics(
    r: Rollout,
    error: np.ndarray,
    segment_ends: list[float],
    position_rows: list[int],
    rotation_rows: list[int],
    kp: np.ndarray | float,
) -> dict:
    """``stuck_time_s``, ``stuck_since_s``, ``stuck_rows``, ``waypoints_reached``.

    Args:
        r: The run.
        error: The task error to each step's waypoint target (steps, d) [task units].
        segment_ends: Each waypoint's ``until`` [s].
        position_rows: The task rows that are positions [m].
        rotation_rows: The task rows that are orientations [rad].
        kp: The nominal's task gain [1/s] (d,) or one number.

    Returns:
        The metrics: the time stuck [s], when the last stuck stretch began [s] (None if never),
        the rows active most while stuck (labels), and per waypoint whether it was reached.
    """
    if not r.steps:
        return {"stuck_time_s": 0.0, "stuck_since_s": None, "stuck_rows": [],
                "waypoints_reached": []}  # fmt: skip
    far = np.zeros(r.steps, dtype=bool)
    if position_rows:
        far |= ~(np.linalg.norm(error[:, position_rows], axis=1) <= POSITION_TOLERANCE)
    if rotation_rows:
        far |= ~(np.linalg.norm(error[:, rotation_rows], axis=1) <= ROTATION_TOLERANCE)
    # the task speed the run made (from the recorded task path) and the one the nominal asked
    # for, kp times the error (the waypoints hold still)
    z = r.z
    moved = np.zeros(r.steps)
    if r.steps > 1:
        with np.errstate(over="ignore", invalid="ignore"):
            moved[:-1] = np.linalg.norm(np.diff(z, axis=0), axis=1) / r.dt
        moved[-1] = moved[-2]
    with np.errstate(over="ignore", invalid="ignore"):  # (a huge gain: asked = inf)
        asked = np.linalg.norm(error * np.asarray(kp, dtype=float), axis=1)
    active = r.active.any(axis=1) if r.active.size else np.zeros(r.steps, dtype=bool)
    stuck = far & active & (moved < STUCK_FRACTION * asked)
    since = None
    if stuck[-1]:
        start = np.flatnonzero(~stuck)
        since = float(r.t[start[-1] + 1]) if start.size else float(r.t[0])
    rows: Counter[int] = Counter()
    for i in np.flatnonzero(stuck):
        rows.update(np.flatnonzero(r.active[i]).tolist())
    labels = [r.barrier_labels[k] for k, _ in rows.most_common(4)]
    reached = []
    starts = [0.0, *segment_ends[:-1]]
    for k, (t0, t1) in enumerate(zip(starts, segment_ends, strict=True)):
        last = k == len(segment_ends) - 1
        inside = (r.t >= t0) & ((r.t < t1) | last)
        reached.append(bool(np.any(inside & ~far)))
    return {
        "stuck_time_s": float(stuck.sum() * r.dt),
        "stuck_since_s": since,
        "stuck_rows": labels,
        "waypoints_reached": reached,
    }
