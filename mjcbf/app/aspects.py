"""Which random targets of a UR-type arm any method that holds sigma_min >= sqrt(eps) can reach.

A UR arm (three parallel middle axes; the UR5e) is non-cuspidal: its joint space, less the
singular set, falls into 8 *aspects*, told apart by the signs of sin(elbow), sin(wrist_2) and
det J (the shoulder factor), and a generic pose has at most one inverse-kinematics solution in
each (up to 2 pi turns of a joint, which change neither sigma_min nor the aspect). A path
that never crosses the singular set stays in its aspect. So a target whose pose has no
solution in the start's aspect, or whose solution there has sigma_min < sqrt(eps), is out of
reach of every method that keeps sigma_min >= sqrt(eps); its straight joint path to the drawn
goal crosses sigma_min = 0 by construction. The solutions are searched numerically (the
planner's seeded IK from many starts), so "none" means none found.

``python -m mjcbf.app.aspects SCENARIO N [--set KEY=VALUE ...]``: the counts for the target
set ``mjcbf compare SCENARIO --targets N`` draws (seed 0).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

#: IK seeds per target (besides the start and the goal)
SEEDS = 60


def ur_aspect(arm: Any, q: np.ndarray) -> tuple[int, int, int]:
    """(sign sin q3, sign sin q5, sign det J) of a 6-joint UR-type arm at q."""
    return (
        int(np.sign(math.sin(q[2]))),
        int(np.sign(math.sin(q[4]))),
        int(np.sign(np.linalg.det(arm.task_jacobian(q)))),
    )


def same_aspect_sigma(scn: Any, targets: list[dict]) -> list[float | None]:
    """Per target: the largest sigma_min of a solution of the goal's pose in the start's
    aspect, inside the ranges (None: none found)."""
    from mjcbf.control import detour

    arm = scn.system.arm()
    lo, hi = arm.joint_limits()
    margin = float(getattr(scn.barrier, "joint_limit_margin", 0.0) or 0.0)
    th = math.sqrt(float(scn.barrier.eps or 0.0))
    saved = detour.GOAL_REGULAR, detour.IK_SEEDS, detour.MAX_GOALS, detour.GOAL_INSET
    # every solution counts here: none is left out for lying near a range or the threshold
    detour.GOAL_REGULAR, detour.IK_SEEDS, detour.MAX_GOALS, detour.GOAL_INSET = 0.0, SEEDS, 99, 0.0
    try:
        planner = detour.DetourPlanner(arm, lo + margin, hi - margin, th)
        out: list[float | None] = []
        for t in targets:
            x, g = np.array(t["start"]), np.array(t["goal"])
            aspect = ur_aspect(arm, x)
            same = [q for q, _ in planner.goals(x, g, arm.task(g)) if ur_aspect(arm, q) == aspect]
            out.append(max((planner.sigma(q) for q in same), default=None))
        return out
    finally:
        detour.GOAL_REGULAR, detour.IK_SEEDS, detour.MAX_GOALS, detour.GOAL_INSET = saved


def main(argv: list[str] | None = None) -> int:
    """Print how many of the N seeded targets are out of reach (module docstring)."""
    from mjcbf.app.targets import draw_targets
    from mjcbf.scenario import load_scenario

    p = argparse.ArgumentParser(prog="python -m mjcbf.app.aspects")
    p.add_argument("scenario", type=Path)
    p.add_argument("n", type=int)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    args = p.parse_args(argv)
    scn = load_scenario(args.scenario, args.overrides)
    targets = draw_targets(scn, args.n, args.seed)
    sig = same_aspect_sigma(scn, targets)
    th = math.sqrt(float(scn.barrier.eps or 0.0))
    none = [t["index"] for t, s in zip(targets, sig, strict=True) if s is None]
    low = [t["index"] for t, s in zip(targets, sig, strict=True) if s is not None and s < th]
    print(f"{len(targets)} targets: {len(none)} without a solution in the start's aspect {none}")
    print(f"  {len(low)} whose solution there has sigma_min < sqrt(eps) = {th:.3g} {low}")
    print(f"  at most {len(targets) - len(none) - len(low)} reachable holding the threshold")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
