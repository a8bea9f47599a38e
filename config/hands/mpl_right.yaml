# Hand mapping of our MPL-like right hand (src/hand_retarget_ros/models/mpl_right.xml).
name: mpl_right
mjcf: mpl_right.xml
keypoints: [kp_wrist,
            kp_thumb_cmc, kp_thumb_mcp, kp_thumb_ip, kp_thumb_tip,
            kp_index_mcp, kp_index_pip, kp_index_dip, kp_index_tip,
            kp_middle_mcp, kp_middle_pip, kp_middle_dip, kp_middle_tip,
            kp_ring_mcp, kp_ring_pip, kp_ring_dip, kp_ring_tip,
            kp_pinky_mcp, kp_pinky_pip, kp_pinky_dip, kp_pinky_tip]
palm_point: palm_center
tip_points: [kp_thumb_tip, kp_index_tip, kp_middle_tip, kp_ring_tip, kp_pinky_tip]
# action order: 6 global DoF, then the 23 MPL joints (docs/contracts.md §5)
actuators: [base_x, base_y, base_z, base_rz, base_ry, base_rx,
            wrist_PRO, wrist_UDEV, wrist_FLEX,
            thumb_ABD, thumb_MCP, thumb_PIP, thumb_DIP,
            index_ABD, index_MCP, index_PIP, index_DIP,
            middle_ABD, middle_MCP, middle_PIP, middle_DIP,
            ring_ABD, ring_MCP, ring_PIP, ring_DIP,
            pinky_ABD, pinky_MCP, pinky_PIP, pinky_DIP]
neutral: {thumb_ABD: 0.4, index_MCP: 0.15, middle_MCP: 0.15, ring_MCP: 0.15, pinky_MCP: 0.15}
# the synthetic operator's pre-shape (hand_pose_estimator.operator.synthetic_operator.GraspPlanner): fingers half curled;
# the thumb is the grasp the planner found with the MPL's original thumb_MCP axis, refitted to the palmar-normal
# axis (docs/retargeting.md "Hand model")
grasp_preshape: {thumb_ABD: 0.85, thumb_MCP: -0.05, thumb_PIP: 0.97, thumb_DIP: 1.25,
                 index_ABD: 0.05, index_MCP: 0.8, index_PIP: 0.9, index_DIP: 0.6,
                 middle_ABD: 0.0, middle_MCP: 0.8, middle_PIP: 0.9, middle_DIP: 0.6,
                 ring_ABD: 0.05, ring_MCP: 0.8, ring_PIP: 0.9, ring_DIP: 0.6,
                 pinky_ABD: 0.05, pinky_MCP: 0.8, pinky_PIP: 0.9, pinky_DIP: 0.6}
# the wrist joints duplicate the global rotation: IK keeps them near neutral
ik_regularize: {wrist_PRO: 0.05, wrist_UDEV: 0.05, wrist_FLEX: 0.05}
# PSO search box half-widths that replace the ±20 %-of-range default: the global DoFs' ranges are
# workspace limits (±0.3 m, ±π), so 20 % of them would let the swarm move the hand by 12 cm / 72°.
# 4 cm / 0.1 rad covers the hand-position error of the `hpe` noise model (bench/bench_experiment.py).
pso_box: {base_x: 0.04, base_y: 0.04, base_z: 0.04, base_rz: 0.1, base_ry: 0.1, base_rx: 0.1}
