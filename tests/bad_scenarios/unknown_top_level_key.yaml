# unknown top-level key, closest valid name suggested
# expect: {file}: barriers: unknown key (did you mean 'barrier'?); allowed: ['barrier', 'baselines', 'controller', 'description', 'faults', 'filter', 'name', 'simulation', 'system', 'video']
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

barriers:
  gamma: 1.0
