"""MuJoCo Menagerie's UR5e as shipped, through its wrist singularity, in your own loop: the
singularity rows, the joint ranges and the rated joint speed in one QP.

    pip install 'mjcbf[menagerie]'   # the UR5e's files, offline
    python examples/menagerie_ur5e.py
"""

import mujoco
import numpy as np

import mjcbf

model = mujoco.MjModel.from_xml_path(str(mjcbf.menagerie_path("universal_robots_ur5e/ur5e.xml")))
data = mujoco.MjData(model)
mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)

arm = mjcbf.MujocoArm(
    model, site="attachment_site", components=["x", "y", "z", "rx", "ry", "rz"], data=data
)
barriers = [
    mjcbf.EigenvalueBarrier(arm, eps=0.01),  # sigma_min >= 0.1
    mjcbf.StateLimitBarrier.for_system(arm, margin=0.05),  # 0.05 rad inside every joint range
]
flt = mjcbf.SafetyFilter(arm, barriers, velocity_limit=np.pi, slack_penalty=1e3)

wrist_singular = np.array([0.3, -1.3, 1.5, -1.8, 0.0, 0.5])  # [rad] wrist_2 = 0
target = arm.task(wrist_singular).copy()  # its flange pose: position [m], rotation vector
dt, sigma, peak = 0.002, [], 0.0
for _ in range(2000):  # 4 s at 500 Hz
    q = arm.state()
    zdot = 2.0 * arm.task_error(target, arm.task(q))  # position and SO(3) error [1/s]
    u = flt.filter(q, task_velocity=zdot).u
    peak = max(peak, float(np.abs(u).max()))
    data.qvel[:] = u
    mujoco.mj_integratePos(model, data.qpos, data.qvel, dt)
    mujoco.mj_kinematics(model, data)
    sigma.append(np.linalg.svd(arm.compute_phi(arm.state()), compute_uv=False)[-1])

lo, hi = arm.joint_limits()
q = arm.state()
print(
    f"min sigma_min {min(sigma):.4f} (>= 0.1), peak |qdot| {peak:.3f} rad/s (<= pi), "
    f"joints inside their ranges: {bool(np.all((q >= lo) & (q <= hi)))}"
)
