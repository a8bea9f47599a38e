"""The model: what the method optimises over and the physics it is checked against (no ROS).

- ``skeleton``: the 21-keypoint hand skeleton, bone lengths, eq. 7's rescale, camera extrinsics.
- ``intrinsics``: the pinhole camera model shared with the hand pose estimator.
- ``scene``: the object, the table and the timestep (config/scene.yaml).
- ``hand_model``: a hand's YAML mapping compiled with MuJoCo: actuators, keypoint sites, limits.
- ``pads``: how deep each fingertip point sits inside its pad (contact is measured from the pad's surface).
- ``site_jacobian``: the keypoint sites' Jacobians in one numpy call (for IK).
- ``object_distance``: signed distances from points to the object's surface, batched (closed form).
- ``energies``: E_pose, E_task and the fitness E of eq. 3-8.
- ``held_object``: whether the hand holds the object, and where a held object goes.
- ``sim``: the MuJoCo simulator wrapper: step, full state (``Simulator.full_state``), contacts.
- ``storm``: the reset-storm guard of the simulator node.
- ``reach``: whether a hand's base can bring its palm to the object (refused at load if not).
- ``servos``: each actuator as a second-order system (frequency, damping), and how far the servos hold the hand
  from the kinematic reading of its actions: what ``hand-retarget info`` flags.
- ``couplings``: the file's linear joint couplings (limited fixed tendons, equalities, URDF mimic joints) and the
  projection of actions onto them (``HandModel.clip``).
"""

__all__ = [
    "couplings",
    "energies",
    "hand_model",
    "held_object",
    "intrinsics",
    "object_distance",
    "pads",
    "reach",
    "scene",
    "servos",
    "sim",
    "site_jacobian",
    "skeleton",
    "storm",
]
