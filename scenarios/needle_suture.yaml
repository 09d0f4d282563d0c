# The paper's Section IV.B: a magnetic suturing needle in a 35 mm dish, moved by four coils, runs
# a four-stitch suture across an incision along the x axis. The reference keeps the needle across
# the incision (theta = pi/2); the diagonal pass from the second exit to the third entry crosses
# x = 0 there, which lies on the singular line {x = 0, theta = pi/2} of the cardinal rig, so the
# nominal pseudo-inverse controller is driven into the singular set. Units: m, s, rad, A.
name: needle_suture
description: magnetic needle suturing path through the rig's singular set
system:
  type: magnetic_needle
  model: ../assets/magnetic_needle.xml
  coils:                    # defaults of a four-coil planar rig (NOTES section 3)
    count: 4
    radius: 0.08            # [m] coil centres from the workspace centre
    moment_per_amp: 4.26    # [A m^2 per A] 648 turns, mean radius 45.75 mm
  needle:
    moment: 0.0383          # [A m^2] NdFeB, 18 mm x 0.8 mm, Br 1.33 T
  drag:
    translational: 0.151    # [N s/m]
    rotational: 7.0e-7      # [N m s]
  workspace_radius: 0.0175  # [m]
  physics_dt: 0.001         # [s]
  dynamics: mujoco          # second order (mass, damping); 'first_order' = the paper's model
  initial_state: [-0.012, -0.008, 1.5707963267948966]
simulation:
  duration: 34.0            # [s]
  control_dt: 0.01          # [s]
controller:
  kp: [2.0, 2.0, 2.0]       # [1/s] on x, y, theta
  path:
    speed: 0.002            # [m/s]
    orientation: 1.5707963267948966   # [rad] reference: needle across the incision
    start_time: 1.0         # [s]
    points:                 # [m] approach, 4 stitches (entry y = -3 mm, exit y = +3 mm), leave
      - [-0.012, -0.008]
      - [-0.009, -0.003]
      - [-0.009, 0.003]
      - [-0.003, -0.003]
      - [-0.003, 0.003]
      - [0.003, -0.003]
      - [0.003, 0.003]
      - [0.009, -0.003]
      - [0.009, 0.003]
      - [0.012, 0.008]
barrier:
  type: singular_set
  map:
    nx: 61                  # grid over the workspace disk x [-R, R]
    ny: 61
    ntheta: 60              # theta in [0, pi): the singular set is pi-periodic
    threshold: 1.0e-3       # [(m/s)/A] sigma_min of the velocity map under which a pose is singular
  alpha: 0.05               # alpha-shape radius [unit-cube units]
  delta: 0.02               # minimum distance to an obstacle [unit-cube units]
  activation_distance: 0.06 # obstacles nearer than this give barrier rows [unit-cube units]
  max_rows: 4               # rows for the nearest obstacles in reach (metrics count any overflow)
  class_k: odd_quadratic    # gamma h |h|: the paper's gamma h^2, made correct for h < 0
  gamma: 1000.0            # 5000 let one of 20 random path offsets dip to h = -1.7e-5 between 10 ms steps
filter:
  solver: proxsuite
  weight: [1.0, 1.0, 1.0e-6]          # W on (xdot [m/s], ydot [m/s], thetadot [rad/s])
  # Gamma [(m/s)^2/A^2]: d < m needs it. It also sets the conditioning: at 1e-9 Q spanned
  # 7 decades and ProxSuite missed the exact optimum by 5e-3 A along the flat direction.
  gamma_reg: [1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]
  input_lower: [-4.0, -4.0, -4.0, -4.0]   # [A]
  input_upper: [4.0, 4.0, 4.0, 4.0]
  # Bounds can make the CBF rows infeasible: one slack relaxes them at an exact (L1) penalty,
  # in normalized units: above the rows' multipliers (order 1), far below 1e6, where ProxSuite
  # needed up to 18000 iterations (130 ms) per QP. Relaxed steps are counted in metrics.
  slack_penalty: 1.0e3
video:
  fps: 30
  speed: 2                   # [s/s] the 34 s run in 17 s: the needle moves 2 mm/s
  width: 640
  height: 480
  quality: fast
  camera: dish               # from above: the dish fills the frame; the coils are drawn at its edges
