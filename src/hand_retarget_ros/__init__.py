"""Task-oriented hand motion retargeting for ROS 2: core (no rclpy), nodes and replay CLI."""
