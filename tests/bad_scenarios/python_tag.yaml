# a tag that would construct a Python object (must never run)
# expect: {file}: invalid YAML (line 3, column 7): tag '!!python/object/apply:os.system' is refused: scenario files hold plain YAML values only (tags that construct Python objects are never run)
name: !!python/object/apply:os.system ["touch pwned-by-yaml"]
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

