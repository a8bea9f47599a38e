"""rosbag2 (MCAP) input and output with the rosbags library (no rclpy).

- ``typestore``: the ROS 2 Jazzy message types the bags use.
- ``read``: reading demonstrations, replays and metrics from a bag.
- ``write``: ``BagWriter``, a plain bag writer.
- ``crash_safe_writer``: ``EpisodeWriter``, the recorder's crash-safe episode writer.
- ``recovery``: ``recover_bag`` for an unfinished or damaged recording.
- ``mcap_stream``: the sequential MCAP reader, for complete and cut-short files.
- ``depth_image``: depth image fields -> millimetres.
"""

__all__ = ["crash_safe_writer", "depth_image", "mcap_stream", "read", "recovery", "typestore", "write"]
