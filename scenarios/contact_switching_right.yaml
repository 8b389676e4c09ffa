name: contact_switching_right
description: >
  contact_switching on the other foot: CoM over the right foot, left foot lifted, the same
  movements mirrored (the swing leg's joints by name, torso roll and yaw and their sign
  flipped), left foot back down. The same controller settings and backends as
  contact_switching; a verdict that holds on one foot only is not a verdict (docs/scenarios.md,
  "Contact switching on either foot").
robot: iCubGazeboV2_5
contacts: {mu: 0.3333333333, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 24.0, friction: 1.0, cone: elliptic}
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
  kind: contact_switching
  touchdown_shift: 0.05
  touchdown_force: 1.0  # a touch; the load ramp then takes the foot from 11 N to the weight
  support_foot: right
  swing_foot: left
  movements:
    - {"{swing}_hip_pitch": 0.35, "{swing}_knee": -0.2}
    - {"{swing}_hip_pitch": -0.15, "{swing}_knee": -0.3, torso_pitch: 0.1}
    - {"{swing}_hip_roll": 0.25, torso_roll: 0.05}
    - {torso_yaw: -0.25, l_shoulder_pitch: -0.4, r_shoulder_pitch: -0.4}
backends:
  - {backend: qp, label: qp, options: {solver: daqp, n_facets: 12}}
  - {backend: socp, label: socp, options: {solver: clarabel}}
  - {backend: jerk, label: jerk, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, touchdown_fz: 11.0, k_e: 0.0}}
  # The same jerk controller with the radial tangential map that reaches the whole friction
  # disc (the paper's map reaches 95.6 % of mu f_z in the worst direction; docs/parametrization.md).
  - {backend: jerk, label: jerk_radial, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, touchdown_fz: 11.0, k_e: 0.0, tangential: radial}}
