name: plugin_balancing
description: >
  Two-feet balancing with the example plug-in backend beside the built-in QP: the
  minimum-norm split ignores the friction cones, and its steps outside K say so.
robot: iCubGazeboV2_5
simulation: {timestep: 0.001, duration: 2.0}
controller:
  rate: 100
  momentum_gains: {kp_com: [50, 50, 10], kd_com: [14.14, 14.14, 6.32], kp_angular: 4.5, ki_angular: 5.0}
state_machine:
  kind: balancing
  com_amplitude: [0.0, 0.02, 0.0]
  com_frequency: 0.5
backends:
  - {backend: qp, label: qp}
  - {backend: minimum_norm, label: minimum_norm}
