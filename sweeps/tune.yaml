# The fair tuning protocol: every backend gets 8 gain evaluations (the same Sobol design) on 4
# training variants, one objective; the chosen gains are then run on 6 held-out variants.
name: tune
description: >
  Two-feet balancing (push_recovery's settings, 4 s) under one chest push at 1 s whose
  direction (0-360 deg) and size (40-110 N) are drawn from each seed, with force/torque noise
  of the same seed. Tuned: the QP's and the SOCP's CoM stiffness and damping (per run), the
  jerk law's K_p and K_o. Training seeds 1-4, held-out seeds 101-106.
scenarios: [../scenarios/push_recovery.yaml]
backends: [qp, socp, jerk]
set:
  simulation.duration: 4.0
  disturbances: []
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
push:
  direction_deg: {random: {distribution: uniform, low: 0, high: 360}}
  magnitude_N: {random: {distribution: uniform, low: 40, high: 110}}
  delay_s: {values: [1.0]}
repeats: {count: 4, seed: 1}
tune:
  budget: 8
  design: sobol
  seed: 0
  held_out: {count: 6, seed: 101}
  objective: {momentum_scale: 0.1, continuity_scale: 1000.0}
  parameters:
    qp:
      - {key: backends.0.momentum_gains.kp_com, low: 20, high: 120, log: true, scale: [1, 1, 0.2]}
      - {key: backends.0.momentum_gains.kd_com, low: 5, high: 30, log: true, scale: [1, 1, 0.45]}
    socp:
      - {key: backends.2.momentum_gains.kp_com, low: 20, high: 120, log: true, scale: [1, 1, 0.2]}
      - {key: backends.2.momentum_gains.kd_com, low: 5, high: 30, log: true, scale: [1, 1, 0.45]}
    jerk:
      - {key: backends.3.options.kp, low: 10, high: 80, log: true, scale: [1, 1, 0.333, 1, 1, 1]}
      - {key: backends.3.options.ko, low: 0.3, high: 3, log: true}
timeout_s: 120
