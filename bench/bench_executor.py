"""CPU per received message: the twin's executor (nodes/executor.py) against rclpy's own.

One process, one run, both executors on the same graph in turn: a receiving node as the twin's
are (four readers with matched-event handlers, a timer) and a sender publishing one message at a
time, each taken before the next is sent (a paced replay or a live PLC feed; a lockstep slice's
burst gains more, from the draining). CPU of the whole process per message, publish included.

    python bench/bench_executor.py [N]
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import UInt32

from ladle_twin_ros.nodes.common import STREAM_QOS
from ladle_twin_ros.nodes.executor import DrainingExecutor


def cpu_per_message(executor_class: type[Executor], n: int) -> float:
    context = Context()
    rclpy.init(context=context)
    sender, receiver = Node("bench_sender", context=context), Node("bench_receiver", context=context)
    got: list[UInt32] = []
    for k in range(4):
        receiver.create_subscription(UInt32, f"input_{k}", got.append, STREAM_QOS,
                                     event_callbacks=SubscriptionEventCallbacks(matched=lambda _info: None))
    receiver.create_timer(1.0, lambda: None)
    pub = sender.create_publisher(UInt32, "input_0", STREAM_QOS)
    executor = executor_class(context=context)
    executor.add_node(receiver)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the reader did not match"
        executor.spin_once(timeout_sec=0.05)
    for _ in range(20):  # the matched events, the parameter events
        executor.spin_once(timeout_sec=0.01)
    start = time.process_time()
    for k in range(n):
        pub.publish(UInt32(data=k))
        while len(got) <= k:
            executor.spin_once(timeout_sec=1.0)
    per_message = (time.process_time() - start) / n
    executor.shutdown()
    sender.destroy_node()
    receiver.destroy_node()
    rclpy.shutdown(context=context)
    return per_message


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    rclpys = cpu_per_message(SingleThreadedExecutor, n)
    twins = cpu_per_message(DrainingExecutor, n)
    print(f"{n} messages, one at a time: rclpy SingleThreadedExecutor {rclpys * 1e6:.0f} us of CPU each, "
          f"DrainingExecutor {twins * 1e6:.0f} us: {rclpys / twins:.2f}x less")


if __name__ == "__main__":
    main()
