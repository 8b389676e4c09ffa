# Floor friction: the simulator's sliding friction and the controllers' mu together, on the
# whole contact-switching task, with seeded sensor noise.
name: friction
description: >
  contact_switching on floors of sliding friction 0.15, 0.3, 0.5 and 1.0, the controllers
  told two thirds of it (at most the shipped 1/3), force/torque noise from 5 seeds:
  4 x 5 x 3 = 60 runs of 24 s.
scenarios: [../scenarios/contact_switching.yaml]
backends: [qp, socp, jerk]
set:
  measurement.noise_std.left: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
  measurement.noise_std.right: [1.0, 1.0, 2.0, 0.02, 0.02, 0.005]
axes:
  - keys: [simulation.friction, contacts.mu]
    values: [[0.15, 0.1], [0.3, 0.2], [0.5, 0.3333333333], [1.0, 0.3333333333]]
repeats: {count: 5, seed: 1}
timeout_s: 300
