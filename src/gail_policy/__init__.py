"""GAIL policy: gymnasium grasp environment, BC + GAIL training and the policy node (docs/imitation.md).

Importing the package registers ``HandRetarget/Grasp-v0`` (:class:`gail_policy.env.GraspEnv`)."""

import gymnasium as gym

ENV_ID = "HandRetarget/Grasp-v0"

if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point="gail_policy.env:GraspEnv")
