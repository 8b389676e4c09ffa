# iCub 2.5 (Gazebo model of icub-models) with every movable joint controlled: the 23 joints of
# iCubGazeboV2_5 plus the neck (3) and the wrists (2x3), 32 joints, nothing locked. Used by the
# benchmark (benchmarks) to see how the per-step cost grows with the model; the balancing
# experiments use iCubGazeboV2_5.
robot: iCubGazeboV2_5
base_link: root_link
controlled_joints:
  [torso_pitch, torso_roll, torso_yaw,
   neck_pitch, neck_roll, neck_yaw,
   l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow,
   l_wrist_prosup, l_wrist_pitch, l_wrist_yaw,
   r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow,
   r_wrist_prosup, r_wrist_pitch, r_wrist_yaw,
   l_hip_pitch, l_hip_roll, l_hip_yaw, l_knee, l_ankle_pitch, l_ankle_roll,
   r_hip_pitch, r_hip_roll, r_hip_yaw, r_knee, r_ankle_pitch, r_ankle_roll]
locked_posture: {}
# The balancing posture of iCubGazeboV2_5 (the ankle pitch makes the soles level); neck and
# wrists at 0 rad, where iCubGazeboV2_5 locks them.
home_posture:
  torso_pitch: 0.0
  neck_pitch: 0.0
  neck_roll: 0.0
  neck_yaw: 0.0
  l_shoulder_pitch: -0.35
  l_shoulder_roll: 0.45
  l_shoulder_yaw: 0.0
  l_elbow: 0.75
  l_wrist_prosup: 0.0
  l_wrist_pitch: 0.0
  l_wrist_yaw: 0.0
  r_shoulder_pitch: -0.35
  r_shoulder_roll: 0.45
  r_shoulder_yaw: 0.0
  r_elbow: 0.75
  r_wrist_prosup: 0.0
  r_wrist_pitch: 0.0
  r_wrist_yaw: 0.0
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
