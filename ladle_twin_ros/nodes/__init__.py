"""Thin rclpy nodes over the core: parameters, topics, timers and diagnostics only."""

# set by the launcher for the nodes it starts: a node that sees it stops when that process dies
LAUNCHER_PID_ENV = "LADLE_TWIN_LAUNCHER_PID"
