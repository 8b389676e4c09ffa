# Control rate: the whole contact-switching task at 100 Hz to 1 kHz, with seeded noise.
name: control_rate
description: >
  contact_switching with the controllers at 100, 200, 500 and 1000 Hz (the plant at 1 kHz),
  force/torque noise from 3 seeds: 4 x 3 x 3 = 36 runs of 24 s (the 1 kHz ones take about
  ten times longer than the 100 Hz ones).
scenarios: [../scenarios/contact_switching.yaml]
backends: [qp, socp, jerk]
set:
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
axes:
  - {key: controller.rate, values: [100, 200, 500, 1000]}
repeats: {count: 3, seed: 1}
timeout_s: 900
