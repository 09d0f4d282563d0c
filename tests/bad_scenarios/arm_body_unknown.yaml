# a body the model does not have (the Panda's hand body is 'hand')
# expect: {file}: system.body: body 'handd' does not exist. Available bodies: ['link0', 'link1', 'link2', 'link3', 'link4', 'link5', 'link6', 'link7', 'hand', 'left_finger', 'right_finger']
name: bad
system:
  type: mujoco_arm
  model: menagerie:franka_emika_panda/panda.xml
  body: handd
  task_components: [x, y, z]
  initial_state: {keyframe: home}
simulation: {duration: 0.1, control_dt: 0.01}
controller:
  kp: 2.0
  waypoints: [{target: [0.5, 0.0, 0.5], until: 0.1}]
barrier: {type: eigenvalue, eps: 0.01}
