"""The synthetic human operator: motion generators and the synthetic skeleton bags built from them.

- ``human_hand``: a human hand's shape and joint limits.
- ``free_motion``: free finger motion and thumb-opposition sequences.
- ``hand_shape``: human bone lengths (``HumanHandShape``) and robot-hand specs rescaled to them.
- ``hand_roles``: a hand's actuator roles (finger, flexion, base slides, yaw, opposition) and pad depths.
- ``grasp_plan``: the grasp planner: the model's least-squares grasp of the object, pre-shape and squeeze.
- ``synthetic_operator``: the operator that reaches, grasps and lifts, played on a human-proportioned hand.
- ``operator_camera``: the operator rendered as a depth camera sees it.
- ``synth_bag``: ``hand-retarget synth``: an operator's skeleton stream as a bag.
"""

__all__ = [
    "free_motion",
    "grasp_plan",
    "hand_roles",
    "hand_shape",
    "human_hand",
    "operator_camera",
    "synth_bag",
    "synthetic_operator",
]
