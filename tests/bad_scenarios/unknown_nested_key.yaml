# unknown key inside barrier
# expect: {file}: barrier.gama: unknown key (did you mean 'gamma'?); allowed: ['class_k', 'eps', 'gamma', 'joint_limit_margin', 'sample_margin', 'type']
name: bad
system:
  type: mujoco_arm
  model: ../../assets/two_link.xml
  site: end_effector
  joints: [shoulder, elbow]
  initial_state: [0.285, 1.0]
simulation:
  duration: 0.1
  control_dt: 0.01
controller:
  kp: 2.0
  waypoints:
    - target: [1.0, 1.0]
      until: 0.05
    - target: [0.6, 1.2]
      until: 0.1
barrier:
  type: two_link_analytic
  eps: 0.05
  gama: 2.0

