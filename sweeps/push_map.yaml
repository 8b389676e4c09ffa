# Push directions and magnitudes in two phases (two feet, one foot), 5 seeds of sensor noise:
# 16 x 8 x 2 x 5 x 3 = 3840 runs (about 40 min on 2 cores, docs/sweeps.md), plus the limits.
name: push_map
description: >
  Half-sine chest pushes (0.2 s) in 16 directions and 8 sizes (20-160 N), 0.5 s into the first
  two-feet phase and 0.5 s after lift-off of contact_switching, force/torque noise from 5
  seeds; the largest survived push per direction bisected for 2 seeds.
scenarios: [../scenarios/contact_switching.yaml]
backends: [qp, socp, jerk]
set:
  simulation.duration: 6.5  # 1.8 s after the one-foot push ends (lift-off at 4.0 s)
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
push:
  direction_deg: {range: {start: 0, stop: 337.5, step: 22.5}}
  magnitude_N: {range: {start: 20, stop: 160, step: 20}}
  phase: {values: [two_feet, one_foot]}
  delay_s: {values: [0.5]}
repeats: {count: 5, seed: 1}
limits: {safe: 0, unsafe: 240, resolution: 5, seeds: 2}
timeout_s: 120
