# The needle case study with the suturing path moved: all path points (and the start, which is
# the first point) shifted by (dx, dy) and the reference orientation turned by dtheta. The
# shifted path stays inside the 17.5 mm dish (its farthest point is 14.4 mm out, the shift at
# most 2.8 mm), and the diagonal pass still crosses x = 0, where the cardinal rig's singular
# line {x = 0, theta = pi/2} lies; with |dtheta| up to 0.1 rad the reference passes through the
# singular tube (about +-0.07 rad thick) or just beside it. Each run takes a few seconds.
name: needle_offsets
description: magnetic needle, 20 random offsets of the suturing path and its orientation
base: ../scenarios/needle_suture.yaml
cbf: true
plot_against: [dx, dy, dtheta]
units: {dx: m, dy: m, dtheta: rad}   # the figures' axes
random:
  samples: 20
  seed: 7
  dx: {uniform: [-0.002, 0.002]}      # [m]
  dy: {uniform: [-0.002, 0.002]}      # [m]
  dtheta: {uniform: [-0.1, 0.1]}      # [rad]
derived:
  controller.path.points: "=base('controller.path.points') + [dx, dy]"
  controller.path.orientation: "=base('controller.path.orientation') + dtheta"
  system.initial_state: "=base('system.initial_state') + [dx, dy, dtheta]"
