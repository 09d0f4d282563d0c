# The needle case study under the faults a rig has, each alone at three magnitudes
# (fault 'none' is the fault-free reference; its three runs differ only in the unused seed
# and must agree). python -m mjcbf.app.robustness runs it and tabulates it in
# docs/robustness.md. Each run also simulates the nominal controller under the same
# fault (the nominal_* columns). Magnitudes: noise on the measured pose (standard deviation
# [m] on x and y, 100 times that in [rad] on theta; seeded), the currents applied k control
# steps late (control_dt = 10 ms), every coil current clipped at the plant [A] (the filtered
# run peaks at about 0.59 A), the plant's coil moment per ampere over the filter's (level 3: the
# plant's coils are finite windings, the solenoid model, while the filter keeps the point
# dipole), and the plant's viscous drag over the filter's. Needs the solenoid extra (magpylib).
name: robustness_needle
description: magnetic needle under measurement noise, control delay, saturation, coil and drag mismatch
base: ../scenarios/needle_suture.yaml
cbf: true
grid:
  fault: [none, measurement_noise, control_delay, actuator_limit, coil_moment, drag_scale]
  level: [1, 2, 3]
set:
  system.filter_coil_model: dipole
derived:
  faults.seed: "=level"   # the 'none' runs differ only in it (and must agree)
  faults.measurement_noise: "=[2e-5, 5e-5, 1e-4][level - 1] * [1, 1, 100] if fault == 'measurement_noise' else 0"
  faults.control_delay: "=round([1, 2, 5][level - 1]) if fault == 'control_delay' else 0"
  faults.actuator_limit: "=[0.5, 0.3, 0.2][level - 1] if fault == 'actuator_limit' else 1e9"
  faults.model_mismatch.coil_moment_scale: "=[0.85, 0.7, 1][level - 1] if fault == 'coil_moment' else 1"
  system.coil_model: "=('solenoid' if level == 3 else 'dipole') if fault == 'coil_moment' else 'dipole'"
  faults.model_mismatch.drag_scale: "=[1.25, 1.5, 0.75][level - 1] if fault == 'drag_scale' else 1"
