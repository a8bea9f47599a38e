# Hand mapping of the ADROIT hand (right; Kumar et al.) as gymnasium-robotics ships it for the DAPG relocate
# task: a 24-DoF Shadow-like hand on a forearm with its own 6 global joints ARTx ARTy ARTz (slides) and
# ARRx ARRy ARRz (hinges). YAML only: the MJCF is used as is, no add_base.
#
# Palm frame of the MJCF: z = wrist -> fingers, -y = palmar normal, +x = towards the thumb/index; the file's
# forearm pose (euler -1.57 0 3.14) already puts the palm down with the fingers along +y, like our MPL hand.
# World axes of the global joints: ARTx = -x, ARTy = +z, ARTz = +y.
# Joint centres are body origins; fingertips are the model's S_*tip sites.
name: adroit_right
mjcf: pkg://gymnasium_robotics/envs/assets/adroit_hand/adroit_relocate.xml
root_body: forearm
strip_world: true        # drop the relocate scene's table, ball, target, mocap tracker and ground
base_joints: [ARTx, ARTy, ARTz, ARRx, ARRy, ARRz]
# the file's ARTy (world up) range 0..0.2 m keeps the palm 19 cm above our table: let it reach down
joint_ranges: {ARTy: [-0.2, 0.2]}
gravcomp: true           # the 4 kg forearm is held by its global joints
# the file's global actuators are not position servos (gain 500, bias -200: target != joint value) and its
# finger servos have kp 1: one position actuator per joint instead; the global joints' gains come from the
# mass they move (hand_model.HandModel base_gains)
add_actuators: {kp: 2.0, kv: 0.04}
replace_actuators: true
keypoints:
  - {body: palm}                 # wrist: WRJ0 centre, base of the palm
  - {body: thbase}               # thumb CMC (THJ4/THJ3)
  - {body: thhub}                # thumb MCP (THJ2/THJ1)
  - {body: thdistal}             # thumb IP (THJ0)
  - S_thtip
  - {body: ffknuckle}            # index MCP (FFJ3/FFJ2)
  - {body: ffmiddle}             # PIP (FFJ1)
  - {body: ffdistal}             # DIP (FFJ0)
  - S_fftip
  - {body: mfknuckle}
  - {body: mfmiddle}
  - {body: mfdistal}
  - S_mftip
  - {body: rfknuckle}
  - {body: rfmiddle}
  - {body: rfdistal}
  - S_rftip
  - {body: lfknuckle}            # little MCP (LFJ3/LFJ2; LFJ4 is the metacarpal cup)
  - {body: lfmiddle}
  - {body: lfdistal}
  - S_lftip
palm_point: {body: palm, pos: [0.011, -0.011, 0.045]}   # palmar surface, centre of C_palm0
tip_points: [S_thtip, S_fftip, S_mftip, S_rftip, S_lftip]
actuators: [ARTx, ARTy, ARTz, ARRx, ARRy, ARRz, WRJ1, WRJ0,
            FFJ3, FFJ2, FFJ1, FFJ0, MFJ3, MFJ2, MFJ1, MFJ0, RFJ3, RFJ2, RFJ1, RFJ0,
            LFJ4, LFJ3, LFJ2, LFJ1, LFJ0, THJ4, THJ3, THJ2, THJ1, THJ0]
neutral: {ARTz: 0.17,
          FFJ2: 0.3, FFJ1: 0.3, FFJ0: 0.3, MFJ2: 0.3, MFJ1: 0.3, MFJ0: 0.3,
          RFJ2: 0.3, RFJ1: 0.3, RFJ0: 0.3, LFJ2: 0.3, LFJ1: 0.3, LFJ0: 0.3,
          THJ4: 0.3, THJ3: 0.3, THJ1: 0.1}
ik_regularize: {WRJ1: 0.05, WRJ0: 0.05}
