# Pushes around the contact switches: 0.2 s before, at and 0.2 s after lift-off and
# touch-down of contact_switching, in random directions and sizes drawn from each seed.
name: push_switch
description: >
  Half-sine chest pushes (0.2 s) around lift-off and touch-down of contact_switching, in a
  direction and of a size drawn from each of 20 seeds (uniform over 0-360 deg and 20-100 N),
  with force/torque noise of the same seed: 2 x 3 x 20 x 3 = 360 runs of 16 s.
scenarios: [../scenarios/contact_switching.yaml]
backends: [qp, socp, jerk]
set:
  simulation.duration: 17.0  # 2 s after the latest push at touch-down (about 14.4 s)
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
push:
  direction_deg: {random: {distribution: uniform, low: 0, high: 360}}
  magnitude_N: {random: {distribution: uniform, low: 20, high: 100}}
  phase: {values: [lift_off, touch_down]}
  delay_s: {values: [-0.2, 0.0, 0.2]}
repeats: {count: 20, seed: 1}
timeout_s: 300
