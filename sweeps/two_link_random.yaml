# The 2-link case study over 200 random starts and second targets. Each run simulates the
# scenario with the barrier and without it (for the spike ratio). The first waypoint stays the
# singular, fully stretched point (sqrt 2, sqrt 2); the second is drawn inside the annulus the
# barrier allows: with eps = 0.05, lambda_1(q2) >= eps holds for 0.506 <= |q2| <= 2.916 rad,
# i.e. 0.225 m <= |z| <= 1.936 m from the shoulder. Starts are drawn inside the safe set too
# (|q2| in [0.6, 2.8] rad, either elbow), so any barrier violation would be the filter's fault.
name: two_link_random
description: 2-link arm, 200 random initial states and second targets
base: ../scenarios/two_link_singularity.yaml
cbf: true
plot_against: [q1, q2, r, phi]   # min barrier.png: one panel each
units: {q1: rad, q2: rad, r: m, phi: rad}   # the figures' axes
random:
  samples: 200
  seed: 20240611
  q1: {uniform: [-3.141592653589793, 3.141592653589793]}   # [rad] shoulder
  q2: {uniform: [0.6, 2.8]}                                 # [rad] |elbow|
  elbow: {choice: [1, -1]}                                  # elbow side: sign of q2
  r: {uniform: [0.4, 1.8]}                                  # [m] second target's distance
  phi: {uniform: [-3.141592653589793, 3.141592653589793]}  # [rad] second target's direction
derived:
  system.initial_state: "=[q1, elbow * q2]"
  controller.waypoints:
    - "=base('controller.waypoints[0]')"        # the singular target, as in the scenario
    - target: "=[r * cos(phi), r * sin(phi)]"
      until: "=base('controller.waypoints[1].until')"
