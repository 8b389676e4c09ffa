# make sweep: a small push map in two phases of contact switching, with seeded sensor noise,
# and the largest survived push per direction (about 430 short runs, a few minutes on 2 cores).
name: default
description: >
  Horizontal half-sine pushes (0.2 s) on the chest in 8 directions and 2 sizes, 0.5 s into the
  first two-feet phase and 0.5 s after lift-off of contact_switching, with force/torque noise
  (ft_noise's levels) drawn from 2 seeds; every backend sees the same pushes and noise. The
  largest survived push of each direction is bisected for the first seed.
scenarios: [../scenarios/contact_switching.yaml]
backends: [qp, socp, jerk]
set:
  simulation.duration: 6.0  # 1.3 s after the one-foot push ends (lift-off at 4.0 s)
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
push:
  link: chest
  duration: 0.2
  profile: half_sine
  direction_deg: {range: {start: 0, stop: 315, step: 45}}
  magnitude_N: {values: [40, 80]}
  phase: {values: [two_feet, one_foot]}
  delay_s: {values: [0.5]}
repeats: {count: 2, seed: 1}
limits: {safe: 0, unsafe: 200, resolution: 25, seeds: 1}
timeout_s: 120
