# A redundant planar 3-link arm (l = 1.0, 0.8, 0.6 m, qdot = u) with a 2-D position task
# (d = 2 < m = 3): M = phi phi^T (2 x 2) and the QP cost needs Gamma (filter.gamma_reg). Its
# position singularities are the configurations with all three links on one line. The first
# target lies at full reach (2.4 m, at 60 degrees): the pseudo-inverse stretches the arm into
# the singularity; the second target is regular and must be reached from there. The generic
# eigenvalue barrier (no derivation: dJ/dq from mj_jacDot) keeps lambda_1 >= eps, i.e.
# sigma_min >= sqrt(eps) = 0.2.
name: three_link_singularity
description: redundant 3-link planar arm stretched into its singularity, then to a regular target
system:
  type: mujoco_arm
  plant: kinematic     # or actuated: the model's position servos and dynamics
  model: ../assets/three_link.xml
  site: end_effector
  joints: [j1, j2, j3]
  task_components: [x, y]
  initial_state: [0.2, 0.7, 0.6]   # [rad]; tip at (1.52, 1.42) m
simulation:
  duration: 10.0      # [s]
  control_dt: 0.01    # [s]
controller:
  kp: 2.0             # [1/s] zdot_des = kp (z_d - z)
  waypoints:
    - target: [1.2, 2.0784609690826525]   # 2.4 m at 60 degrees: fully stretched, singular
      until: 5.0
    - target: [0.9, 0.7]                  # regular: the arm must fold back
      until: 10.0
barrier:
  type: eigenvalue    # generic: lambda_i(J J^T) - eps, gradient exact from mj_jacDot
  eps: 0.04           # lambda_1 >= eps, i.e. sigma_min >= 0.2
  class_k: linear
  gamma: 1.0          # [1/s]
filter:
  solver: proxsuite
  gamma_reg: 1.0e-3   # Gamma = 1e-3 I: Q = J^T J + Gamma is positive definite (d < m)
baselines:            # settings of the other methods in 'mjcbf compare'
  dls_damping: 0.2          # lambda = sigma_s
  adaptive_lambda_max: 0.4  # 2 sigma_s
  # adaptive_w0 unset: the manipulability w = prod sigma_i of the initial state with its
  # smallest singular value replaced by 2 sigma_s (mjcbf.baselines.resolve_settings)
  nullspace_gain: 1.0
  scaling_start: 0.4        # slow down below 2 sigma_s ...
  scaling_stop: 0.2         # ... halt an approaching command at sigma_s
video:
  fps: 30
  width: 640
  height: 480
  quality: fast
  camera: overview
