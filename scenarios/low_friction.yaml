name: low_friction
description: >
  Two-feet balancing on a slippery floor (simulator friction 0.075, controllers told
  mu = 0.05) with a lateral CoM sinusoid (2 cm, 0.5 Hz). The torque-minimising distribution
  wants more shear than the cone allows: the SOCP's wrenches reach the exact cone, the QP's
  stop at its inscribed polygons (12 and 4 facets, their vertices on the sole's axes), and
  measured wrenches leave K more often for the SOCP. With the earlier mu = 0.1 nothing bound
  after the first 0.1 s (docs/scenarios.md).
robot: iCubGazeboV2_5
contacts: {mu: 0.05, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 10.0, friction: 0.075, cone: elliptic}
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
  com_amplitude: [0.0, 0.02, 0.0]
  com_frequency: 0.5
backends:
  - {backend: qp, label: qp_12facets, options: {solver: daqp, n_facets: 12}}
  - {backend: qp, label: qp_4facets, options: {solver: daqp, n_facets: 4}}
  - {backend: socp, label: socp, options: {solver: clarabel}}
