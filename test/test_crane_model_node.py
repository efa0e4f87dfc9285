"""The crane model node fed one sample at a time, in an order the DDS graph can deliver them: the
streams are separate topics, so a load cell sample can overtake a command stamped before it."""

from __future__ import annotations

import subprocess
import sys
import time
import uuid
from collections.abc import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from ladle_twin_msgs.msg import HoistCommand, LoadCells
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.nodes.common import STREAM_QOS, TWIN_QOS, stamp_seconds, to_stamp
from ladle_twin_ros.topics import CELLS_TOPIC, HOIST_TOPIC, JOINT_STATES_TOPIC


def test_a_new_ladle_hooked_ahead_of_the_clock_leaves_earlier_commands_on_time() -> None:
    """The hook's sample comes before a command stamped 0.1 s earlier: the fresh crane is built
    when the model steps to the hook, so the command still acts at its stamp (not "late")."""
    plant = load_plant()
    hooks = plant.crane.main_hook_mass, plant.crane.aux_hook_mass
    ladle = plant.ladle.empty_mass + 300e3
    ns = f"/crane_{uuid.uuid4().hex[:8]}"
    node_proc = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.crane_model_node", "--ros-args",
                                  "-p", "use_sim_time:=true", "-p", "diagnostics_period:=0.2",
                                  "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"])
    rclpy.init()
    node = rclpy.create_node("crane_feed_test", namespace=ns)
    clock_pub = node.create_publisher(Clock, "clock", 10)
    cells_pub = node.create_publisher(LoadCells, CELLS_TOPIC, STREAM_QOS)
    cmd_pub = node.create_publisher(HoistCommand, HOIST_TOPIC, STREAM_QOS)
    report: dict[str, str] = {}
    joint_stamps: list[float] = []

    def on_diag(msg: DiagnosticArray) -> None:
        report.clear()
        report.update({kv.key: kv.value for kv in msg.status[0].values})

    node.create_subscription(DiagnosticArray, "diagnostics", on_diag, 10)
    node.create_subscription(JointState, JOINT_STATES_TOPIC,
                             lambda m: joint_stamps.append(stamp_seconds(m.header.stamp)), TWIN_QOS)

    def spin_until(done: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < end, f"no {what} within {timeout} s; last report {report}"
            rclpy.spin_once(node, timeout_sec=0.05)

    def clock(t: float) -> None:
        msg = Clock()
        to_stamp(t, msg.clock)
        clock_pub.publish(msg)

    def cells(t: float, main_kg: float, aux_kg: float, heard: int) -> None:
        msg = LoadCells(main_hoist_kg=main_kg, aux_hoist_kg=aux_kg)
        to_stamp(t, msg.header.stamp)
        cells_pub.publish(msg)
        spin_until(lambda: report.get(f"received.{CELLS_TOPIC}") == str(heard), 10, f"load cell sample {heard}")

    def command(t: float, heard: int) -> None:
        msg = HoistCommand()
        to_stamp(t, msg.header.stamp)
        cmd_pub.publish(msg)
        spin_until(lambda: report.get(f"received.{HOIST_TOPIC}") == str(heard), 10, f"command {heard}")

    try:
        spin_until(lambda: cells_pub.get_subscription_count() > 0 and cmd_pub.get_subscription_count() > 0
                   and clock_pub.get_subscription_count() > 0 and bool(report), 60, "crane model node")
        clock(10.0)
        cells(10.0, *hooks, heard=1)  # empty hooks
        command(10.0, heard=1)
        clock(12.0)
        spin_until(lambda: bool(joint_stamps) and joint_stamps[-1] >= 11.7, 10, "joint states to 11.7 s")
        cells(12.0, hooks[0] + 0.6 * ladle, hooks[1] + 0.4 * ladle, heard=2)  # a ladle, 0.2 s ahead
        command(11.9, heard=2)
        clock(13.0)
        spin_until(lambda: joint_stamps[-1] >= 12.7, 10, "joint states past the hook")
        assert "rejected.late_command" not in report, report
        assert joint_stamps == sorted(joint_stamps)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        node_proc.terminate()
        node_proc.wait(timeout=10)
