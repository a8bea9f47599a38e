# Hand mapping of the Shadow Dexterous Hand (right) as gymnasium-robotics ships it (OpenAI's
# HandReach model: shared.xml + robot.xml, included by reach.xml). YAML only: the MJCF is used as is.
#
# Palm frame of the MJCF: z = wrist -> fingers, -y = palmar normal, +x = towards the thumb/index.
# Joint centres are body origins; fingertips are the model's S_*tip sites.
# The distal joints FFJ0/MFJ0/RFJ0/LFJ0 are unactuated in the file (a fixed tendon with a ±1 mm
# limit couples each to its J1, J0 ≈ 1.14·J1); here every hinge gets its own position actuator, and
# the loader reads the tendon and keeps the actions on it (docs/hands.md "Joint couplings").
name: shadow_right
mjcf: pkg://gymnasium_robotics/envs/assets/hand/reach.xml
root_body: "robot0:hand mount"
strip_world: true        # drop reach.xml's floor and target/finger marker sites
add_base: true           # the forearm is fixed in the file: 3 slides + 3 hinges above it
reset_root_pose: true    # ignore reach.xml's mount pose; base_pos/base_quat place the hand
# palm down and fingers along +y with the palm at (0, -0.1, 0.2), like our MPL hand at neutral;
# the base hinges sit at the forearm's end, 0.29 m behind the palm
base_pos: [0.0, -0.39, 0.19]
base_quat: [0.0, 0.0, 0.70710678, 0.70710678]
gravcomp: true           # held by the base like our MPL hand (5.3 kg with the 4 kg forearm)
# base gains (slides, hinges) given: in the scene the hand holds its pose (< 1 mm drift in 0.5 s)
# and follows a 2 cm base step by 19 mm in 0.2 s
add_actuators: {kp: 2.0, kv: 0.04, base_kp: [400.0, 400.0], base_kv: [8.0, 8.0]}
replace_actuators: true  # the file's actuators skip J0: one joint actuator per hinge instead
keypoints:
  - {body: "robot0:palm"}                       # wrist: WRJ0 centre, base of the palm
  - {body: "robot0:thbase"}                     # thumb CMC (THJ4/THJ3)
  - {body: "robot0:thhub"}                      # thumb MCP (THJ2/THJ1)
  - {body: "robot0:thdistal"}                   # thumb IP (THJ0)
  - "robot0:S_thtip"
  - {body: "robot0:ffknuckle"}                  # index MCP (FFJ3/FFJ2)
  - {body: "robot0:ffmiddle"}                   # PIP (FFJ1)
  - {body: "robot0:ffdistal"}                   # DIP (FFJ0)
  - "robot0:S_fftip"
  - {body: "robot0:mfknuckle"}
  - {body: "robot0:mfmiddle"}
  - {body: "robot0:mfdistal"}
  - "robot0:S_mftip"
  - {body: "robot0:rfknuckle"}
  - {body: "robot0:rfmiddle"}
  - {body: "robot0:rfdistal"}
  - "robot0:S_rftip"
  - {body: "robot0:lfknuckle"}                  # little MCP (LFJ3/LFJ2; LFJ4 is the metacarpal cup)
  - {body: "robot0:lfmiddle"}
  - {body: "robot0:lfdistal"}
  - "robot0:S_lftip"
palm_point: {body: "robot0:palm", pos: [0.011, -0.011, 0.045]}   # palmar surface, centre of C_palm0
tip_points: ["robot0:S_thtip", "robot0:S_fftip", "robot0:S_mftip", "robot0:S_rftip", "robot0:S_lftip"]
# action order: 6 global DoF, then the 24 hinges in file order
actuators: [base_x, base_y, base_z, base_rz, base_ry, base_rx,
            "robot0:WRJ1", "robot0:WRJ0",
            "robot0:FFJ3", "robot0:FFJ2", "robot0:FFJ1", "robot0:FFJ0",
            "robot0:MFJ3", "robot0:MFJ2", "robot0:MFJ1", "robot0:MFJ0",
            "robot0:RFJ3", "robot0:RFJ2", "robot0:RFJ1", "robot0:RFJ0",
            "robot0:LFJ4", "robot0:LFJ3", "robot0:LFJ2", "robot0:LFJ1", "robot0:LFJ0",
            "robot0:THJ4", "robot0:THJ3", "robot0:THJ2", "robot0:THJ1", "robot0:THJ0"]
# neutral = IK cold start: a relaxed, slightly curled hand. Straight fingers are a singular start for
# DLS when the target finger is shorter than the Shadow's (e.g. a human pinky), and it then settles
# in a curled-MCP local minimum; a curled start avoids that.
neutral: {"robot0:FFJ2": 0.3, "robot0:FFJ1": 0.3, "robot0:FFJ0": 0.3,
          "robot0:MFJ2": 0.3, "robot0:MFJ1": 0.3, "robot0:MFJ0": 0.3,
          "robot0:RFJ2": 0.3, "robot0:RFJ1": 0.3, "robot0:RFJ0": 0.3,
          "robot0:LFJ2": 0.3, "robot0:LFJ1": 0.3, "robot0:LFJ0": 0.3,
          "robot0:THJ4": 0.3, "robot0:THJ3": 0.3, "robot0:THJ1": 0.1}
# the wrist joints duplicate the global rotation: IK keeps them near neutral
ik_regularize: {"robot0:WRJ1": 0.05, "robot0:WRJ0": 0.05}
# base hinges are 0.29 m behind the palm: 0.07 rad moves it by 2 cm
pso_box: {base_x: 0.02, base_y: 0.02, base_z: 0.02, base_rz: 0.07, base_ry: 0.07, base_rx: 0.07}
