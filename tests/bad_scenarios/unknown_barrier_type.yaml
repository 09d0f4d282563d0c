# barrier type that does not exist
# expect: {file}: barrier.type: must be one of ['two_link_analytic', 'eigenvalue', 'singular_set'], got 'two_link_analytical' (did you mean 'two_link_analytic'?)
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
  type: two_link_analytical
  eps: 0.05

