"""The arm case's ``system`` section."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjcbf.cases.arm.orientation import (
    ROTATION_COMPONENTS,
    quat_to_rotvec,
    rpy_to_quat,
    split_components,
)
from mjcbf.scenario.schema import Section


@dataclass
class ArmConfig:
    model: Path
    site: str
    joints: list[str] | None
    components: list[str]
    initial_state: np.ndarray  # [rad or m], one entry per joint


def parse_arm(sec: Section, base: Path) -> ArmConfig:
    cfg = ArmConfig(
        model=sec.path_to("model", base),
        site=sec.string("site"),
        joints=sec.strings("joints", None),
        components=sec.strings("task_components", ["x", "y"]) or ["x", "y"],
        initial_state=sec.vector("initial_state", unit="rad"),
    )
    if cfg.joints is not None and len(cfg.joints) != len(cfg.initial_state):
        sec.fail("initial_state", f"must have one entry per joint ({len(cfg.joints)})")
    return cfg


def waypoint_target(wp: Section, components: Sequence[str]) -> np.ndarray:
    """A waypoint's target (d,) from its scenario section ``wp``.

    Either ``target`` lists every task component (rotational ones as rotation-vector entries
    [rad]), or, when the task has rotational rows, ``target`` lists only the position components
    (in the task's order; omitted if there are none) and ``quat: [w, x, y, z]`` or
    ``rpy: [roll, pitch, yaw]`` [rad] gives the orientation.
    """
    pos, rot, _ = split_components(components)
    d = len(components)
    has_quat, has_rpy = wp.has("quat"), wp.has("rpy")
    if not rot or not (has_quat or has_rpy):
        if has_quat or has_rpy:
            wp.fail("quat" if has_quat else "rpy", "needs rotational task components (rx, ry, rz)")
        return wp.vector("target", d)
    if has_quat and has_rpy:
        wp.fail("rpy", "give the orientation as either quat or rpy, not both")
    if has_quat:
        q = wp.vector("quat", 4)
        norm = float(np.linalg.norm(q))
        if norm < 1e-9:
            wp.fail("quat", "must be a nonzero quaternion [w, x, y, z]")
        q = q / norm
    else:
        q = rpy_to_quat(wp.vector("rpy", 3, unit="rad"))
    target = np.zeros(d)
    if pos:
        target[pos] = wp.vector("target", len(pos), unit="m")
    elif wp.has("target"):
        wp.fail("target", "the task has no position components; give only quat or rpy")
    rv = quat_to_rotvec(q)
    target[rot] = [rv[ROTATION_COMPONENTS[components[i]]] for i in rot]
    return target
