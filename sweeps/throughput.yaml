# The rate measurement of docs/sweeps.md: 48 short runs (8 push directions x 2 seeds x 3
# backends, 3 s of two-feet balancing each), run with --workers 1 and --workers 2.
name: throughput
description: >
  push_recovery's two-feet balancing, 3 s, one 60 N half-sine chest push at 1 s in 8
  directions, force/torque noise from 2 seeds, every backend: 48 runs.
scenarios: [../scenarios/push_recovery.yaml]
backends: [qp, socp, jerk]
set:
  simulation.duration: 3.0
  disturbances: []
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
push:
  direction_deg: {range: {start: 0, stop: 315, step: 45}}
  magnitude_N: {values: [60]}
  delay_s: {values: [1.0]}
repeats: {count: 2, seed: 1}
