"""Live replay of a charge bag through the DDS node graph, with /clock and recording.

The player publishes the bag's input topics (decoded with the bag's own
definitions) and ``/clock``; the four node processes run with ``use_sim_time``.
``fast`` advances the clock in ``SLICE`` steps and waits, after each, until the
graph has caught up (crane joint states, the flow's output for every tilt sample
sent, the comparator's output for every load cell the twin covers), so nothing
is dropped however fast the machine is. Otherwise the bag is played at
``rate`` times real time. The twin's outputs are recorded to a new bag.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ladle_twin_msgs.msg import ChargeSummary, FlowEstimate, PourState, WeightComparison
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from ladle_twin_ros.core.charges import ChargeSpan
from ladle_twin_ros.core.shift import SUMMARY_HOLD
from ladle_twin_ros.io.bag import BagError, BagMessage, BagWriter, cdr_header_stamp, stamp_seconds
from ladle_twin_ros.io.charge import input_values, message_stamp
from ladle_twin_ros.launcher import GraphError
from ladle_twin_ros.nodes.common import (
    LATEST_QOS,
    LEVEL_NAMES,
    MESSAGE_CLASSES,
    SHIFT_QOS,
    STREAM_QOS,
    TWIN_QOS,
    status_level,
    to_stamp,
)
from ladle_twin_ros.params import TwinParams
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    CHARGES_TOPIC,
    CLOCK_TOPIC,
    COMPARISON_TOPIC,
    DIAGNOSTICS_TOPIC,
    ESTIMATOR_NODE,
    FLOW_ESTIMATE_TOPIC,
    HOIST_TOPIC,
    INPUT_FIELDS,
    INPUT_TOPICS,
    JOINT_STATES_TOPIC,
    MESSAGE_TYPES,
    OUTPUT_TOPICS,
    POUR_TOPIC,
    TWIN_NODES,
    diagnostics_name,
)

Poll = Callable[[], bool]  # the launcher's check: True when a node died (the player waits for it)
Progress = Callable[[float], None]  # told the bag time played, every 1 s of it
SLICE = 1.0  # s of bag time per fast-mode clock step
ALONE_CHECK_PERIOD = 0.1  # s of wall time between checks that no other graph shares the topics
SYNC_TIMEOUT = 30.0  # s of wall time to wait for the graph per slice before going on (counted)
MAX_SYNC_TIMEOUTS = 3  # then play on without waiting (a node lost its state), and say so
END_SLICES = 2  # clock steps played past the bag's last message
DIAGNOSTICS_WAIT = 2.0  # s of wall time for the nodes' last /diagnostics (sent once a second)
# /clock readers of the replayed graph: the nodes' sim-time sources and the crane's tick
CLOCK_READERS = len(TWIN_NODES) + 1
# the crane model's counts of commands it got after stepping past their stamp, and of clock
# jumps it skipped: a graph that did not keep up with the clock
LATENESS = ("rejected.late_command", "rejected.clock_jump")
# what the lockstep waits for; the other outputs (but diagnostics) only when recording
SYNC_TOPICS = (JOINT_STATES_TOPIC, POUR_TOPIC, COMPARISON_TOPIC)


@dataclass(frozen=True)
class _Timing:
    """What the lockstep waits for, from the nodes' own parameters."""

    joint_state_period: float  # s between the crane's joint states
    crane_trail: float  # s the crane model trails the clock: its command latency + one joint-state period
    flow_publish_period: float  # s of pour between the flow's outputs (hoist mode)
    weigh_window: float  # s of load cells the flow weighs the charge over before its first output
    mode: str

    @classmethod
    def of(cls, params: TwinParams) -> _Timing:
        crane, flow = params.crane_model_node, params.flow_node
        return cls(crane.publish_period, crane.command_latency + crane.publish_period, flow.publish_period,
                   flow.weigh_window, flow.mode)


def to_rclpy(topic: str, item: BagMessage) -> Any:
    """Copy a bag message on the contract's ``topic`` (any definition with the contract's
    fields) into the rclpy type."""
    msg = MESSAGE_CLASSES[topic]()
    src = item.message
    numeric = [name for name in INPUT_FIELDS[topic] if name != "source"]
    for name, value in zip(numeric, input_values(topic, item), strict=True):
        setattr(msg, name, value)
    if "source" in INPUT_FIELDS[topic]:
        msg.source = str(src.source)
    to_stamp(message_stamp(item), msg.header.stamp)
    header = getattr(src, "header", None)
    msg.header.frame_id = header.frame_id if header is not None else ""
    return msg


@dataclass
class ReplayResult:
    outputs: dict[str, int] = field(default_factory=dict)
    last_comparison: WeightComparison | None = None
    comparisons: dict[int, WeightComparison] = field(default_factory=dict)  # the last of each charge
    pours: dict[int, PourState] = field(default_factory=dict)  # the last of each charge
    summaries: dict[int, ChargeSummary] = field(default_factory=dict)  # twin/charges, by charge
    estimates: dict[int, list[FlowEstimate]] = field(default_factory=dict)  # twin/flow_estimate, by charge
    sync_timeouts: int = 0
    # what the crane model reported on /diagnostics when it could not keep up with the clock
    lateness: dict[str, int] = field(default_factory=dict)
    node_status: dict[str, str] = field(default_factory=dict)  # each node's last /diagnostics
    wall_time: float = 0.0
    sim_time: float = 0.0


class BagPlayer(Node):
    def __init__(self, record: Path | None, namespace: str = "") -> None:
        super().__init__("ladle_twin_player", namespace=namespace or "/")
        clock_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, clock_qos)
        self.clock_now = -math.inf  # the last tick sent
        self.pubs = {topic: self.create_publisher(MESSAGE_CLASSES[topic], topic, STREAM_QOS)
                     for topic in INPUT_TOPICS}
        self.writer = BagWriter(record) if record is not None else None
        self.latest: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.last_comparison: WeightComparison | None = None
        self.comparisons: dict[int, WeightComparison] = {}
        self.pours: dict[int, PourState] = {}
        self.summaries: dict[int, ChargeSummary] = {}
        self.estimates: dict[int, list[FlowEstimate]] = {}
        self.lateness: dict[str, int] = {}
        self.node_status: dict[str, str] = {}  # each node's last /diagnostics: "LEVEL: message"
        # each node's input samples heard, by input topic, and the (sim) stamp of that report
        self.heard: dict[str, tuple[float, dict[str, int]]] = {}
        self.sent: dict[str, int] = {}  # input samples this player published, by topic
        self.clock_back: dict[str, int] = {}  # the most times a node's clock went back (another player)
        self.heard_most: dict[str, dict[str, int]] = {}  # the most input samples a node reported
        # (wall time heard, writers each of its input readers matched) of each node's last report
        self.matched: dict[str, tuple[float, list[int]]] = {}
        self.readers: dict[str, Any] = {}  # this player's subscriptions to the twin's outputs
        # One executor for the whole replay: rclpy.spin_once(node) adds and removes the node
        # from the global executor on every call, which costs more than most callbacks here.
        self.spinner = SingleThreadedExecutor()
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
                array = deserialize_message(raw, typ)
                for status in array.status:
                    level = LEVEL_NAMES.get(status_level(status), str(status_level(status)))
                    self.node_status[status.name] = f"{level}: {status.message}"
                    heard = {kv.key.removeprefix("received."): int(kv.value) for kv in status.values
                             if kv.key.startswith("received.")}
                    self.heard[status.name] = (stamp_seconds(array.header.stamp), heard)
                    # The most any report of that name said: another graph's node of the same
                    # name reports too, and its reports must not hide this graph's evidence.
                    most = self.heard_most.setdefault(status.name, {})
                    for heard_topic, count in heard.items():
                        most[heard_topic] = max(most.get(heard_topic, 0), count)
                    back = int(next((kv.value for kv in status.values if kv.key == "clock_back"), 0))
                    self.clock_back[status.name] = max(self.clock_back.get(status.name, 0), back)
                    self.matched[status.name] = (time.monotonic(), [int(kv.value) for kv in status.values
                                                                    if kv.key.startswith("matched.")])
                    for kv in status.values:
                        if kv.key in LATENESS:
                            key = f"{status.name}:{kv.key}"
                            self.lateness[key] = max(self.lateness.get(key, 0), int(kv.value))
            if writer is not None:
                # log time = the message's stamp (sim time); never before the epoch
                writer.write_raw(resolved, typename, max(0, round(t * 1e9)), raw)
        return callback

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

    def close(self) -> None:
        self.spinner.remove_node(self)
        self.spinner.shutdown()
        if self.writer is not None:
            self.writer.close()


class _Graph:
    """The replayed graph as the player sees it: the launcher's poll, a wait for a restarted node
    to rejoin before the clock goes on (a node still starting would miss ticks and inputs), and
    a check that no other graph shares the replay's topics. ``poll`` returns True when a node
    died (the launcher restarts it after a back-off)."""

    def __init__(self, node: BagPlayer, poll: Poll | None, timeout: float, readers: dict[str, int]) -> None:
        self.node, self._poll, self.timeout = node, poll, timeout
        self._known: set[tuple[str, str, bytes]] | None = None  # _readers_now() when a node died
        self.died = False
        # what this replay's own graph has: one writer of /clock and each input (the player),
        # ``readers`` readers of each input, one writer of each twin output
        self._player_topics = [CLOCK_TOPIC, *(node.resolve_topic_name(t) for t in INPUT_TOPICS)]
        self._readers = {node.resolve_topic_name(t): n for t, n in readers.items()}
        self._outputs = [node.resolve_topic_name(t) for t in SYNC_TOPICS]
        self._next_check = 0.0

    def check_alone(self, strict: bool = False, now: bool = False) -> None:
        """Raise GraphError when another graph publishes on the replay's topics (a second
        replay, ros2 bag play, a live twin), or the nodes' reports show one did: its messages
        would mix into this result. Strict
        (before the first slice) also counts readers of the inputs and writers of the outputs;
        once a node has restarted, its old endpoints linger until their lease runs out."""
        wall = time.monotonic()
        if not (strict or now) and wall < self._next_check:
            return
        self._next_check = wall + ALONE_CHECK_PERIOD
        counts = {t: self.node.count_publishers(t) for t in self._player_topics}
        if strict or not self.died:
            counts.update({t: self.node.count_publishers(t) for t in self._outputs})
        foreign = [f"{n} writers on {t}" for t, n in counts.items() if n > 1]
        if strict:
            readers = {t: self.node.count_subscribers(t) for t in self._readers}
            foreign += [f"{readers[t]} readers on {t} (this graph has {n})"
                        for t, n in self._readers.items() if readers[t] > n]
        if foreign:
            domain = self.node.context.get_domain_id()
            raise GraphError(f"another graph shares this replay's topics in ROS domain {domain} "
                              f"({'; '.join(foreign)}): its messages would mix into the result. "
                              "Stop it, or replay in a domain of its own (the default; --domain-id N)")
        _refuse_mixed(self.node)

    def _readers_now(self) -> set[tuple[str, str, bytes]]:
        """(topic, node name, endpoint id) of the readers of /clock and the inputs: by endpoint
        id, since a killed node's readers stay in the graph until their lease runs out."""
        return {(topic, info.node_name, bytes(info.endpoint_gid)) for topic in self._player_topics
                for info in self.node.get_subscriptions_info_by_topic(topic)}

    def _rejoined(self, known: set[tuple[str, str, bytes]], since: float) -> bool:
        """A restarted node (a new /clock reader) reads again every input its old process read,
        and says so (its /diagnostics, sent after ``since``, has each input reader matched to
        a writer): the inputs are volatile, so one sent before its reader matched would be lost,
        and this player's writers can see a new reader before that reader sees them."""
        new = self._readers_now() - known
        names = {name for topic, name, _ in new if topic == CLOCK_TOPIC}
        readers = bool(names) and all(any(t == topic and n == name for t, n, _ in new)
                                      for topic, name, _ in known if name in names)
        reports = [self.node.matched.get(diagnostics_name(name), (-math.inf, [])) for name in names]
        return readers and all(heard > since and min(counts, default=1) >= 1 for heard, counts in reports)

    def poll(self) -> None:
        if self._poll is not None and self._poll():
            self.died = True
            if self._known is None:
                self._known = self._readers_now()
        self.check_alone()

    @property
    def node_down(self) -> bool:
        """A node died and has not rejoined yet: nothing it would answer is worth waiting for."""
        return self._known is not None

    def rejoin(self) -> bool:
        """Wait for a restarted node to rejoin; True if one had died."""
        known = self._known
        if known is None:
            return False
        self._known = None
        since = time.monotonic()

        def back() -> bool:
            if self._poll is not None:
                self._poll()  # spawns the pending restart
            return self._rejoined(known, since)

        if not _spin_until(self.node, back, self.timeout):
            self.node.get_logger().warning(f"a restarted node did not rejoin within {self.timeout:.0f} s")
        return True


def _check_inputs_own(node: BagPlayer, end: float) -> None:
    """Raise GraphError when another graph's player reached this replay's nodes (e.g. before
    either saw the other: it fed this graph's nodes while they started, then quit). Waits for
    each node's report stamped at the replay's end (diagnostics come once a second)."""
    names = [diagnostics_name(n) for n in TWIN_NODES]

    def reported() -> bool:
        return all(node.heard.get(n, (-math.inf, {}))[0] >= end - 1e-6 for n in names)

    _spin_until(node, reported, 2 * DIAGNOSTICS_WAIT)
    _refuse_mixed(node)


def _refuse_mixed(node: BagPlayer) -> None:
    """Raise GraphError when the nodes' reports show what only another graph's player explains:
    more input samples heard than this player sent, or their clock going back (this player's
    /clock never does), so the result would mix the two."""
    foreign = [f"{name.rpartition('/')[2]} heard {count} on {topic} (sent {node.sent.get(topic, 0)})"
               for name, heard in node.heard_most.items() for topic, count in heard.items()
               if topic in INPUT_TOPICS and count > node.sent.get(topic, 0)]
    foreign += [f"the clock of {name.rpartition('/')[2]} went back {n} times"
                for name, n in node.clock_back.items() if n]
    if foreign:
        domain = node.context.get_domain_id()
        raise GraphError(f"another graph shares this replay's topics in ROS domain {domain}: this replay's "
                         f"nodes heard a player that is not this one ({'; '.join(foreign)}), so the result "
                         "would mix the two. Stop it, or replay in a domain of its own (the default; "
                         "--domain-id N)")


def _spin_until(node: BagPlayer, done: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not done():
        if time.monotonic() > end:
            return False
        node.spin_once(0.01)
    return True


def replay(inputs: list[tuple[str, BagMessage]], params: TwinParams, *, fast: bool, rate: float,
           record: Path | None, namespace: str = "", graph_ready_timeout: float = 90.0,
           poll: Poll | None = None, progress: Progress | None = None,
           charges: list[ChargeSpan] | None = None, estimator: bool = False) -> ReplayResult:
    """Play a bag's ``inputs`` (:func:`ladle_twin_ros.io.charge.read_inputs`) into a running graph
    (started by the caller with ``params``). ``poll`` is called often (the launcher's restart
    check). ``charges``: the bag's charges (default: one, from its first sample). ``estimator``:
    estimator_node runs too (it reads the load cells and the tilt; its outputs are waited for at
    the end)."""
    timing = _Timing.of(params)
    mode = timing.mode
    if not inputs:
        raise BagError("no input messages to replay")
    # Played in the bag's (log time) order, the clock following the log time as ros2 bag play
    # does; header stamps are passed on untouched, so stamps out of order reach the nodes as such.
    msgs = [(item.stamp_ns * 1e-9, topic, to_rclpy(topic, item)) for topic, item in inputs]
    node = BagPlayer(record, namespace)
    # readers of each input in the graph: the crane; the crane, the flow and the comparator; the flow
    needed = {HOIST_TOPIC: 1, CELLS_TOPIC: 3 + estimator,
              ANGLE_TOPIC: (1 if mode == "angle" else 0) + estimator}
    graph = _Graph(node, poll, graph_ready_timeout, needed)
    result = ReplayResult()
    t_first, t_last = msgs[0][0], msgs[-1][0]
    try:
        def ready() -> bool:
            # The player's writers count the readers they have matched: a tick or an input sent
            # before that is lost, and the lockstep would wait for its answer. Its readers of the
            # twin's outputs count the writers they matched: those are transient-local, so what
            # a matched writer sent before is not lost.
            graph.poll()
            subs = all(node.pubs[t].get_subscription_count() >= n for t, n in needed.items())
            ticks = node.clock_pub.get_subscription_count() >= CLOCK_READERS
            outs = all(sub.get_publisher_count() >= 1 for t, sub in node.readers.items()
                       if t != DIAGNOSTICS_TOPIC and (estimator or t != FLOW_ESTIMATE_TOPIC))
            return subs and ticks and outs

        if not _spin_until(node, ready, graph_ready_timeout):
            raise GraphError(f"the node graph did not come up within {graph_ready_timeout:.0f} s")
        graph.check_alone(strict=True)
        # only now: a tick sent before that could reach another replay's nodes, and take their
        # clock back
        node.publish_clock(max(t_first - SLICE, 0.0))
        wall0 = time.monotonic()
        spans = charges or [ChargeSpan(-math.inf, t_first + timing.weigh_window)]
        if fast:
            _play_fast(node, msgs, timing, spans, result, graph, progress)
        else:
            _play_realtime(node, msgs, rate, t_first, graph, progress)
            # let the last outputs arrive
            node.publish_clock(t_last + END_SLICES * SLICE)
            _spin_until(node, lambda: node.latest.get(JOINT_STATES_TOPIC, -math.inf) >= t_last - 0.05, 10.0)
            _spin_until(node, lambda: False, 0.5)
        # the summaries of the charges that ended (set down) with time to spare in the bag
        ended = sum(span.end + SUMMARY_HOLD <= t_last for span in spans)
        _spin_until(node, lambda: len(node.summaries) >= ended, SYNC_TIMEOUT)
        # a graph that appeared near the end would have mixed into the last outputs
        graph.check_alone(strict=not graph.died, now=True)
        _check_inputs_own(node, t_last + END_SLICES * SLICE if fast else t_last)
        if estimator:  # it answers no lockstep: wait until it has taken every load cell sample
            name = diagnostics_name(ESTIMATOR_NODE)
            _spin_until(node, lambda: node.heard.get(name, (0.0, {}))[1].get(CELLS_TOPIC, 0)
                        >= node.sent.get(CELLS_TOPIC, 0), SYNC_TIMEOUT)
            _spin_until(node, lambda: False, 0.3)  # its last estimates on their way
        result.wall_time = time.monotonic() - wall0
        result.sim_time = t_last - t_first
    finally:
        result.outputs = dict(node.counts)
        result.lateness = dict(node.lateness)
        result.node_status = dict(node.node_status)
        result.last_comparison = node.last_comparison
        result.comparisons = dict(node.comparisons)
        result.pours = dict(node.pours)
        result.summaries = dict(node.summaries)
        result.estimates = dict(node.estimates)
        node.close()
        node.destroy_node()
    return result


def _play_fast(node: BagPlayer, msgs: list[tuple[float, str, Any]], timing: _Timing, spans: list[ChargeSpan],
               result: ReplayResult, graph: _Graph, progress: Progress | None) -> None:
    k = 0
    t_first = msgs[0][0]
    clock = t_first
    last_command = command_synced = cells_heard = -math.inf
    angles = [-math.inf]  # the tilt samples the flow will answer, newest last
    cells: list[float] = []
    # after the last message, END_SLICES more so the graph answers it too
    while k < len(msgs) or clock < msgs[-1][0] + END_SLICES * SLICE - 1e-9:
        if graph.rejoin():
            # Inputs sent between the node's death and the player noticing it are lost to it (they
            # are volatile): its answer to them is not waited for, only to what is sent from here.
            angles = [-math.inf]
            cells.clear()
        clock += SLICE
        while k < len(msgs) and msgs[k][0] <= clock + 1e-9:
            _, topic, msg = msgs[k]
            node.publish_input(topic, msg)
            t = stamp_seconds(msg.header.stamp)
            # What the graph will answer to: samples the nodes drop (non-finite, stamps going
            # backwards) produce no output to wait for.
            # Between charges the flow answers no tilt and the comparator no load cell; while a
            # charge is being weighed its tilts are answered with the first one after.
            if (topic == ANGLE_TOPIC and math.isfinite(msg.angle) and t > angles[-1]
                    and any(span.answers(t) for span in spans)):
                angles = [angles[-1], t]
            elif topic == CELLS_TOPIC and math.isfinite(msg.main_hoist_kg + msg.aux_hoist_kg):
                cells_heard = max(cells_heard, t)
                if (not cells or t >= cells[-1]) and any(span.holds(t) for span in spans):
                    cells.append(t)
            elif topic == HOIST_TOPIC and t > last_command and all(
                    math.isfinite(getattr(msg, f)) for f in INPUT_FIELDS[HOIST_TOPIC]):
                last_command = t
            k += 1
        # The crane steps to each command's stamp when it gets it: wait for that before the
        # clock tick, so no tick can overtake a command in flight (DDS orders per topic only).
        if last_command > command_synced:
            def commands_in(stamp: float = last_command) -> bool:
                graph.poll()
                stepped = node.latest.get(JOINT_STATES_TOPIC, -math.inf)
                return graph.node_down or stepped >= stamp - timing.joint_state_period - 1e-6

            if not _spin_until(node, commands_in, SYNC_TIMEOUT):
                _refuse_mixed(node)  # a graph that stalls may be one another player reached
                result.sync_timeouts += 1
                node.get_logger().warning(
                    f"the crane model did not step to the command stamped {last_command:.2f} s within "
                    f"{SYNC_TIMEOUT:.0f} s (latest joint state {node.latest.get('twin/joint_states')})")
            command_synced = last_command
        node.publish_clock(clock)
        if progress is not None:
            progress(clock - t_first)
        # hoist mode: the flow answers the crane's joint states once a charge is weighed, until
        # its set-down (the slice that brings the set-down's fall ends that)
        weighing_over = any(span.answers_from < clock - SLICE
                            and (timing.mode == "angle" or clock < span.answered_until) for span in spans)
        # hoist mode: the flow has integrated up to the newest joint state (>= clock - crane
        # trail) and published at most one publish period before that
        # angle mode: the flow integrates a tilt once the load cells reached its stamp (the
        # newest one waits for them)
        last_angle = angles[-1] if angles[-1] <= cells_heard else angles[0]
        target = (last_angle if timing.mode == "angle"
                  else clock - timing.crane_trail - timing.flow_publish_period)

        def caught_up(clock: float = clock, weighing_over: bool = weighing_over,
                      target: float = target) -> bool:
            graph.poll()
            if graph.node_down:
                return True  # rejoin() waits for it before the next slice
            return _caught_up(node.latest, clock - timing.crane_trail, weighing_over, target, cells)

        if result.sync_timeouts < MAX_SYNC_TIMEOUTS and not _spin_until(node, caught_up, SYNC_TIMEOUT):
            _refuse_mixed(node)
            result.sync_timeouts += 1
            seen = {k: round(v, 3) for k, v in node.latest.items()}
            node.get_logger().warning(
                f"graph did not catch up with t={clock:.1f} s within {SYNC_TIMEOUT:.0f} s "
                f"(latest output stamps {seen}, last tilt sample {last_angle:.2f} s)"
                + ("; no longer waiting for it" if result.sync_timeouts == MAX_SYNC_TIMEOUTS else ""))
        else:
            node.spin_once(0.0)


def _caught_up(latest: dict[str, float], crane_due: float, weighing_over: bool, target: float,
               cells: list[float]) -> bool:
    """The graph has answered everything up to the clock: the crane's joint states up to
    ``crane_due`` (the clock less the crane's trail), the flow's output for ``target`` (the last
    tilt sample, or the clock in hoist mode), and the comparator's output for every load cell
    sample the flow's output covers."""
    if latest.get(JOINT_STATES_TOPIC, -math.inf) < crane_due:
        return False
    if not weighing_over:
        return True
    pour = latest.get(POUR_TOPIC, -math.inf)
    if pour < target - 1e-6:
        return False
    covered = bisect.bisect_right(cells, pour)
    return covered == 0 or latest.get(COMPARISON_TOPIC, -math.inf) >= cells[covered - 1] - 1e-6


def _play_realtime(node: BagPlayer, msgs: list[tuple[float, str, Any]], rate: float, t_first: float,
                   graph: _Graph, progress: Progress | None = None) -> None:
    wall0 = time.monotonic()
    next_clock = 0.0
    told = 0.0  # bag time last told to ``progress``, every 1 s of it
    for t, topic, msg in msgs:
        if progress is not None and t - t_first >= told + 1.0:
            told += (t - t_first - told) // 1.0
            progress(told)
        due = wall0 + (t - t_first) / rate
        while time.monotonic() < due:
            now_sim = t_first + (time.monotonic() - wall0) * rate
            if now_sim >= next_clock:
                node.publish_clock(now_sim)
                next_clock = now_sim + 0.01 * rate
            node.spin_once(min(0.005, max(0.0, due - time.monotonic())))
            graph.poll()
        node.publish_clock(t)
        node.publish_input(topic, msg)
