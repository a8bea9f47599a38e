"""GAIL policy: gymnasium grasp environment, BC + GAIL training and the policy node."""
