"""rclpy nodes of the imitation stage (docs/imitation.md): ``policy_node`` serves the trained grasp policy.

They follow the live graph's node conventions (docs/live_graph.md) and reuse its helpers.
"""

from __future__ import annotations

from hand_retarget_ros.ros.nodes import LATCHED_QOS, LATEST_QOS, ConfigError, LogLimiter, declare, run_node

__all__ = ["LATCHED_QOS", "LATEST_QOS", "ConfigError", "LogLimiter", "declare", "run_node"]
