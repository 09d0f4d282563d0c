# an initial state of the wrong length for the joints chosen by default (the chain to the hand)
# expect: {file}: system.initial_state: must have 7 entries (one per joint ['joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6', 'joint7']), got 9
name: bad
system:
  type: mujoco_arm
  model: menagerie:franka_emika_panda/panda.xml
  body: hand
  task_components: [x, y, z]
  initial_state: [0, 0, 0, -1.57, 0, 1.57, -0.785, 0.04, 0.04]
simulation: {duration: 0.1, control_dt: 0.01}
controller:
  kp: 2.0
  waypoints: [{target: [0.5, 0.0, 0.5], until: 0.1}]
barrier: {type: eigenvalue, eps: 0.01}
