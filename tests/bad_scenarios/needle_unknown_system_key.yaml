# unknown key in the needle system section
# expect: {file}: system.workspace_radus: unknown key (did you mean 'workspace_radius'?); allowed: ['coil_model', 'coils', 'drag', 'dynamics', 'filter_coil_model', 'initial_state', 'model', 'needle', 'physics_dt', 'solenoid', 'type', 'workspace_radius']
name: bad_needle
system:
  type: magnetic_needle
  model: ../../assets/magnetic_needle.xml
  workspace_radius: 0.0175
  physics_dt: 0.001
  workspace_radus: 0.02
  initial_state: [-0.012, -0.008, 1.5707963267948966]
simulation:
  duration: 0.1
  control_dt: 0.01
controller:
  kp: [2.0, 2.0, 2.0]
  path:
    speed: 0.002
    orientation: 1.5707963267948966
    points:
      - [-0.012, -0.008]
      - [-0.009, -0.003]
barrier:
  type: singular_set
  map: {nx: 11, ny: 11, ntheta: 10}
filter:
  gamma_reg: [1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]

