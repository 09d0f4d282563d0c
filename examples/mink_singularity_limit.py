"""mink users: the singularity barrier as one more Limit in mink.solve_ik.

The same differential-IK loop (FrameTask, joint and velocity limits, DAQP) drives MuJoCo
Menagerie's UR5e to a flange pose whose joints have wrist_2 = 0 (the wrist singularity), once
as is and once with mjcbf's SingularityLimit added.

    pip install 'mjcbf[mink,menagerie]'
    python examples/mink_singularity_limit.py
"""

import mink
import mujoco
import numpy as np

import mjcbf
from mjcbf.integrations.mink import SingularityLimit

model = mujoco.MjModel.from_xml_path(str(mjcbf.menagerie_path("universal_robots_ur5e/ur5e.xml")))
dt = 0.002  # [s] 500 Hz
joints = [model.joint(j).name for j in range(model.njnt)]

wrist = mink.Configuration(model)
wrist.update(np.array([0.3, -1.3, 1.5, -1.8, 0.0, 0.5]))  # [rad] wrist_2 = 0
target = wrist.get_transform_frame_to_world("attachment_site", "site")


def run(with_barrier: bool) -> None:
    cfg = mink.Configuration(model)
    cfg.update_from_keyframe("home")
    # gain = kp dt: the task asks for the velocity kp * error, kp = 2 /s
    task = mink.FrameTask(
        "attachment_site", "site", position_cost=1.0, orientation_cost=1.0, gain=2.0 * dt
    )
    task.set_target(target)
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict.fromkeys(joints, np.pi)),
    ]
    barrier = SingularityLimit(model, "attachment_site", eps=0.01, gamma=1.0)  # sigma >= 0.1
    if with_barrier:
        limits.append(barrier)
    sigma = []
    for _ in range(2000):  # 4 s
        v = mink.solve_ik(cfg, [task], dt, solver="daqp", limits=limits)
        cfg.integrate_inplace(v, dt)
        sigma.append(barrier.sigma_min(cfg))
    err = np.linalg.norm(task.compute_error(cfg)[:3])
    label = "with SingularityLimit" if with_barrier else "mink alone           "
    print(
        f"{label}: min sigma_min {min(sigma):.4f} (kept >= 0.1: {min(sigma) >= 0.1 - 1e-6}), "
        f"final position error {err * 1e3:.1f} mm"
    )


run(with_barrier=False)
run(with_barrier=True)
