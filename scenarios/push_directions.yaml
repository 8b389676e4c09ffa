name: push_directions
description: >
  Two-feet balancing under one 25 N push on the chest in each of eight horizontal directions
  (0.2 s half-sine pulses, 2.5 s apart, turning by 45 degrees from forward (+x) through left
  (+y)): whether a backend's push tolerance depends on the direction, at a size below every
  backend's forward and backward limits (docs/scenarios.md, "push tolerance").
robot: iCubGazeboV2_5
contacts: {mu: 0.3333333333, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 23.0, friction: 1.0, cone: elliptic}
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
disturbances:
  - {link: chest, force: [25.0, 0.0, 0.0], start: 2.0, duration: 0.2, profile: half_sine}  # 0 deg
  - {link: chest, force: [17.68, 17.68, 0.0], start: 4.5, duration: 0.2, profile: half_sine}  # 45 deg
  - {link: chest, force: [0.0, 25.0, 0.0], start: 7.0, duration: 0.2, profile: half_sine}  # 90 deg
  - {link: chest, force: [-17.68, 17.68, 0.0], start: 9.5, duration: 0.2, profile: half_sine}  # 135 deg
  - {link: chest, force: [-25.0, 0.0, 0.0], start: 12.0, duration: 0.2, profile: half_sine}  # 180 deg
  - {link: chest, force: [-17.68, -17.68, 0.0], start: 14.5, duration: 0.2, profile: half_sine}  # 225 deg
  - {link: chest, force: [0.0, -25.0, 0.0], start: 17.0, duration: 0.2, profile: half_sine}  # 270 deg
  - {link: chest, force: [17.68, -17.68, 0.0], start: 19.5, duration: 0.2, profile: half_sine}  # 315 deg
backends:
  - {backend: qp, label: qp, options: {solver: daqp, n_facets: 12}}
  # the field's usual remedy for the steps the paper's problem cannot solve (docs/backends.md)
  - {backend: qp, label: qp_soft, options: {solver: daqp, n_facets: 12, momentum: soft, torque_limit: 60.0}}
  - {backend: socp, label: socp, options: {solver: clarabel}}
  - {backend: jerk, label: jerk, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, k_e: 0.0}}
