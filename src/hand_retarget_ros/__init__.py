"""Task-oriented hand motion retargeting for ROS 2: core (no rclpy), nodes and replay CLI."""

import os as _os

# Headless by default: offscreen rendering needs the GL backend chosen before mujoco is imported.
_os.environ.setdefault("MUJOCO_GL", "egl")
