name: push_forward_100N
description: >
  One forward push on the chest during two-feet balancing (0.2 s half-sine, 100 N peak):
  between the largest single push the jerk withstands here (84 N; it falls at 87.5 N) and
  the QP's (109 N; it falls at 112.5 N), bisected with wbc limit (docs/scenarios.md, push
  tolerance).
robot: iCubGazeboV2_5
contacts: {mu: 0.3333333333, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 6.0, friction: 1.0, cone: elliptic}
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
  - {link: chest, force: [100.0, 0.0, 0.0], start: 2.0, duration: 0.2, profile: half_sine}
backends:
  - {backend: qp, label: qp, options: {solver: daqp, n_facets: 12}}
  - {backend: socp, label: socp, options: {solver: clarabel}}
  - {backend: jerk, label: jerk, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, k_e: 0.0}}
