"""A node's health: WARN while it drops bad samples, OK again once they stop (counts kept)."""

from __future__ import annotations

import math
import subprocess
import sys
import time
import uuid
from collections.abc import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from ladle_twin_msgs.msg import HoistCommand

from ladle_twin_ros.nodes.common import STREAM_QOS, to_stamp

OK, WARN = 0, 1


def test_warn_after_a_bad_sample_then_ok_again() -> None:
    ns = f"/health_{uuid.uuid4().hex[:8]}"
    node_proc = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.crane_model_node", "--ros-args",
                                  "-p", "reject_warn_hold:=2.0", "-r", f"__ns:={ns}"])
    rclpy.init()
    node = rclpy.create_node("health_test", namespace=ns)
    pub = node.create_publisher(HoistCommand, "crane/hoist_cmd", STREAM_QOS)
    seen: list[tuple[int, str, float]] = []  # level, rejected count, wall time

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            seen.append((status.level[0], values.get("rejected.non_finite_command", "0"), time.monotonic()))

    node.create_subscription(DiagnosticArray, "diagnostics", on_diag, 50)

    def command(rpm: float) -> None:
        msg = HoistCommand(main_hoist_rpm=rpm)
        to_stamp(node.get_clock().now().nanoseconds * 1e-9, msg.header.stamp)
        pub.publish(msg)

    def spin_until(done: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            command(0.0)  # the crane's input stays fresh (not STALE)
            rclpy.spin_once(node, timeout_sec=0.1)
            if done():
                return True
        return False

    try:
        assert spin_until(lambda: bool(seen) and seen[-1][0] == OK, 60), seen[-3:]
        command(math.nan)
        bad_at = time.monotonic()
        assert spin_until(lambda: seen[-1][:2] == (WARN, "1"), 10), seen[-3:]
        assert spin_until(lambda: seen[-1][:2] == (OK, "1"), 10), seen[-3:]  # the count stays
        assert seen[-1][2] - bad_at >= 2.0  # not before the hold time
    finally:
        node.destroy_node()
        rclpy.shutdown()
        node_proc.terminate()
        node_proc.wait(timeout=10)
