"""ROS 2: the message conversions and the rclpy nodes, thin shells around the library.

- ``convert``: numpy <-> ROS message conversions (message packages only, no rclpy).
- ``nodes``: sim_node (with sim_params, sim_scene), retarget_node, recorder_node (with recorder_params,
  recorder_topics, peer_parameters), skeleton_player and their shared helpers.
"""

__all__ = ["convert", "nodes"]
