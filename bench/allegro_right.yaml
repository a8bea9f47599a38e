# Hand mapping of the right Allegro hand (URDF from dex-urdf, the companion collection of
# dex-retargeting), for bench/bench_ik.py only: the URDF lives outside the repository
# (../shared/peers), so tests never use this file.  Four fingers: the pinky keypoints are null.
# Base frame = dex-retargeting's operator frame: x palm normal (forward), y pinky -> thumb,
# z wrist -> fingers.  Keypoints are given in the base_link frame, whose origin lies at the finger bases, 95 mm
# distal of the `wrist` link.  bench/bench_ik.py drops the added base (a fixed base in the operator frame).
name: allegro_right
mjcf: ../../shared/peers/dex-urdf/robots/hands/allegro_hand/allegro_hand_right.urdf  # relative to this file
compiler: {balanceinertia: true, fusestatic: false}  # as in shared/peers/README.md
add_base: true           # the URDF has no floating base: 3 slides + 3 hinges above base_link
reset_root_pose: true    # base_link is at the origin already; base_pos/base_quat place the hand
# palm down, fingers along world +y, thumb towards -x (as the LEAP's, same axes); base_pos puts the wrist
# keypoint at (0, -0.1, 0.2) where the MPL's, Shadow's and LEAP's are (the hinges sit at the finger bases)
base_pos: [0.0, -0.005, 0.2]
base_quat: [0.5, -0.5, 0.5, 0.5]
gravcomp: true           # held by the base like the MPL and LEAP
# the URDF has no actuators: finger servos, automatic base gains at 4 Hz as on the LEAP
add_actuators: {kp: 2.0, kv: 0.04, base_hz: 4.0}
keypoints:
  - {body: wrist}
  - {body: link_12.0}      # thumb CMC (on the joint_12 axis, so that the wrist->CMC bone is rigid)
  - {body: link_14.0}      # thumb MCP
  - {body: link_15.0}      # thumb IP
  - {body: link_15.0_tip}
  - {body: link_1.0}       # index MCP (joint_1 flexion; joint_0 is the abduction just below)
  - {body: link_2.0}
  - {body: link_3.0}
  - {body: link_3.0_tip}
  - {body: link_5.0}       # middle
  - {body: link_6.0}
  - {body: link_7.0}
  - {body: link_7.0_tip}
  - {body: link_9.0}       # ring
  - {body: link_10.0}
  - {body: link_11.0}
  - {body: link_11.0_tip}
  - null                   # no pinky
  - null
  - null
  - null
palm_point: {body: palm, pos: [0.02, 0.0, 0.03]}
tip_points: [{body: link_15.0_tip}, {body: link_3.0_tip}, {body: link_7.0_tip}, {body: link_11.0_tip}, null]
neutral: {"joint_1.0": 0.2, "joint_2.0": 0.2, "joint_3.0": 0.2, "joint_5.0": 0.2, "joint_6.0": 0.2,
          "joint_7.0": 0.2, "joint_9.0": 0.2, "joint_10.0": 0.2, "joint_11.0": 0.2,
          "joint_12.0": 0.8, "joint_13.0": 0.3, "joint_14.0": 0.2, "joint_15.0": 0.2}
pso_box: {base_x: 0.04, base_y: 0.04, base_z: 0.04, base_rz: 0.1, base_ry: 0.1, base_rx: 0.1}  # the LEAP's
