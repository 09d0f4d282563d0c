"""The arm case's ``system`` section."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjcbf.exceptions import ModelError
from mjcbf.scenario.model import WaypointsConfig
from mjcbf.scenario.schema import Section
from mjcbf.systems.orientation import (
    ROTATION_COMPONENTS,
    quat_to_rotvec,
    rpy_to_quat,
    split_components,
)

if TYPE_CHECKING:
    from mjcbf.systems.mujoco_arm import MujocoArm


@dataclass
class ArmConfig:
    """The ``system`` section of an arm, resolved against its model while it is read (joints
    chosen, keyframe looked up), so that everything after sees plain values."""

    model: Path
    site: str | None
    joints: list[str] | None  # as given (None: the chain to the task point)
    components: list[str]  # as resolved (given, else the model's: see MujocoArm)
    initial_state: np.ndarray  # [rad or m], one entry per chosen joint
    body: str | None = None
    offset: np.ndarray | None = None  # [m] in the body frame
    chosen_joints: list[str] = field(default_factory=list)
    #: any chosen joint limited in the model
    limited: bool = False
    #: 'kinematic' (qdot = u, exact), 'actuated' (the model's servos and dynamics) or
    #: 'torque' (motors in place of the servos, the torque-level filter: mjcbf.cases.arm.torque)
    plant: str = "kinematic"
    #: whether the scenario names the plant (else the kinematic default is noted at run time)
    plant_given: bool = False
    #: whether the scenario names task_components (else the arm's default, noted at run time)
    components_given: bool = True

    def arm(self, data: Any = None) -> MujocoArm:
        """A MujocoArm of the model as read (the shared probe model: for kinematics only;
        without ``data``, the probe arm shared by every scenario of this model and task)."""
        from mjcbf.scenario.models import probe_model
        from mjcbf.systems.mujoco_arm import MujocoArm

        model = probe_model(self.model, "", "system.model")
        if data is None:
            return _probe_arm(
                model, self.site, self.chosen_joints, self.components, self.body, self.offset
            )
        return MujocoArm(
            model,
            site=self.site,
            joints=self.chosen_joints,
            components=self.components,
            body=self.body,
            offset=self.offset,
            data=data,
        )


def parse_arm(sec: Section, base: Path) -> ArmConfig:
    import mujoco

    from mjcbf.scenario.models import model_path, probe_model
    from mjcbf.systems.servo_plant import PLANTS, ServoPlant

    cfg = ArmConfig(
        model=model_path(sec, "model", base),
        site=sec.string("site", None),
        body=sec.string("body", None),
        offset=sec.vector("offset", 3, None, unit="m"),
        joints=sec.strings("joints", None),
        components=sec.strings("task_components", None) or [],
        initial_state=np.zeros(0),
        plant=sec.choice("plant", PLANTS, "kinematic"),
        plant_given=sec.has("plant"),
    )
    cfg.components_given = bool(cfg.components)
    if cfg.site is not None and cfg.body is not None:
        sec.fail("body", "give exactly one of site and body (the task point), not both")
    if cfg.site is None and cfg.body is None:
        sec.fail("site", "is required (or body: a point fixed in a body as the task point)")
    if cfg.offset is not None and cfg.site is not None:
        sec.fail("offset", "applies to a body task point; a site has its own position")
    initial = sec.raw("initial_state")
    if not isinstance(initial, dict):
        cfg.initial_state = sec.vector("initial_state", unit="rad")
        if cfg.joints is not None and len(cfg.joints) != len(cfg.initial_state):
            sec.fail("initial_state", f"must have one entry per joint ({len(cfg.joints)})")
    sec.finish()  # unknown keys first, then what the model says
    arm = _arm_of(sec, cfg, probe_model(cfg.model, sec.file))
    cfg.components = list(arm.components)  # the model's when not given
    if cfg.plant == "actuated":
        try:  # every chosen joint has a servo
            ServoPlant(arm.model, mujoco.MjData(arm.model), arm.joint_ids, arm.qpos_adr)
        except ModelError as exc:
            sec.fail("plant", str(exc))
    if cfg.plant == "torque":
        from mjcbf.cases.arm.torque import motor_model

        try:  # every chosen joint's servo can become a motor, with a torque limit
            motor_model(cfg.model, list(arm.joint_names))
        except ModelError as exc:
            sec.fail("plant", f"torque: {exc}")
    cfg.chosen_joints = list(arm.joint_names)
    lo, hi = arm.joint_limits()
    cfg.limited = bool(np.isfinite(lo).any() or np.isfinite(hi).any())
    if isinstance(initial, dict):
        ks = Section(initial, sec.file, sec.key("initial_state"))
        name = ks.string("keyframe")
        ks.finish()
        try:
            cfg.initial_state = arm.keyframe_state(name)
        except ModelError as exc:
            ks.fail("keyframe", str(exc))
    elif len(cfg.initial_state) != arm.n_state:
        sec.fail(
            "initial_state",
            f"must have {arm.n_state} entries (one per joint {arm.joint_names}), got "
            f"{len(cfg.initial_state)}",
        )
    return cfg


#: probe arms by (model, task point, joints, components): a sweep reads one scenario per run,
#: and each arm makes two MjData (~0.5 ms each in the bindings)
_PROBE_ARMS: dict[tuple, MujocoArm] = {}
_MAX_PROBE_ARMS = 16


def _probe_arm(model: Any, site, joints, components, body, offset) -> MujocoArm:
    """The shared probe arm of ``model`` (for names, ranges and forward kinematics only: a
    caller sets the state it reads); ``components`` None: the model's default."""
    from mjcbf.systems.mujoco_arm import MujocoArm

    def key_of(comps: Sequence[str] | None) -> tuple:
        return (
            id(model),
            site,
            None if joints is None else tuple(joints),
            None if comps is None else tuple(comps),
            body,
            None if offset is None else tuple(float(v) for v in offset),
        )

    key = key_of(components)
    arm = _PROBE_ARMS.get(key)
    if arm is None or arm.model is not model:
        arm = MujocoArm(
            model, site=site, joints=joints, components=components, body=body, offset=offset
        )
        keys = [key] if components is not None else [key, key_of(arm.components)]
        for k in keys:  # a default resolved once serves the resolved components too
            if len(_PROBE_ARMS) >= _MAX_PROBE_ARMS:
                _PROBE_ARMS.pop(next(iter(_PROBE_ARMS)))
            _PROBE_ARMS[k] = arm
    return arm


def _arm_of(sec: Section, cfg: ArmConfig, model: Any) -> MujocoArm:
    """The probe arm; a ModelError becomes the error of the key it is about."""

    try:
        components = cfg.components if cfg.components_given else None
        return _probe_arm(model, cfg.site, cfg.joints, components, cfg.body, cfg.offset)
    except ModelError as exc:
        text = str(exc)
        key = next(
            (
                k
                for k in ("site", "body", "offset", "task component", "the model's")
                if text.startswith(k)
            ),
            "joints",
        )
        key = {"task component": "task_components", "the model's": "model"}.get(key, key)
        sec.fail(key, text)


#: ``controller.interpolate``: how a waypoint given as joints is approached
INTERPOLATIONS = ("task", "joint", "planned")
#: ``controller.posture.target`` words: the current waypoint's joints, or the initial state
POSTURE_TARGETS = ("waypoint", "initial")


@dataclass
class PostureConfig:
    """``controller.posture``: the null-space posture of a redundant arm."""

    #: 'waypoint' (the current waypoint's joints where given, else the initial state),
    #: 'initial', or a joint vector [rad or m]
    target: str | np.ndarray = "waypoint"
    gain: float = 1.0  # [1/s]


@dataclass
class ArmWaypointsConfig(WaypointsConfig):
    """The arm's waypoints, with what the joint-space objectives need."""

    #: each waypoint's joint vector as given (None: given as a task target)
    joints: list[np.ndarray | None] = field(default_factory=list)
    interpolate: str = "task"
    #: None: off (the scenario says ``posture: off``, or the arm is not redundant and says
    #: nothing)
    posture: PostureConfig | None = None
    #: on by default: only a waypoint whose joints are regular and in range is escaped to
    escape: bool = True


def parse_arm_reference(ctl: Section, cfg: ArmConfig) -> ArmWaypointsConfig:
    """``controller.waypoints`` and the joint-space keys ``interpolate``, ``posture`` and
    ``escape``."""
    from mjcbf.scenario.loader import parse_waypoints

    arm = cfg.arm()  # quat / rpy for rotation rows; joints by forward kinematics
    joints: list[np.ndarray | None] = []

    def target(wp: Section) -> np.ndarray:
        joints.append(
            wp.vector("joints", arm.n_state, unit="rad or m") if wp.has("joints") else None
        )
        return waypoint_target(wp, cfg.components, arm)

    base = parse_waypoints(ctl, target)
    out = ArmWaypointsConfig(base.waypoints, joints=joints)
    out.interpolate = ctl.choice("interpolate", INTERPOLATIONS, "task")
    out.escape = ctl.boolean("escape", True)
    redundant = len(cfg.chosen_joints) > len(cfg.components)
    raw = ctl.raw("posture", None)
    if raw is None:
        out.posture = PostureConfig() if redundant else None
    elif raw is False or raw == "off":
        out.posture = None
    elif isinstance(raw, str):
        out.posture = PostureConfig(target=ctl.choice("posture", (*POSTURE_TARGETS, "off")))
    else:
        sec = ctl.section("posture")
        gain = sec.number("gain", 1.0, min=0, strict_min=True, unit="1/s")
        if sec.has("joints"):
            q = sec.vector("joints", arm.n_state, unit="rad or m")
            out.posture = PostureConfig(q, gain)
        elif sec.has("keyframe"):
            try:
                q = arm.keyframe_state(sec.string("keyframe"))
            except ModelError as exc:
                sec.fail("keyframe", str(exc))
            out.posture = PostureConfig(q, gain)
        else:
            out.posture = PostureConfig(sec.choice("target", POSTURE_TARGETS, "waypoint"), gain)
        sec.finish()
    return out


def waypoint_target(
    wp: Section, components: Sequence[str], arm: MujocoArm | None = None
) -> np.ndarray:
    """A waypoint's target (d,) from its scenario section ``wp``.

    Either ``target`` lists every task component (rotational ones as rotation-vector entries
    [rad]), or, when the task has rotational rows, ``target`` lists only the position components
    (in the task's order; omitted if there are none) and ``quat: [w, x, y, z]`` or
    ``rpy: [roll, pitch, yaw]`` [rad] gives the orientation; or ``joints`` gives a joint vector
    whose task-point pose is the target (forward kinematics of ``arm``).
    """
    if wp.has("joints") and arm is not None:
        given = [k for k in ("target", "quat", "rpy") if wp.has(k)]
        if given:
            wp.fail(given[0], "give the waypoint as joints or as a target, not both")
        q = wp.vector("joints", arm.n_state, unit="rad or m")
        return np.array(arm.task(q), dtype=float)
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
