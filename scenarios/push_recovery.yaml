name: push_recovery
description: >
  Two-feet balancing under pushes of increasing size on the chest (forward, 0.2 s half-sine
  pulses of 20, 40, 60 and 80 N peak, 3 s apart), as the jerk paper's disturbance-rejection
  experiment (Fig. 6) with a known, repeatable disturbance.
robot: iCubGazeboV2_5
contacts: {mu: 0.3333333333, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 14.0, friction: 1.0, cone: elliptic}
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
  - {link: chest, force: [20.0, 0.0, 0.0], start: 2.0, duration: 0.2, profile: half_sine}
  - {link: chest, force: [40.0, 0.0, 0.0], start: 5.0, duration: 0.2, profile: half_sine}
  - {link: chest, force: [60.0, 0.0, 0.0], start: 8.0, duration: 0.2, profile: half_sine}
  - {link: chest, force: [80.0, 0.0, 0.0], start: 11.0, duration: 0.2, profile: half_sine}
backends:
  - {backend: qp, label: qp, options: {solver: daqp, n_facets: 12}}
  # the field's usual remedy for the steps the paper's problem cannot solve (docs/backends.md)
  - {backend: qp, label: qp_soft, options: {solver: daqp, n_facets: 12, momentum: soft, torque_limit: 60.0}}
  - {backend: socp, label: socp, options: {solver: clarabel}}
  - {backend: jerk, label: jerk, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, k_e: 0.0}}
