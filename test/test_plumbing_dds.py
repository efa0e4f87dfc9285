"""A custom message crosses OS processes over Fast DDS (real rclpy, real DDS)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import rclpy
from ladle_twin_msgs.msg import PourState

HELPER = Path(__file__).parent / "helpers" / "pub_pour_state.py"
DEADLINE_S = 30.0


def test_pour_state_crosses_processes() -> None:
    topic = "plumbing/pour"
    child = subprocess.Popen([sys.executable, str(HELPER), topic, str(DEADLINE_S)])
    rclpy.init()
    node = rclpy.create_node("plumbing_subscriber")
    received: list[PourState] = []
    node.create_subscription(PourState, topic, received.append, 10)
    try:
        end = time.monotonic() + DEADLINE_S
        while len(received) < 3 and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
            assert child.poll() is None or received, "publisher process died"
    finally:
        node.destroy_node()
        rclpy.shutdown()
        child.terminate()
        child.wait(timeout=10)
    assert len(received) >= 3, f"only {len(received)} messages within {DEADLINE_S} s"
    first = received[0]
    assert first.header.frame_id == "ladle"
    assert first.poured_mass >= 1000.0
    assert first.poured_mass + first.remaining_mass == 332500.0
    assert first.flow_resistance_coefficient == 0.32
    assert first.pouring is True
    # Messages arrive in order and numbered.
    seqs = [m.poured_mass - 1000.0 for m in received]
    assert seqs == sorted(seqs)
