"""Pure, typed, ROS-free physics of the twin (no rclpy import anywhere below here)."""
