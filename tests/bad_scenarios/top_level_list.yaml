# top level is a list, not a mapping
# expect: {file}: <top level>: must be a mapping of scenario keys, got a list
- name: bad
- system: {type: mujoco_arm}
