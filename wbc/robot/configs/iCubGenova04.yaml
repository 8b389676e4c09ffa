# iCub Genova04 (a real iCub of icub-models), the same 23 torque-controlled
# joints (legs 2x6, torso 3, shoulder pitch/roll/yaw + elbow per arm). Every other joint
# (neck, wrists) is locked at locked_posture (0 rad where not listed).
robot: iCubGenova04
base_link: root_link
controlled_joints:
  [torso_pitch, torso_roll, torso_yaw,
   l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow,
   r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow,
   l_hip_pitch, l_hip_roll, l_hip_yaw, l_knee, l_ankle_pitch, l_ankle_roll,
   r_hip_pitch, r_hip_roll, r_hip_yaw, r_knee, r_ankle_pitch, r_ankle_roll]
locked_posture:
  neck_pitch: 0.0
  neck_roll: 0.0
  neck_yaw: 0.0
# Balancing posture: slightly bent knees, arms forward; the ankle pitch makes the soles level.
home_posture:
  torso_pitch: 0.0
  l_shoulder_pitch: -0.35
  l_shoulder_roll: 0.45
  l_shoulder_yaw: 0.0
  l_elbow: 0.75
  r_shoulder_pitch: -0.35
  r_shoulder_roll: 0.45
  r_shoulder_yaw: 0.0
  r_elbow: 0.75
  l_hip_pitch: 0.45
  l_knee: -0.75
  l_ankle_pitch: -0.30
  r_hip_pitch: 0.45
  r_knee: -0.75
  r_ankle_pitch: -0.30
feet:
  left: {frame: l_sole, x: [-0.07, 0.12], y: [-0.045, 0.045]}
  right: {frame: r_sole, x: [-0.07, 0.12], y: [-0.045, 0.045]}
torque_limit: 60.0
# Reflected motor inertia, kg m^2: rotor + harmonic drive inertia times the squared gear ratio,
# as the public reference implementation states them for the real iCub
# (robotology/whole-body-controllers, floating-base-balancing-torque-control,
# gainsAndReferences.m, "Parameters for motors reflected inertia"): legs and torso pitch/roll
# (0.0827 + 0.054) 1e-4 kg m^2, torso yaw and arms (0.0585 + 0.021) 1e-4, ratio 100 (150 at
# the hip pitch). The coupled shoulders and torso get the uncoupled values (MuJoCo's armature is
# per joint; that code's INCLUDE_COUPLING = false). Without it this model's 1e-5 kg m^2 links
# chatter at the 1 ms step (docs/scenarios.md).
armature:
  torso_pitch: 0.1367
  torso_roll: 0.1367
  torso_yaw: 0.0795
  l_shoulder_pitch: 0.0795
  l_shoulder_roll: 0.0795
  l_shoulder_yaw: 0.0795
  l_elbow: 0.0795
  r_shoulder_pitch: 0.0795
  r_shoulder_roll: 0.0795
  r_shoulder_yaw: 0.0795
  r_elbow: 0.0795
  l_hip_pitch: 0.3045
  l_hip_roll: 0.1367
  l_hip_yaw: 0.1367
  l_knee: 0.1367
  l_ankle_pitch: 0.1367
  l_ankle_roll: 0.1367
  r_hip_pitch: 0.3045
  r_hip_roll: 0.1367
  r_hip_yaw: 0.1367
  r_knee: 0.1367
  r_ankle_pitch: 0.1367
  r_ankle_roll: 0.1367
