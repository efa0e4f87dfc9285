"""Child process for the DDS plumbing test: publish PourState until a deadline.

It waits for a subscriber to match (no fixed sleeps), then publishes numbered
messages at 20 Hz until it sees ``stop`` on stdin or the deadline passes.
"""

import sys
import time

import rclpy
from ladle_twin_msgs.msg import PourState
from rclpy.executors import ExternalShutdownException
from rclpy.utilities import ok, try_shutdown


def main() -> int:
    topic, deadline_s = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("plumbing_publisher")
    pub = node.create_publisher(PourState, topic, 10)
    end = time.monotonic() + deadline_s
    seq = 0
    try:
        while time.monotonic() < end and ok():
            if pub.get_subscription_count() > 0:
                msg = PourState()
                msg.header.frame_id = "ladle"
                msg.poured_mass = 1000.0 + seq
                msg.remaining_mass = 331500.0 - seq
                msg.flow_resistance_coefficient = 0.32
                msg.pouring = True
                pub.publish(msg)
                seq += 1
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
