"""Your own loop on your own MjModel and MjData: the safety filter between your controller and
the robot. The 2-link arm is sent to its stretched (singular) point; the filter keeps the
smallest singular value of the Jacobian above sqrt(eps) and the joint speeds within 2 rad/s.

    python examples/own_loop.py
"""

from pathlib import Path

import mujoco
import numpy as np

import mjcbf

model = mujoco.MjModel.from_xml_path(str(Path(__file__).parents[1] / "assets" / "two_link.xml"))
data = mujoco.MjData(model)
data.qpos[:] = [0.3, 1.0]  # [rad]

arm = mjcbf.MujocoArm(model, site="end_effector", data=data)  # reads and writes your data
barrier = mjcbf.EigenvalueBarrier(arm, eps=0.05)  # lambda_min(J J^T) >= 0.05
flt = mjcbf.SafetyFilter(arm, [barrier], velocity_limit=2.0)  # |qdot_j| <= 2 rad/s

target = np.array([np.sqrt(2), np.sqrt(2)])  # [m] fully stretched: singular
dt, sigma = 0.01, []
for _ in range(500):
    q = arm.state()
    zdot = 2.0 * (target - arm.task(q))  # your task-space controller [m/s]
    u = flt.filter(q, task_velocity=zdot).u  # the safe joint velocity [rad/s]
    data.qvel[:] = u  # your plant: here qdot = u, integrated exactly
    mujoco.mj_integratePos(model, data.qpos, data.qvel, dt)
    mujoco.mj_kinematics(model, data)
    sigma.append(np.linalg.svd(arm.compute_phi(arm.state()), compute_uv=False)[-1])

print(
    f"min sigma_min {min(sigma):.4f} (sqrt(eps) = {np.sqrt(0.05):.4f}), "
    f"distance to the target {np.linalg.norm(target - arm.task(arm.state())):.3f} m"
)
