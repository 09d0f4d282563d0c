# a required key misspelt by two swapped letters, the required key suggested
# expect: {file}: barrier.esp: unknown key (did you mean 'eps'?); barrier.eps is required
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
  esp: 0.05
