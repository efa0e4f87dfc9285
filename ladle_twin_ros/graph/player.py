"""The bag player of a live replay: publishes the bag's inputs and ``/clock``, and listens to the
twin's outputs (recording them to a new bag when asked, under their resolved names, as
``ros2 bag record`` does)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ladle_twin_msgs.msg import ChargeSummary, FlowEstimate, PourState, WeightComparison
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from ladle_twin_ros.core.ladles import UNKNOWN_LADLE
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.graph.reports import NodeReports
from ladle_twin_ros.io.bag import BagMessage, BagWriter
from ladle_twin_ros.io.charge import input_values, ladle_identity, message_stamp
from ladle_twin_ros.io.stamps import cdr_header_stamp, stamp_seconds
from ladle_twin_ros.nodes.common import (
    LATEST_QOS,
    LEVEL_NAMES,
    MESSAGE_CLASSES,
    SHIFT_QOS,
    STREAM_QOS,
    TWIN_QOS,
    WRITER_QOS,
    status_level,
    to_stamp,
)
from ladle_twin_ros.nodes.executor import DrainingExecutor
from ladle_twin_ros.topics import (
    CHARGES_TOPIC,
    CLOCK_TOPIC,
    COMPARISON_TOPIC,
    DIAGNOSTICS_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    INPUT_FIELDS,
    INPUT_TOPICS,
    JOINT_STATES_TOPIC,
    LADLE_ID_TOPIC,
    MESSAGE_TYPES,
    NUMERIC_FIELDS,
    OUTPUT_TOPICS,
    POUR_TOPIC,
)

PLAYER_NODE = "ladle_twin_player"
# what the lockstep waits for; the other outputs (but diagnostics) only when recording
SYNC_TOPICS = (JOINT_STATES_TOPIC, POUR_TOPIC, COMPARISON_TOPIC)


def to_rclpy(topic: str, item: BagMessage) -> Any:
    """Copy a bag message on the contract's ``topic`` (any definition with the contract's
    fields) into the rclpy type."""
    msg = MESSAGE_CLASSES[topic]()
    src = item.message
    if topic == LADLE_ID_TOPIC:
        try:
            identity = ladle_identity(item)
        except InputError:  # ids that cannot be one (counted by the bag's reading): it says nothing
            identity = UNKNOWN_LADLE
        msg.ladle_id, msg.heat_id = identity.ladle_id, identity.heat_id
    else:
        for name, value in zip(NUMERIC_FIELDS[topic], input_values(topic, item), strict=True):
            setattr(msg, name, value)
    if "source" in INPUT_FIELDS.get(topic, ()):
        msg.source = str(src.source)
    to_stamp(message_stamp(item), msg.header.stamp)
    header = getattr(src, "header", None)
    msg.header.frame_id = header.frame_id if header is not None else ""
    return msg


class BagPlayer(Node):
    def __init__(self, record: Path | None, namespace: str = "") -> None:
        super().__init__(PLAYER_NODE, namespace=namespace or "/")
        self.clock_now = -math.inf  # the last tick sent
        self.writer = BagWriter(record) if record is not None else None
        self.latest: dict[str, float] = {}  # the newest stamp heard on each output
        self.counts: dict[str, int] = {}
        self.last_comparison: WeightComparison | None = None
        self.comparisons: dict[int, WeightComparison] = {}  # the last of each charge
        self.pours: dict[int, PourState] = {}
        self.summaries: dict[int, ChargeSummary] = {}
        self.estimates: dict[int, list[FlowEstimate]] = {}
        self.reports = NodeReports()
        self.sent: dict[str, int] = {}  # input samples this player published, by topic
        self.readers: dict[str, Any] = {}  # this player's subscriptions to the twin's outputs
        # One executor for the whole replay: rclpy.spin_once(node) adds and removes the node
        # from the global executor on every call, which costs more than most callbacks here.
        self.spinner = DrainingExecutor()
        self.spinner.add_node(self)
        for topic in OUTPUT_TOPICS:
            typ, typename = MESSAGE_CLASSES[topic], MESSAGE_TYPES[topic]
            if self.writer is not None or topic in (*SYNC_TOPICS, DIAGNOSTICS_TOPIC, CHARGES_TOPIC,
                                                    FLOW_ESTIMATE_TOPIC):
                # Diagnostics are volatile (a transient-local reader would not match them). Not
                # recording, the lockstep only needs the newest stamp of each output.
                qos = (STREAM_QOS if topic == DIAGNOSTICS_TOPIC else SHIFT_QOS if topic == CHARGES_TOPIC
                       else TWIN_QOS if self.writer is not None else LATEST_QOS)
                recorder = self._recorder(topic, typ, typename)
                self.readers[topic] = self.create_subscription(typ, topic, recorder, qos, raw=True)
        # The writers after the readers: a node says on /diagnostics when its readers matched
        # these writers, and the replay sends nothing before it has heard so from every node.
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, WRITER_QOS[CLOCK_TOPIC])
        self.pubs = {topic: self.create_publisher(MESSAGE_CLASSES[topic], topic, WRITER_QOS[topic])
                     for topic in (*INPUT_TOPICS, LADLE_ID_TOPIC)}

    def _recorder(self, topic: str, typ: type, typename: str) -> Any:
        # recorded under the resolved name, as ros2 bag record stores it (/crane2/twin/pour)
        resolved, writer = self.resolve_topic_name(topic), self.writer

        def callback(raw: bytes) -> None:
            t = cdr_header_stamp(raw)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            if topic != DIAGNOSTICS_TOPIC:
                self.latest[topic] = max(self.latest.get(topic, -math.inf), t)
            if topic == COMPARISON_TOPIC:
                self.last_comparison = deserialize_message(raw, typ)
                self.comparisons[self.last_comparison.charge_id] = self.last_comparison
            elif topic in (POUR_TOPIC, CHARGES_TOPIC):
                msg = deserialize_message(raw, typ)
                (self.pours if topic == POUR_TOPIC else self.summaries)[msg.charge_id] = msg
            elif topic == FLOW_ESTIMATE_TOPIC:
                msg = deserialize_message(raw, typ)
                self.estimates.setdefault(msg.charge_id, []).append(msg)
            elif topic == DIAGNOSTICS_TOPIC:
                self._heard_diagnostics(deserialize_message(raw, typ))
            if writer is not None:
                # log time = the message's stamp (sim time); never before the epoch
                writer.write_raw(resolved, typename, max(0, round(t * 1e9)), raw)
        return callback

    def _heard_diagnostics(self, array: Any) -> None:
        stamp, wall = stamp_seconds(array.header.stamp), time.monotonic()
        for status in array.status:
            level = status_level(status)
            self.reports.add(status.name, LEVEL_NAMES.get(level, str(level)), status.message,
                             {kv.key: kv.value for kv in status.values}, stamp, wall)

    def publish_input(self, topic: str, msg: Any) -> None:
        self.pubs[topic].publish(msg)
        self.sent[topic] = self.sent.get(topic, 0) + 1

    def publish_clock(self, t: float) -> None:
        """A /clock tick at ``t``, never before the last one (a guard: the pacing mixes the wall
        clock with the bag's log times, and the nodes count a clock going back as the sign of
        another player)."""
        self.clock_now = max(t, self.clock_now)
        msg = Clock()
        to_stamp(self.clock_now, msg.clock)
        self.clock_pub.publish(msg)

    def spin_once(self, timeout: float) -> None:
        self.spinner.spin_once(timeout_sec=timeout)

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``done()`` (True) or ``timeout`` s of wall time (False)."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                return False
            self.spin_once(0.01)
        return True

    def close(self) -> None:
        self.spinner.remove_node(self)
        self.spinner.shutdown()
        if self.writer is not None:
            self.writer.close()
