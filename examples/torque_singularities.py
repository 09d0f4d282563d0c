"""Torque-controlled Menagerie Panda and UR5e driven through their singularities, with and
without the torque-level filter.

Each arm's position servos become motors (``mjcbf.systems.torque_model.with_motors``: ctrl is
the joint torque, limited to the servos' force range). An operational-space PD (task-space
inertia, gravity compensated) drives the 6-D task of the flange (UR5e) or the hand's
fingertip point (Panda) toward the poses of singular joint configurations (the shipped
scenarios' waypoints: UR5e wrist and elbow, Panda stretched elbow and a wrist-aligned pose).
The filter runs at the control rate; MuJoCo steps at the model's 2 ms between, and every
physics step is checked: sigma_min, joint ranges, joint speeds (rated), torques.

    pip install 'mjcbf[menagerie]'
    python examples/torque_singularities.py [--control-dt 0.01] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np

import mjcbf
from mjcbf.barriers.second_order import (
    JointRangeBarrier,
    JointSpeedBarrier,
    SecondOrderEigenvalueBarrier,
)
from mjcbf.control.operational_space import OperationalSpaceController
from mjcbf.filter.torque_filter import TorqueSafetyFilter
from mjcbf.systems.arm_dynamics import ArmDynamics
from mjcbf.systems.torque_model import with_motors

EPS = 0.01  # sigma_min >= 0.1 (6-D task: m/rad and rad/rad mixed, as the shipped scenarios)
SAMPLE_MARGIN = 0.05  # the samples keep sigma_min >= 1.05 sqrt(eps)
COMPONENTS = ["x", "y", "z", "rx", "ry", "rz"]

ROBOTS = {
    "panda": {
        "model": "franka_emika_panda/panda.xml",
        "joints": [f"joint{i}" for i in range(1, 8)],
        "point": {"body": "hand", "offset": [0.0, 0.0, 0.1034]},
        "speed": [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],  # [rad/s] rated
        "waypoints": {
            "elbow": [0.0, 0.5, 0.0, -0.0698, 0.0, 1.0, 0.785],  # stretched elbow
            "wrist": [0.0, 0.0, 0.0, -0.467, 0.0, np.pi / 2, -np.pi / 4],  # sigma ~ 3e-7
        },
    },
    "ur5e": {
        "model": "universal_robots_ur5e/ur5e.xml",
        "joints": [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
        "point": {"site": "attachment_site"},
        "speed": [np.pi] * 6,  # [rad/s] rated
        "waypoints": {
            "wrist": [0.3, -1.3, 1.5, -1.8, 0.0, 0.5],  # wrist_2 = 0
            "elbow": [0.5, -0.8, 0.0, -1.2, 1.2, 0.0],  # elbow straight
        },
    },
}


def build(robot: str) -> tuple[mujoco.MjModel, mujoco.MjData, mjcbf.MujocoArm]:
    spec = ROBOTS[robot]
    model = with_motors(mjcbf.menagerie_path(spec["model"]), spec["joints"])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    arm = mjcbf.MujocoArm(
        model, joints=spec["joints"], components=COMPONENTS, data=data, **spec["point"]
    )
    return model, data, arm


def run(robot: str, filtered: bool, control_dt: float, hold: float = 3.0) -> dict:
    """Both waypoints, ``hold`` seconds each; the least values over every physics step."""
    spec = ROBOTS[robot]
    model, data, arm = build(robot)
    dyn = ArmDynamics(arm)
    home = arm.state()
    osc = OperationalSpaceController(dyn, kp=100.0, posture=home)
    speed = np.asarray(spec["speed"])
    flt = TorqueSafetyFilter(
        dyn,
        [
            SecondOrderEigenvalueBarrier(EPS * (1 + SAMPLE_MARGIN) ** 2, alpha1=10.0, alpha2=10.0),
            JointRangeBarrier.for_arm(dyn, margin=0.05, alpha1=10.0, alpha2=10.0),
            JointSpeedBarrier(0.95 * speed, arm.n_state, alpha=50.0),
        ],
    )
    lo_u, hi_u = dyn.input_lower, dyn.input_upper
    ids = dyn.actuator_ids
    q_lo, q_hi = arm.joint_limits()
    n_sub = int(round(control_dt / model.opt.timestep))
    worst = {"sigma_min": np.inf, "range_margin": np.inf, "speed_ratio": 0.0, "torque_ratio": 0.0}
    reached, relaxed, acted, steps, times = {}, 0, 0, 0, []
    for name, q_target in spec["waypoints"].items():
        z_ref = arm.task(np.asarray(q_target, dtype=float)).copy()
        closest = np.inf
        for _ in range(int(round(hold / control_dt))):
            if filtered:
                res = flt.filter(osc_nominal(osc, dyn, z_ref))
                u = res.u
                times.append(res.time_s)
                relaxed += res.status == "relaxed"
                acted += res.acted
            else:
                u = np.clip(osc_nominal(osc, dyn, z_ref), lo_u, hi_u)
            data.ctrl[ids] = u
            for _ in range(n_sub):
                mujoco.mj_step(model, data)
                q, qd = data.qpos[arm.qpos_adr], data.qvel[arm.dof_adr]
                s = np.linalg.svd(arm.task_jacobian(q.copy()), compute_uv=False)[-1]
                worst["sigma_min"] = min(worst["sigma_min"], float(s))
                worst["range_margin"] = min(
                    worst["range_margin"], float(np.min(np.concatenate([q - q_lo, q_hi - q])))
                )
                worst["speed_ratio"] = max(worst["speed_ratio"], float(np.max(np.abs(qd) / speed)))
                force = data.actuator_force[ids]
                worst["torque_ratio"] = max(
                    worst["torque_ratio"], float(np.max(np.abs(force) / hi_u))
                )
            closest = min(
                closest, float(np.linalg.norm(arm.task_error(z_ref, arm.task(arm.state()))))
            )
            steps += 1
        reached[name] = closest
    out = {
        "robot": robot,
        "filtered": filtered,
        "control_dt": control_dt,
        "substeps": n_sub,
        "steps": steps,
        "sqrt_eps": float(np.sqrt(EPS)),
        **worst,
        "closest_task_error": reached,
        "steps_acted": acted,
        "steps_relaxed": relaxed,
    }
    if times:
        out["filter_step_us_median"] = float(np.median(times) * 1e6)
    return out


def osc_nominal(osc: OperationalSpaceController, dyn: ArmDynamics, z_ref: np.ndarray) -> np.ndarray:
    dyn.update()
    return osc.compute(z_ref)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--control-dt", type=float, default=0.002, help="[s] default 0.002")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    results = []
    for robot in ROBOTS:
        for filtered in (False, True):
            r = run(robot, filtered, args.control_dt)
            results.append(r)
            print(
                f"{robot} {'filtered' if filtered else 'nominal '}: min sigma_min over every "
                f"physics step {r['sigma_min']:.4g} (sqrt(eps) {r['sqrt_eps']:.3g}), max speed "
                f"/ rated {r['speed_ratio']:.3f}, max torque / limit {r['torque_ratio']:.3f}, "
                f"least range margin {r['range_margin']:.3f} rad"
            )
            print(json.dumps(r))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
