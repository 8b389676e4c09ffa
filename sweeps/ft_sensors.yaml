# Force/torque sensors: a constant offset on the left foot's measured f_x drawn from every
# seed, at three noise levels (ft_noise's, twice and four times).
name: ft_sensors
description: >
  contact_switching with a constant offset on the left foot's measured f_x drawn uniformly in
  [-5, 5] N from each of 6 seeds, and white noise at 1x, 2x and 4x ft_noise's levels on both
  feet (the same seed draws it): 3 x 6 x 3 = 54 runs of 24 s.
scenarios: [../scenarios/contact_switching.yaml]
backends: [qp, socp, jerk]
set:
  measurement.offsets.left: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
axes:
  - key: measurement.offsets.left.0
    random: {distribution: uniform, low: -5.0, high: 5.0}
  - keys: [measurement.noise_std.left, measurement.noise_std.right]
    values:
      - [[1.0, 1.0, 2.0, 0.02, 0.02, 0.005], [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]]
      - [[2.0, 2.0, 4.0, 0.04, 0.04, 0.01], [2.0, 2.0, 4.0, 0.04, 0.04, 0.01]]
      - [[4.0, 4.0, 8.0, 0.08, 0.08, 0.02], [4.0, 4.0, 8.0, 0.08, 0.08, 0.02]]
repeats: {count: 6, seed: 1}
timeout_s: 300
