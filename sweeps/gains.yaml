# Gains: the shared momentum gains (CoM stiffness with its critical damping) and the jerk
# law's own K_p, each on a grid, under forward and sideways pushes with seeded noise.
name: gains
description: >
  push_recovery's two-feet balancing with one 60 N chest push (forward or to the left) at
  2 s, CoM stiffness K_p in {25, 50, 100} (x, y; z at a fifth) with K_d = 2 sqrt(K_p), and
  the jerk law's K_p in {15, 30, 60}, 3 seeds: 3 x 3 x 2 x 3 x 3 = 162 runs of 5 s (the
  jerk's K_p changes the jerk runs only).
scenarios: [../scenarios/push_recovery.yaml]
backends: [qp, socp, jerk]
set:
  simulation.duration: 5.0
  disturbances: []
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
axes:
  - keys: [controller.momentum_gains.kp_com, controller.momentum_gains.kd_com]
    values:
      - [[25, 25, 5], [10.0, 10.0, 4.47]]
      - [[50, 50, 10], [14.14, 14.14, 6.32]]
      - [[100, 100, 20], [20.0, 20.0, 8.94]]
  - key: backends.3.options.kp
    values: [[15, 15, 5, 15, 15, 15], [30, 30, 10, 30, 30, 30], [60, 60, 20, 60, 60, 60]]
push:
  direction_deg: {values: [0, 90]}
  magnitude_N: {values: [60]}
  phase: {values: [two_feet]}
  delay_s: {values: [2.0]}
repeats: {count: 3, seed: 1}
