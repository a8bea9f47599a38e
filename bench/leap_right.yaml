# Hand mapping of the right LEAP hand (URDF from dex-urdf, the companion collection of dex-retargeting),
# for the benches only: the URDF lives outside the repository (../shared/peers), so tests never use this
# file.  Four fingers (index, middle, ring, thumb), 16 joints: the pinky keypoints are null.
# Frame of the URDF's root link `base` = dex-retargeting's operator frame: x palmar normal, y pinky -> thumb,
# z wrist -> fingers (the same axes as our MPL's palm frame).  At zero the fingers are straight and the thumb
# lies in the palm plane pointing along +y, its pad facing the fingers.
# Per finger the chain is palm -> MCP flexion (joints 1/5/9, about y) -> abduction (0/4/8, about x, 38 mm
# distal, carried by the flexion) -> PIP (2/6/10) -> DIP (3/7/11).  Thumb: 12 (about the hand's long axis:
# opposition), 13 (about the thumb's own proximal axis: turns its flexion plane), 14 (MCP), 15 (IP).
# The finger bodies' origins sit on their joint axes but 14 mm off the finger's midline (along the axis); the
# keypoints are moved along the axes onto the midline (the abduction axis's plane), so that a straight finger
# reads 0 deg at every flexion joint.
# bench_fidelity (1 subject, 10 Hz, clean): 8.3 deg mean flexion error (MPL 2.1); 6.6 deg with the thumb's angle
# weight at the end of this file (2 subjects, 30 Hz). What remains is the hand's
# kinematics, not a keypoint: thumb CMC/MCP 21/26 deg (its proximal segment only swings in the plane across the
# fingers, so the MCP (14) must bend to point the thumb distally), ring/index MCP 17/8.5 deg (the MCPs sit 45 mm
# either side of the wrist->middle line, 27 deg, against about 10 deg on a human).
# `hand-retarget synth --hand` this file plans the operator's grasp on the LEAP (its palm normal from the ring MCP);
# `--operator human` gives the same demonstration for every hand.
name: leap_right
# bench/ -> ../../shared = /work/shared (this file is at /work/main/bench/)
mjcf: ../../shared/peers/dex-urdf/robots/hands/leap_hand/leap_hand_right.urdf  # relative to this file
compiler: {balanceinertia: true, fusestatic: false}  # as in shared/peers/README.md (keeps `base` and the *_tip_head bodies)
# the URDF brings MuJoCo's defaults (Euler, pyramidal cone); our MPL's physics instead: the servo damping on the
# 3 g thumb_pip / 16 g fingertip links is integrated implicitly, and the MPL's grasp contact settings
option: {integrator: implicitfast, cone: elliptic, impratio: 5}
add_base: true           # the URDF has no floating base: 3 slides + 3 hinges above `base`
reset_root_pose: true    # `base` is at the origin already; base_pos/base_quat place the hand
# palm down, fingers along world +y, thumb towards -x (the MPL's wrist_frame quat), base hinges at the wrist
# like our MPL's; base_pos puts the wrist keypoint at (0, -0.1, 0.2) where the MPL's and Shadow's are
base_pos: [0.0011, -0.1, 0.2187]
base_quat: [0.5, -0.5, 0.5, 0.5]
gravcomp: true           # held by the base like our MPL hand (0.75 kg)
# the URDF has no actuators: finger servos as on the MPL/Allegro (the URDF's 0.95 N m effort limit stays as the
# joints' actuator force range). Automatic base gains at 4 Hz, not 2: in the scene the hand holds its pose
# (0 mm drift in 0.5 s) and follows a 2 cm base step by 19.7 mm in 0.2 s (14.2 mm at 2 Hz), like the Shadow's
add_actuators: {kp: 2.0, kv: 0.04, base_hz: 4.0}
keypoints:
  - {body: base, pos: [0.0187, 0.0011, 0.0]}          # wrist: palm base, at the MCP axes' height above the palm so a straight finger reads 0 deg at the MCP
  - {body: thumb_temp_base, pos: [0.0, 0.0, -0.013]}  # thumb CMC: where the joint 12 and 13 axes cross (rigid wrist->CMC bone)
  - {body: thumb_dip, pos: [0.0, 0.0, -0.0145]}       # thumb MCP: joint 14 axis on the thumb's midline (= joint 13's axis)
  - {body: thumb_fingertip, pos: [0.0, 0.0, -0.0147]} # thumb IP: joint 15 axis on the midline
  - {body: thumb_tip_head}                            # thumb tip: the URDF's tip, on the midline 2 mm inside the end
  - {body: mcp_joint, pos: [0.0, 0.0, 0.0145]}        # index MCP: on the joint 1 (flexion) axis, so the palm bones are rigid; the abduction (joint 0) sits 38 mm distal
  - {body: dip, pos: [0.0, 0.0, 0.0143]}              # index PIP: joint 2 axis on the midline
  - {body: fingertip, pos: [0.0, 0.0, 0.0141]}        # index DIP: joint 3 axis on the midline
  - {body: index_tip_head}                            # index tip (0.9 mm lateral of the midline: < 1 deg)
  - {body: mcp_joint_2, pos: [0.0, 0.0, 0.0145]}      # middle (joints 5, 4, 6, 7), same offsets as the index
  - {body: dip_2, pos: [0.0, 0.0, 0.0143]}
  - {body: fingertip_2, pos: [0.0, 0.0, 0.0141]}
  - {body: middle_tip_head}
  - {body: mcp_joint_3, pos: [0.0, 0.0, 0.0145]}      # ring (joints 9, 8, 10, 11)
  - {body: dip_3, pos: [0.0, 0.0, 0.0143]}
  - {body: fingertip_3, pos: [0.0, 0.0, 0.0141]}
  - {body: ring_tip_head}
  - null                   # no pinky
  - null
  - null
  - null
palm_point: {body: base, pos: [0.0345, 0.0011, 0.045]}  # palmar surface of the palm boxes, on the middle finger's line, halfway wrist -> MCPs
# E_task tips on the pads' surfaces (the white tip meshes: pad depth is measured from spheres/capsules only, so a
# point inside a box/mesh pad would make E_task push the pad into the object): the flat pad's centre
tip_points: [{body: thumb_fingertip, pos: [-0.0113, -0.0473, -0.0147]},  # thumb pad (faces the fingers at zero)
             {body: fingertip, pos: [-0.0113, -0.0358, 0.0141]},          # index pad (palmar side, 14 mm from the end)
             {body: fingertip_2, pos: [-0.0113, -0.0358, 0.0141]},
             {body: fingertip_3, pos: [-0.0113, -0.0358, 0.0141]},
             null]
# action order: 6 global DoF, then the 16 joints finger by finger, proximal to distal
actuators: [base_x, base_y, base_z, base_rz, base_ry, base_rx,
            "1", "0", "2", "3",       # index: MCP flexion, abduction, PIP, DIP
            "5", "4", "6", "7",       # middle
            "9", "8", "10", "11",     # ring
            "12", "13", "14", "15"]   # thumb
# neutral = IK cold start: a relaxed, slightly curled hand (straight fingers are a singular start for DLS),
# thumb half rotated out of the palm plane
neutral: {"1": 0.2, "2": 0.2, "3": 0.2, "5": 0.2, "6": 0.2, "7": 0.2, "9": 0.2, "10": 0.2, "11": 0.2,
          "12": 0.6, "13": 0.4, "14": 0.2, "15": 0.2}
# base hinges at the wrist like the MPL's: the MPL's box (a 0.1 rad turn moves the tips by 2 cm)
pso_box: {base_x: 0.04, base_y: 0.04, base_z: 0.04, base_rz: 0.1, base_ry: 0.1, base_rx: 0.1}
# the thumb's chain is unlike the human's: with its keypoints alone its flexion does not follow (correlation -0.02 on
# opposition, 0.73 on free motion); x30 on its angle terms gives 0.84 / 0.96. Near the object the factor fades out
# (IKConfig.angle_weights_near/far), so the grasp keeps its tip positions: 10/16 clean, 4/16 hpe against 9/16, 4/16
ik_angle_weights: {thumb: 30.0}
