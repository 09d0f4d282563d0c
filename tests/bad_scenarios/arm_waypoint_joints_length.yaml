# a waypoint's joint vector of the wrong length (the chain to the hand has seven joints)
# expect: {file}: controller.waypoints[0].joints: must have 7 entries [rad or m], got 6
name: bad
system:
  type: mujoco_arm
  model: menagerie:franka_emika_panda/panda.xml
  body: hand
  task_components: [x, y, z]
  initial_state: {keyframe: home}
simulation: {duration: 0.1, control_dt: 0.01}
controller:
  kp: 2.0
  waypoints: [{joints: [0.0, 0.5, 0.0, -0.1, 0.0, 1.0], until: 0.1}]
barrier: {type: eigenvalue, eps: 0.01}
