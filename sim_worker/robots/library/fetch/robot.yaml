# The Fetch mobile manipulator (Fetch Robotics), as gymnasium-robotics 1.4.2 ships it (MIT;
# mjcf/PROVENANCE.md), composed by fetch.xml. atg attaches it to its world at `base` and edits
# it at load with mujoco.MjSpec (sim_worker/sim/fetch_world.py): the vendored files stay byte
# for byte.
name: fetch
description: "Fetch mobile manipulator: 7-DOF arm, torso lift, parallel gripper, pan-tilt RGB-D head"
mjcf: fetch.xml
scene: attach
# The base 1.0 m behind the stand's post (x 0.6): the handle is 0.97 m in front of the
# shoulder's pan axis. Nearer, a level grasp at the stand's height folds the elbow to its limit;
# farther, the tins' grasp (9 cm above the table) straightens it (docs/decisions/0042-the-fetch.md).
base: {pos_m: [-0.4, 0.0, 0.0], yaw_rad: 0.0}
arm:
  joints:
    - robot0:shoulder_pan_joint
    - robot0:shoulder_lift_joint
    - robot0:upperarm_roll_joint
    - robot0:elbow_flex_joint
    - robot0:forearm_roll_joint
    - robot0:wrist_flex_joint
    - robot0:wrist_roll_joint
  # Created at load (the vendored arm has none: a mocap weld drove it). Torque limits are the
  # fetch_description URDF's joint efforts (N·m).
  actuators:
    - {name: shoulder_pan, kp: 1500.0, kv: 0.0, max_torque_nm: 33.82, create: true}
    - {name: shoulder_lift, kp: 1500.0, kv: 0.0, max_torque_nm: 131.76, create: true}
    - {name: upperarm_roll, kp: 1000.0, kv: 0.0, max_torque_nm: 76.94, create: true}
    - {name: elbow_flex, kp: 1000.0, kv: 0.0, max_torque_nm: 66.18, create: true}
    - {name: forearm_roll, kp: 500.0, kv: 0.0, max_torque_nm: 29.35, create: true}
    - {name: wrist_flex, kp: 500.0, kv: 0.0, max_torque_nm: 25.7, create: true}
    - {name: wrist_roll, kp: 300.0, kv: 0.0, max_torque_nm: 7.36, create: true}
  # The vendored grip site, which the contact world moves to the finger pads' centre.
  hand_site: robot0:grip
  wrist_body: robot0:gripper_link
  bodies:
    - robot0:shoulder_pan_link
    - robot0:shoulder_lift_link
    - robot0:upperarm_roll_link
    - robot0:elbow_flex_link
    - robot0:forearm_roll_link
    - robot0:wrist_flex_link
    - robot0:wrist_roll_link
    - robot0:gripper_link
    - robot0:r_gripper_finger_link
    - robot0:l_gripper_finger_link
  collision_geoms:
    - robot0:elbow_flex_link
    - robot0:forearm_roll_link
    - robot0:wrist_flex_link
    - robot0:wrist_roll_link
    - robot0:gripper_link
    - robot0:r_gripper_finger_link
    - robot0:l_gripper_finger_link
  # The arm lowered at the robot's right, the hand level and out of the head camera's view.
  park_q_rad: [-1.4, 1.2, 0.0, -1.3, 0.0, 0.1, 0.0]
  # The hand level, 12 cm behind the handle's height: an IK seed for the pregrasp.
  ready_q_rad: [0.0, 1.2, 0.0, -1.35, 0.0, 0.15, 0.0]
  # The hand raised high and close: a waypoint clear of the table.
  lift_q_rad: [0.0, -0.6, 0.0, 1.2, 0.0, -0.6, 0.0]
  # Gripper x forward (the approach), fingers closing along the world's y, z up.
  grasp_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
# Raised to its top: a level grasp at the stand's height needs it (NOTES.md, "The Fetch").
torso_lift:
  joint: robot0:torso_lift_joint
  actuator: {name: torso_lift, create: true, kp: 1000000.0, max_force_n: 5000.0}
  position_m: 0.38
# The vendored fingers have no actuators (gymnasium's task files add them): one position servo
# per finger, stiff enough that the force limit saturates once a finger is stopped 1 cm short.
gripper:
  joints: [robot0:r_gripper_finger_joint, robot0:l_gripper_finger_joint]
  actuators:
    - {name: r_gripper_finger, create: true, kp: 5000.0}
    - {name: l_gripper_finger, create: true, kp: 5000.0}
  open_m: 0.05
  closed_m: 0.0
  max_force_n: 40.0
head:
  camera: head_camera_rgb
  pan_joint: robot0:head_pan_joint
  tilt_joint: robot0:head_tilt_joint
  pan_range_rad: [-1.57, 1.57]
  tilt_range_rad: [-0.76, 1.45]
  zoom_range: [1.0, 1.0]
sensors:
  # Six axes at the gripper link's origin (the contact world adds the site and both sensors).
  wrist_force: {kind: force-torque, site: null}
  finger_positions: true
  joint_encoders: true
# The head's PrimeSense Carmine 1.09 (docs/noise.md, "The Fetch"): no per-distance depth noise
# is published for it that this project could find, so its depth noise is the PS1080 family's
# Kinect model (Nguyen et al. 2012), as for the torso's camera. Calibration, encoders and the
# wrist sensor at the realistic profile's figures.
noise:
  depth:
    model: axial-quadratic
    axial_a_m: 0.0012
    axial_b_per_m: 0.0019
    axial_z0_m: 0.4
    lateral_px: 0.8
    edge_jump_m: 0.02
    edge_width_px: 1
  rgb_sigma_levels: 2.0
  camera_position_sigma_m: 0.002
  camera_rotation_sigma_deg: 0.2
  joint_encoder_offset_sigma_rad: 0.002
  wrist_force_sigma_n: 0.25
