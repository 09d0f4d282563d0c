# a velocity limit that is not positive
# expect: {file}: filter.velocity_limit: entries must be > 0, got [2.0, 0.0]
name: bad
system:
  type: mujoco_arm
  model: ../../assets/two_link.xml
  site: end_effector
  initial_state: [0.3, 1.0]
simulation: {duration: 0.1, control_dt: 0.01}
controller:
  kp: 2.0
  waypoints: [{target: [1.0, 1.0], until: 0.1}]
barrier: {type: eigenvalue, eps: 0.05}
filter: {velocity_limit: [2.0, 0.0]}
