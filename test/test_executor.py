"""The twin's executor (nodes/executor.py) with real rclpy and DDS in this process: a ready
subscription gives all it holds, in order, up to MAX_TAKE a wait; timers (wall and sim time),
guard conditions, services and QoS events run; the wait set follows entities made and destroyed."""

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

from ladle_twin_ros.nodes.common import STREAM_QOS
from ladle_twin_ros.nodes.executor import MAX_TAKE, DrainingExecutor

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


def test_timers_guards_services_and_events_run(nodes: tuple[Node, Node]) -> None:
    """What the twin's processes create besides subscriptions: a wall timer, a guard condition
    triggered from elsewhere (the PLC bridge's hand-off), a parameter service, a matched event."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.event_handler import QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks

    sender, receiver = nodes
    executor = DrainingExecutor(context=receiver.context)
    ticks: list[int] = []
    guarded: list[int] = []
    matched: list[int] = []
    receiver.declare_parameter("answer", 42)
    receiver.create_timer(0.01, lambda: ticks.append(1))
    guard = receiver.create_guard_condition(lambda: guarded.append(1))

    def on_matched(info: QoSSubscriptionMatchedInfo) -> None:
        matched.append(info.current_count)
    receiver.create_subscription(UInt32, "m", lambda _m: None, STREAM_QOS,
                                 event_callbacks=SubscriptionEventCallbacks(matched=on_matched))
    executor.add_node(receiver)
    pub = sender.create_publisher(UInt32, "m", STREAM_QOS)
    client = sender.create_client(GetParameters, "/drain_receiver/get_parameters")
    client_side = SingleThreadedExecutor(context=sender.context)
    client_side.add_node(sender)
    guard.trigger()
    end = time.monotonic() + 30.0
    future = None
    while not (ticks and guarded and matched and future is not None and future.done()):
        assert time.monotonic() < end, (ticks, guarded, matched, future)
        if future is None and client.service_is_ready():
            future = client.call_async(GetParameters.Request(names=["answer"]))
        executor.spin_once(timeout_sec=0.01)
        client_side.spin_once(timeout_sec=0.0)
    assert future is not None and future.result() is not None
    assert future.result().values[0].integer_value == 42
    assert guarded == [1] and matched == [1] and pub.get_subscription_count() == 1
    client_side.shutdown()
    executor.shutdown()


def test_the_wait_set_follows_entities_made_and_destroyed(nodes: tuple[Node, Node]) -> None:
    sender, receiver = nodes
    executor = DrainingExecutor(context=receiver.context)
    got = _send(sender, receiver, executor, {"a": 3, "b": 0})
    while len(got["a"]) < 3:
        executor.spin_once(timeout_sec=1.0)
    late: list[int] = []

    def on_late(msg: UInt32) -> None:
        late.append(msg.data)
    sub = receiver.create_subscription(UInt32, "c", on_late, STREAM_QOS)
    pub = sender.create_publisher(UInt32, "c", STREAM_QOS)
    end = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < end
        executor.spin_once(timeout_sec=0.05)
    pub.publish(UInt32(data=7))
    while not late:
        assert time.monotonic() < end
        executor.spin_once(timeout_sec=0.05)
    assert late == [7]
    receiver.destroy_subscription(sub)
    pub.publish(UInt32(data=8))
    executor.spin_once(timeout_sec=0.0)  # the wake-up the destroy sent
    started = time.monotonic()
    executor.spin_once(timeout_sec=0.2)  # the destroyed reader is out of the wait: a timeout
    assert late == [7] and time.monotonic() - started >= 0.15
    executor.shutdown()


def test_a_node_with_a_client_is_refused(nodes: tuple[Node, Node]) -> None:
    from rcl_interfaces.srv import GetParameters

    _, receiver = nodes
    receiver.create_client(GetParameters, "somewhere")
    executor = DrainingExecutor(context=receiver.context)
    executor.add_node(receiver)
    with pytest.raises(NotImplementedError, match="no clients"):
        executor.spin_once(timeout_sec=0.0)
    executor.shutdown()
