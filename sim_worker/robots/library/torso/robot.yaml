# atg's own arm-and-head torso (sim_worker/sim/assets/tool_stand.xml), kept for the paper's
# reproduction: a 7-joint right arm whose three-finger hand is fixed open (no gripper), a head
# RGB-D camera on a kinematic pan/tilt/zoom head. Its values are the ones the code had before
# robot specs (sim_worker/sim/robot_body.py TORSO): the same seeds give the same funnels.
name: torso
description: "atg's arm-and-head torso of the paper's reproduction (pregrasp only: no gripper)"
mjcf: package:sim_worker.sim.assets/tool_stand.xml
scene: self
arm:
  joints: [shoulder_pitch, shoulder_roll, shoulder_yaw, elbow, wrist_yaw, wrist_pitch, wrist_roll]
  # The contact world's servos (the ideal world keeps tool_stand.xml's gains): shoulder and
  # elbow carry the arm's weight, the wrist only the hand.
  actuators:
    - {name: shoulder_pitch, kp: 2000.0, kv: 80.0, max_torque_nm: 60.0}
    - {name: shoulder_roll, kp: 2000.0, kv: 80.0, max_torque_nm: 60.0}
    - {name: shoulder_yaw, kp: 1500.0, kv: 50.0, max_torque_nm: 40.0}
    - {name: elbow, kp: 1500.0, kv: 50.0, max_torque_nm: 40.0}
    - {name: wrist_yaw, kp: 300.0, kv: 6.0, max_torque_nm: 10.0}
    - {name: wrist_pitch, kp: 300.0, kv: 6.0, max_torque_nm: 10.0}
    - {name: wrist_roll, kp: 300.0, kv: 6.0, max_torque_nm: 10.0}
  hand_site: grasp
  wrist_body: wrist
  bodies: [shoulder, forearm, wrist, hand, thumb, index, middle]
  collision_geoms: [upper_arm, forearm, wrist_ball, palm, thumb, index, middle]
  # The arm hanging at the robot's side, elbow slightly bent: nothing of the robot is in the
  # head camera's view (aspect 1, "tool-in-view").
  park_q_rad: [0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]
  # The hand about 7 cm right of the handle at the grasp orientation; an IK seed for moves that
  # start far away (from the park pose).
  ready_q_rad: [0.501, 0.185, 0.115, 1.201, 0.107, 0.151, -0.174]
  # A folded arm, hand raised beside the head, clear of the table: contact-world moves whose
  # straight joint path would sweep the hand through the table go through it.
  lift_q_rad: [-0.95, 0.0, 0.0, 2.2, 0.0, -1.2, 0.0]
  # Hand x forward, palm normal (hand y) to the robot's left (towards the handle, which the
  # hand approaches from the right), hand z up.
  grasp_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
torso_lift: null
gripper: null
head:
  camera: head
  # A kinematic head: it turns about the centre of the head sphere (sim_worker/sim/head.py).
  pan_joint: null
  tilt_joint: null
  pivot_m: [0.1, 0.0, 1.33]
  pan_range_rad: [-0.6, 0.6]
  tilt_range_rad: [-0.4, 0.4]
  zoom_range: [1.0, 20.0]
sensors:
  # The forearm's load cell: three force axes at the wrist body's origin (the contact world
  # adds its site).
  wrist_force: {kind: load-cell, site: null}
  finger_positions: false
  joint_encoders: true
# The realistic profile's figures for this robot's sensors (docs/noise.md): a Kinect-class
# structured-light camera, its calibration, its encoders and an ATI Mini45 load cell.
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
