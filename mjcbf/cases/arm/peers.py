"""``mjcbf bench``'s peer section for arms: mink's differential IK on the same model, the same
waypoints and the same rates, timed per step like mjcbf's (mjcbf.app.bench.step).

mink (when installed) runs a FrameTask on the scenario's task point toward each waypoint's pose
(gain = kp * dt: the velocity kp * error, as mjcbf's nominal asks), with ConfigurationLimit (the
model's joint ranges) and VelocityLimit (the scenario's ``filter.velocity_limit``), DAQP as its
QP solver; once as is, and once with mjcbf's barrier as a mink Limit
(``mjcbf.integrations.mink.SingularityLimit``, the scenario's eps and gamma). A step is
``set_target`` at a new waypoint, ``solve_ik`` and ``integrate_inplace``. sigma_min is read
after each step, outside the timing. Needs a 6-D pose task (x, y, z, rx, ry, rz).
"""

from __future__ import annotations

import gc
import importlib.util
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from mjcbf.app.bench.timing import ns

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario

POSE = ("x", "y", "z", "rx", "ry", "rz")
#: the task point's site in the model mink uses, when the scenario names a body and offset
POINT_SITE = "mjcbf_task_point"


def bench_peers(scn: Scenario, repeats: int) -> dict[str, Any] | None:
    """mink's step, alone and with SingularityLimit, on the scenario's path; None when mink is
    not installed or the task is not the full pose (the reason under 'skipped')."""
    if importlib.util.find_spec("mink") is None or importlib.util.find_spec("daqp") is None:
        return {"skipped": "mink is not installed (pip install 'mjcbf[mink]')"}
    if sorted(scn.system.components) != sorted(POSE):
        return None
    model, frame = _model_with_frame(scn)
    out: dict[str, Any] = {"frame": frame, "solver": "daqp"}
    out["mink"] = _time_mink(scn, model, frame, repeats, with_barrier=False)
    out["mink_singularity_limit"] = _time_mink(scn, model, frame, repeats, with_barrier=True)
    return out


def _model_with_frame(scn: Scenario) -> tuple[mujoco.MjModel, str]:
    """The scenario's model and the name of a site at its task point (added for a body)."""
    cfg = scn.system
    if cfg.site is not None:
        return mujoco.MjModel.from_xml_path(str(cfg.model)), cfg.site
    spec = mujoco.MjSpec.from_file(str(cfg.model))
    offset = [0.0, 0.0, 0.0] if cfg.offset is None else [float(v) for v in cfg.offset]
    spec.body(cfg.body).add_site(name=POINT_SITE, pos=offset)
    return spec.compile(), POINT_SITE


def _time_mink(
    scn: Scenario, model: mujoco.MjModel, frame: str, repeats: int, with_barrier: bool
) -> dict[str, Any]:
    import mink

    from mjcbf.cases.arm.system import MujocoArm
    from mjcbf.integrations.mink import SingularityLimit

    cfg = scn.system
    probe = MujocoArm(model, site=frame, joints=cfg.chosen_joints, components=list(POSE))
    dt = scn.control_dt
    steps = int(round(scn.duration / dt))
    waypoints = scn.controller.waypoints or []
    index = {c: i for i, c in enumerate(cfg.components)}
    targets = [
        mink.SE3.from_rotation_and_translation(
            mink.SO3.exp(np.array([w.target[index[c]] for c in ("rx", "ry", "rz")])),
            np.array([w.target[index[c]] for c in ("x", "y", "z")]),
        )
        for w in waypoints
    ]
    ends = [w.until for w in waypoints]
    kp = float(np.mean(scn.controller.kp))
    limits: list[Any] = [mink.ConfigurationLimit(model)]
    vmax = scn.filter.velocity_limit
    if vmax is not None:
        per_joint = np.broadcast_to(np.asarray(vmax, dtype=float), (len(cfg.chosen_joints),))
        rates = dict(zip(cfg.chosen_joints, per_joint.tolist(), strict=True))
        limits.append(mink.VelocityLimit(model, rates))
    if with_barrier:
        gamma = float(getattr(scn.barrier, "gamma", 1.0))
        limits.append(SingularityLimit(model, frame, eps=scn.barrier.eps, gamma=gamma))
    q0 = model.qpos0.copy()
    q0[probe.qpos_adr] = cfg.initial_state
    pooled, per_run, sigma = [], [], np.inf
    for _ in range(repeats):
        conf = mink.Configuration(model)
        conf.update(q0)
        task = mink.FrameTask(frame, "site", position_cost=1.0, orientation_cost=1.0, gain=kp * dt)
        times = np.empty(steps)
        segment = -1
        gc.collect()
        for i in range(steps):
            k = min(int(np.searchsorted(ends, i * dt, side="right")), len(targets) - 1)
            t0 = ns()
            if k != segment:
                task.set_target(targets[k])
                segment = k
            v = mink.solve_ik(conf, [task], dt, solver="daqp", limits=limits)
            conf.integrate_inplace(v, dt)
            times[i] = ns() - t0
            sigma = min(sigma, float(probe.phi_svd(conf.q[probe.qpos_adr])[1][-1]))
        times /= 1e3
        pooled.append(times)
        per_run.append(float(np.median(times)))
    all_us = np.concatenate(pooled)
    return {
        "limits": [type(lim).__name__ for lim in limits],
        "median_us": float(np.median(all_us)),
        "p90_us": float(np.percentile(all_us, 90)),
        "mean_us": float(all_us.mean()),
        "per_run_median_us": per_run,
        "min_sigma": sigma,
        "steps": steps,
        "runs": repeats,
    }
