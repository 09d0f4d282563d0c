# The 2-link case study under the faults a rig has, each alone at three magnitudes
# (fault 'none' is the fault-free reference; its three runs differ only in the unused seed
# and must agree). python -m mjcbf.app.robustness runs it and tabulates it in
# docs/robustness.md. Each run also simulates the nominal controller under the same
# fault (the nominal_* columns). Magnitudes: noise on each joint angle [rad] (standard deviation,
# seeded), the command applied k control steps late (control_dt = 10 ms), every joint rate
# clipped at the plant [rad/s] (the filtered run peaks at about 2.2 rad/s), and a plant whose
# links are link_scale times as long as the filter's model.
name: robustness_two_link
description: 2-link arm under measurement noise, control delay, saturation and link-length mismatch
base: ../scenarios/two_link_singularity.yaml
cbf: true
grid:
  fault: [none, measurement_noise, control_delay, actuator_limit, link_scale]
  level: [1, 2, 3]
set:
derived:
  faults.seed: "=level"   # the 'none' runs differ only in it (and must agree)
  faults.measurement_noise: "=[0.003, 0.01, 0.03][level - 1] if fault == 'measurement_noise' else 0"
  faults.control_delay: "=round([1, 3, 10][level - 1]) if fault == 'control_delay' else 0"
  faults.actuator_limit: "=[2.0, 1.0, 0.5][level - 1] if fault == 'actuator_limit' else 1e9"
  faults.model_mismatch.link_scale: "=[1.05, 1.1, 0.9][level - 1] if fault == 'link_scale' else 1"
