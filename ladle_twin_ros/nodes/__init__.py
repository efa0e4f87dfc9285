"""Thin rclpy nodes over the core: parameters, topics, timers and diagnostics only."""
