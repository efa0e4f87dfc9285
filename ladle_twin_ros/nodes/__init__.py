"""Thin rclpy nodes over the core: parameters, topics, timers and diagnostics only."""

# set by the launcher for the nodes it starts: a node that sees it stops when that process dies
LAUNCHER_PID_ENV = "LADLE_TWIN_LAUNCHER_PID"
# "1" for a node the launcher restarted: what it goes on with is flagged, checkpoint or not
RESTARTED_ENV = "LADLE_TWIN_RESTARTED"
# a node that cannot run with its configuration (a port in use, a bad file: sysexits' EX_CONFIG)
# exits with it, its reason in one line on stderr and in the file the launcher names in
# CONFIG_ERROR_ENV; the launcher does not restart it
EXIT_CONFIG = 78
CONFIG_ERROR_ENV = "LADLE_TWIN_CONFIG_ERROR_FILE"


class NodeConfigError(Exception):
    """The node cannot run with its configuration: one line, and no restart would help."""
