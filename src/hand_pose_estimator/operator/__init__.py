"""The synthetic human operator: motion generators and the synthetic skeleton bags built from them.

- ``human_hand``: a human hand's shape and joint limits.
- ``free_motion``: free finger motion and thumb-opposition sequences.
- ``synthetic_operator``: the grasp planner and the operator that reaches, grasps and lifts.
- ``operator_camera``: the operator rendered as a depth camera sees it.
- ``synth_bag``: ``hand-retarget synth``: an operator's skeleton stream as a bag.
"""

__all__ = ["free_motion", "human_hand", "operator_camera", "synth_bag", "synthetic_operator"]
