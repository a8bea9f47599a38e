"""ROS 2: the message conversions and the rclpy nodes, thin shells around the library.

- ``convert``: numpy <-> ROS message conversions (message packages only, no rclpy).
- ``nodes``: sim_node, retarget_node, recorder_node, skeleton_player and their shared helpers.
"""

__all__ = ["convert", "nodes"]
