name: ft_offset
description: >
  The jerk paper's Fig. 2 experiment: two-feet balancing with a constant 2.5 N offset on the
  measured f_x of the left foot. Jerk with k_e = 0 (the paper's robot falls after a few
  seconds) and k_e = 1 (regularised, eq. 24), and the QP for reference. Here neither jerk run
  falls: both settle with the CoM 3.0 cm behind its reference, the offset the jerk law
  predicts, -(K_d + 1) delta / (K_p m), which k_e does not change (docs/scenarios.md).
robot: iCubGazeboV2_5
contacts: {mu: 0.3333333333, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 20.0, friction: 1.0, cone: elliptic}
controller:
  rate: 100
  orientation_gain: 2.0  # base attitude task (docs/scenarios.md, "Base attitude"); 0: the paper
  # Measured choice (docs/scenarios.md): with the reference's Kd_CoM = 2 sqrt(Kp)/20 the QP
  # falls at the 40 N push of push_recovery and late in contact_switching; Kd_CoM = 2 sqrt(Kp)
  # balances. Angular PI of 4.5 / 5.
  momentum_gains: {kp_com: [50, 50, 10], kd_com: [14.14, 14.14, 6.32], kp_angular: 4.5, ki_angular: 5.0}
  # Per-joint postural impedances of the reference implementation (eq. 23, u_0).
  posture_gains:
    kp: {"*": 10, "torso_*": 30, "*_elbow": 8, "*_hip_pitch": 30, "*_hip_roll": 50, "*_hip_yaw": 30, "*_knee": 60, "*_ankle_*": 50}
    kd: {"*": 6, "torso_*": 11, "*_hip_pitch": 11, "*_hip_roll": 14, "*_hip_yaw": 11, "*_knee": 15, "*_ankle_*": 14}
state_machine:
  kind: balancing
measurement:
  offsets:
    left: [2.5, 0.0, 0.0, 0.0, 0.0, 0.0]
backends:
  - {backend: jerk, label: jerk_ke0, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, k_e: 0.0}}
  - {backend: jerk, label: jerk_ke1, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, k_e: 1.0}}
  - {backend: qp, label: qp, options: {solver: daqp, n_facets: 12}}
