"""Thin rclpy nodes over the core: parameters, topics, timers and diagnostics only."""

import ctypes
import gc
import os
import signal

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


def freeze_heap() -> None:
    """Set up, a process's objects (rclpy's and rosbags' types, the plant and its tables,
    PyBullet's crane, a bag's inputs) live as long as it: moved out of the collector's reach, so
    that its full collections, a few tenths of a second each over that heap, walk only what came
    since. A short replay's player spent 0.64 of its 1.6 s of CPU in the collector, 0.4 in one
    full collection while importing rclpy; frozen first, 0.2."""
    gc.freeze()


def die_with(parent: int, what: str) -> None:
    """SIGTERM to this process when ``parent`` (its parent) dies, even by SIGKILL (Linux
    ``PR_SET_PDEATHSIG``); SystemExit if it is gone already. ``what`` names it for that."""
    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)
    if os.getppid() != parent:  # it died before that took effect
        raise SystemExit(f"{what}: its parent ({parent}) is gone; not starting")
