"""The nodes' executor (nodes/common.py DrainingExecutor) with real rclpy and DDS in this process:
a ready subscription gives all it holds, in order, up to MAX_TAKE a wait."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import UInt32

from ladle_twin_ros.nodes.common import MAX_TAKE, STREAM_QOS, DrainingExecutor

DEADLINE = Duration(seconds=30)


@pytest.fixture
def nodes() -> Iterator[tuple[Node, Node]]:
    context = Context()
    rclpy.init(context=context)
    sender, receiver = Node("drain_sender", context=context), Node("drain_receiver", context=context)
    try:
        yield sender, receiver
    finally:
        sender.destroy_node()
        receiver.destroy_node()
        rclpy.shutdown(context=context)


def _send(sender: Node, receiver: Node, executor: Any, counts: dict[str, int]) -> dict[str, list[Any]]:
    """Publish ``counts[topic]`` numbered messages on each topic, each acknowledged by the reader
    (so all are waiting in its history before the first spin)."""
    got: dict[str, list[Any]] = {topic: [] for topic in counts}

    def with_info(msg: UInt32, info: Any) -> None:
        got["b"].append((msg, info))
    # rclpy's annotation knows only callbacks of the message alone; it calls either kind
    receiver.create_subscription(UInt32, "a", got["a"].append, STREAM_QOS)
    receiver.create_subscription(UInt32, "b", with_info, STREAM_QOS)  # type: ignore[arg-type]
    pubs = {topic: sender.create_publisher(UInt32, topic, STREAM_QOS) for topic in counts}
    executor.add_node(receiver)
    for topic, pub in pubs.items():
        end = time.monotonic() + DEADLINE.nanoseconds * 1e-9
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < end, f"no reader of {topic} matched"
            executor.spin_once(timeout_sec=0.05)
        for k in range(counts[topic]):
            pub.publish(UInt32(data=k))
        assert pub.wait_for_all_acked(DEADLINE), topic
    return got


def test_a_ready_subscription_gives_every_message_it_holds_in_order(nodes: tuple[Node, Node]) -> None:
    sender, receiver = nodes
    executor = DrainingExecutor(context=receiver.context)
    got = _send(sender, receiver, executor, {"a": 50, "b": 50})
    spins = 0
    while len(got["a"]) + len(got["b"]) < 100:
        executor.spin_once(timeout_sec=1.0)
        spins += 1
        assert spins <= 10, {t: len(v) for t, v in got.items()}
    assert [m.data for m in got["a"]] == list(range(50))
    assert [m.data for m, _ in got["b"]] == list(range(50))
    stamps = [info["source_timestamp"] for _, info in got["b"]]
    assert stamps == sorted(stamps) and stamps[0] > 0
    executor.shutdown()


def test_no_more_than_max_take_a_wait(nodes: tuple[Node, Node]) -> None:
    sender, receiver = nodes
    executor = DrainingExecutor(context=receiver.context)
    got = _send(sender, receiver, executor, {"a": MAX_TAKE + 5, "b": 0})
    executor.spin_once(timeout_sec=1.0)
    assert len(got["a"]) == MAX_TAKE
    executor.spin_once(timeout_sec=1.0)
    assert [m.data for m in got["a"]] == list(range(MAX_TAKE + 5))
    executor.shutdown()


def test_rclpys_own_executor_takes_one_a_wait(nodes: tuple[Node, Node]) -> None:
    """What the draining executor saves: rclpy's takes one message per wait."""
    sender, receiver = nodes
    executor = SingleThreadedExecutor(context=receiver.context)
    got = _send(sender, receiver, executor, {"a": 5, "b": 0})
    for k in range(1, 6):
        executor.spin_once(timeout_sec=1.0)
        assert len(got["a"]) == k
    executor.shutdown()
