name: latency
description: >
  two_feet_balancing with a realistic sensing chain instead of MuJoCo's state: the controllers
  read the plant as it was 5 ms before each control step (sense-to-act latency), the
  force/torque signal 10 ms older still, and a state estimate with white noise on the base
  pose and twist and on the joint encoders. Every value is assumed (not measured on an iCub):
  the latency half a control period, the FT path one 100 Hz estimator period, the encoder
  noise the quantisation of a 12-bit absolute encoder (2 pi / 4096 / sqrt(12) = 4.4e-4 rad),
  the rest of the size of a legged-odometry estimate. How much latency each backend tolerates
  is measured in docs/scenarios.md.
robot: iCubGazeboV2_5
contacts: {mu: 0.3333333333, mu_z: 0.0133333333, fz_min: 10.0, cop_margin: 0.01}
simulation: {timestep: 0.001, duration: 10.0, friction: 1.0, cone: elliptic}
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
sensing:
  latency: 0.005
  ft_delay: 0.01
  noise_std:
    base_position: 0.001
    base_orientation: 0.002
    base_linear_velocity: 0.005
    base_angular_velocity: 0.005
    joint_position: 0.00044
    joint_velocity: 0.01
  seed: 0
state_machine:
  kind: balancing
  com_amplitude: [0.0, 0.02, 0.0]
  com_frequency: 0.25
backends:
  - {backend: qp, label: qp, options: {solver: daqp, n_facets: 12}}
  - {backend: socp, label: socp, options: {solver: clarabel}}
  - {backend: jerk, label: jerk, options: {kp: [30, 30, 10, 30, 30, 30], touchdown_margin: 0.5, k_e: 0.0}}
