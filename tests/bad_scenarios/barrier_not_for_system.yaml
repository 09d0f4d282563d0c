# singular_set barrier on an arm
# expect: {file}: barrier.type: must be one of ['two_link_analytic', 'eigenvalue'] for system type 'mujoco_arm'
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
  type: singular_set
  eps: 0.05

