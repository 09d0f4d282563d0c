"""A user's own control loop through mjcbf's public API against mink's ``solve_ik``, timed in
lockstep in one process, on Menagerie's UR5e and Panda (with its hand), on each backend.

mjcbf: ``MujocoArm`` (6-D pose task), ``EigenvalueBarrier`` (eps 0.01) + ``StateLimitBarrier``
(joint ranges, 0.05 rad margin), the rated joint speeds as a box, the paper's task-velocity cost
(``filter(x, task_velocity=...)``), kinematic integration (``arm.step(u, dt)``).
mink: ``FrameTask`` on the same point, ``ConfigurationLimit`` + ``VelocityLimit``, DAQP,
``solve_ik`` + ``integrate_inplace``. One mjcbf step, then one mink step, so a change of the
host's speed hits both alike. Prints the medians [us] and their ratio.

    pip install 'mjcbf[menagerie,mink,fast]'
    python benchmarks/bench_user_loop.py [--steps 2000]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import mjcbf

ROBOTS = {
    "ur5e": dict(path="universal_robots_ur5e/ur5e.xml", site="attachment_site", rates=[np.pi] * 6),
    "panda": dict(
        path="franka_emika_panda/panda.xml",
        body="hand",
        offset=[0.0, 0.0, 0.1034],
        rates=[2.175] * 4 + [2.61] * 3,
    ),
}
POSE = ["x", "y", "z", "rx", "ry", "rz"]
DT, KP = 0.002, 2.0


def _model(robot: dict) -> tuple[mujoco.MjModel, str]:
    """The model, with a site at the task point (mink tracks a site)."""
    spec = mujoco.MjSpec.from_file(str(mjcbf.menagerie_path(robot["path"])))
    if "body" in robot:
        spec.body(robot["body"]).add_site(name="task_point", pos=robot["offset"])
        return spec.compile(), "task_point"
    return spec.compile(), robot["site"]


def _targets(arm: mjcbf.MujocoArm, q0: np.ndarray, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    lo, hi = arm.joint_limits()
    out = []
    for _ in range(n):
        q = np.clip(q0 + rng.uniform(-0.6, 0.6, q0.size), lo + 0.1, hi - 0.1)
        out.append(arm.task(q).copy())
    return out


def run(name: str, backend: str, steps: int) -> dict:
    import mink

    mjcbf.set_backend(backend)
    robot = ROBOTS[name]
    model, site = _model(robot)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    arm = mjcbf.MujocoArm(model, site=site, components=POSE, data=data)
    q0 = arm.state()
    barriers = [
        mjcbf.EigenvalueBarrier(arm, eps=0.01),
        mjcbf.StateLimitBarrier.for_system(arm, margin=0.05),
    ]
    flt = mjcbf.SafetyFilter(arm, barriers, velocity_limit=np.array(robot["rates"]))
    targets = _targets(arm, q0, 4)

    conf = mink.Configuration(model)
    conf.update(data.qpos.copy())
    task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0, gain=KP * DT)
    joint_names = [model.joint(j).name for j in arm.joint_ids]
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict(zip(joint_names, robot["rates"], strict=True))),
    ]
    t_mjcbf, t_mink = np.empty(steps), np.empty(steps)
    per_target = steps // len(targets)
    for i in range(steps):
        target = targets[min(i // per_target, len(targets) - 1)]
        if i % per_target == 0:
            from mink import SE3, SO3

            task.set_target(SE3.from_rotation_and_translation(SO3.exp(target[3:]), target[:3]))
        t0 = time.perf_counter_ns()
        q = arm.state()
        zdot = KP * arm.task_error(target, arm.task(q))
        u = flt.filter(q, task_velocity=zdot).u
        arm.step(u, DT)
        t1 = time.perf_counter_ns()
        v = mink.solve_ik(conf, [task], DT, solver="daqp", limits=limits)
        conf.integrate_inplace(v, DT)
        t2 = time.perf_counter_ns()
        t_mjcbf[i], t_mink[i] = (t1 - t0) / 1e3, (t2 - t1) / 1e3
    skip = min(100, steps // 10)  # first calls: JIT loading, caches
    a, b = float(np.median(t_mjcbf[skip:])), float(np.median(t_mink[skip:]))
    return {"robot": name, "backend": backend, "mjcbf_us": a, "mink_us": b, "ratio": a / b}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--backends", default="numpy,numba")
    args = parser.parse_args()
    print(f"{'robot':6s} {'backend':7s} {'mjcbf [us]':>10s} {'mink [us]':>10s} {'ratio':>6s}")
    for name in ROBOTS:
        for backend in args.backends.split(","):
            r = run(name, backend, args.steps)
            print(
                f"{r['robot']:6s} {r['backend']:7s} {r['mjcbf_us']:10.1f} {r['mink_us']:10.1f} "
                f"{r['ratio']:6.2f}"
            )


if __name__ == "__main__":
    main()
