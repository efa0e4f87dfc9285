"""The nodes' spin loop (nodes.common.spin_until_stopped) with real rclpy: ``on_idle`` runs only
with nothing left to read. rclpy's executor takes a node's ready timers before its other
callbacks, so a rule that gives up on a silent input from a timer would judge it with the input
itself unread (a node starved of CPU on a loaded machine)."""

from __future__ import annotations

import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from ladle_twin_ros.nodes.common import spin_until_stopped


class _Probe(Node):
    def __init__(self, context: Context) -> None:
        super().__init__("spin_probe", context=context)
        self.events: list[str] = []
        self.stopped: list[bool] = []
        self.create_timer(0.05, lambda: self.events.append("timer"))
        self.input = self.create_guard_condition(lambda: self.events.append("input"))

    def on_idle(self) -> None:
        self.events.append("idle")
        if self.events.count("idle") == 3:
            self.stopped.append(True)


def test_idle_comes_after_every_ready_callback_timers_first_or_not() -> None:
    context = Context()
    rclpy.init(context=context)
    try:
        node = _Probe(context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        node.input.trigger()
        time.sleep(0.1)  # the timer is due too: both are ready at the first wait
        deadline = time.monotonic() + 10.0
        spin_until_stopped(executor, node, node.stopped, lambda: context.ok() and time.monotonic() < deadline)
        assert node.stopped, node.events  # idle three times within the deadline: nothing waits forever
        first_idle = node.events.index("idle")
        # what was ready at the first wait ran before the first idle, whichever order rclpy took them in
        assert {"timer", "input"} <= set(node.events[:first_idle]), node.events
        node.destroy_node()  # type: ignore[no-untyped-call]
    finally:
        rclpy.shutdown(context=context)
