# both a site and a body as the task point
# expect: {file}: system.body: give exactly one of site and body (the task point), not both
name: bad
system:
  type: mujoco_arm
  model: ../../assets/two_link.xml
  site: end_effector
  body: link2
  initial_state: [0.3, 1.0]
simulation: {duration: 0.1, control_dt: 0.01}
controller:
  kp: 2.0
  waypoints: [{target: [1.0, 1.0], until: 0.1}]
barrier: {type: eigenvalue, eps: 0.05}
