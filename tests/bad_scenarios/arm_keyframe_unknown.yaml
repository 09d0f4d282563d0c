# a keyframe the model does not have
# expect: {file}: system.initial_state.keyframe: keyframe 'start' does not exist. Available keyframes: ['home']
name: bad
system:
  type: mujoco_arm
  model: menagerie:franka_emika_panda/panda.xml
  body: hand
  task_components: [x, y, z]
  initial_state: {keyframe: start}
simulation: {duration: 0.1, control_dt: 0.01}
controller:
  kp: 2.0
  waypoints: [{target: [0.5, 0.0, 0.5], until: 0.1}]
barrier: {type: eigenvalue, eps: 0.01}
