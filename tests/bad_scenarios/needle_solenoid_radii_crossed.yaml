# a solenoid winding whose outer radius is inside its inner radius
# expect: {file}: system.solenoid.outer_radius: must exceed inner_radius (0.05 m), got 0.04 m
name: bad_needle
system:
  type: magnetic_needle
  model: ../../assets/magnetic_needle.xml
  workspace_radius: 0.0175
  physics_dt: 0.001
  dynamics: mujoco
  coil_model: solenoid
  solenoid: {inner_radius: 0.05, outer_radius: 0.04}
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

