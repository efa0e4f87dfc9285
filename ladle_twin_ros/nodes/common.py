"""What every twin node shares: plant loading, bad-sample accounting, /diagnostics, main()."""

from __future__ import annotations

import functools
import math
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, Generic, Protocol

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ladle_twin_msgs.msg import (
    ChargeSummary,
    FlowEstimate,
    HoistCommand,
    JointFriction,
    LadleAngle,
    LadleIdentity,
    LoadCells,
    PourState,
    PourTarget,
    WeightComparison,
)
from rclpy.clock import Clock, JumpThreshold, TimeJump
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSPublisherMatchedInfo,
    QoSSubscriptionMatchedInfo,
    SubscriptionEventCallbacks,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok as rclpy_ok
from rclpy.utilities import try_shutdown
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.comparison import weighed_hm_mass
from ladle_twin_ros.core.ladles import LadleIdentity as Identity
from ladle_twin_ros.core.plant import Plant, load_plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.checkpoint import Checkpoints
from ladle_twin_ros.io.stamps import split_stamp, stamp_seconds
from ladle_twin_ros.nodes import (
    CONFIG_ERROR_ENV,
    EXIT_CONFIG,
    LAUNCHER_PID_ENV,
    NodeConfigError,
    die_with,
    freeze_heap,
)
from ladle_twin_ros.nodes.executor import DrainingExecutor
from ladle_twin_ros.params import P, node_params
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    CHARGES_TOPIC,
    CLOCK_BACK_KEY,
    CLOCK_TOPIC,
    COMPARISON_TOPIC,
    DIAGNOSTICS_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    FRICTION_TOPIC,
    HOIST_TOPIC,
    INPUT_TOPICS,
    JOINT_STATES_TOPIC,
    LADLE_ID_TOPIC,
    MATCHED_KEY,
    POUR_TARGET_TOPIC,
    POUR_TOPIC,
    RECEIVED_KEY,
    REJECTED_KEY,
    ROBOT_DESCRIPTION_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    WRITERS_KEY,
    diagnostics_name,
)

# Reliable and deep: a fast replay must not drop samples between nodes.
STREAM_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# The twin's own outputs (twin/*): also transient-local. A reliable writer only sends to the
# readers it has matched, and matching can finish after a node already published (discovery
# once took 2.5 s here; a fast replay's first pour burst was lost to the comparator and the
# player that way, stalling the lockstep). With this QoS a reader that matches late, or a node
# restarted mid-run, first gets the writer's kept samples. Volatile readers still match.
TWIN_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
# twin/charges: the shift's summaries, kept for a reader that joins late (an HMI restarted
# mid-shift gets every finished charge); a day is 30-40 charges.
SHIFT_QOS = QoSProfile(depth=256, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /robot_description and /tf_static, as robot_state_publisher sends them: once, for every
# reader that ever joins (a viewer opened later).
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# For a subscriber of a twin output that only ever uses the newest sample.
LATEST_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

# crane/ladle_id: the last few identities kept for a reader that joins late (the twin started or
# restarted mid-charge learns the ladle on the hooks); its readers are transient-local too, as
# /tf_static's are (a volatile writer does not match them: docs/topics.md)
IDENTITY_QOS = QoSProfile(depth=16, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)

# /diagnostics, /tf and a player's /clock, as ROS 2 tools write them: reliable, volatile, a short history
STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# The QoS each topic is written with, written once: the nodes' writers take it (TwinNode.writer),
# and docs/topics.md's QoS table is made from it (test/test_docs.py)
WRITER_QOS: dict[str, QoSProfile] = {
    **{topic: STREAM_QOS for topic in (*INPUT_TOPICS, POUR_TARGET_TOPIC)},
    **{topic: TWIN_QOS for topic in (JOINT_STATES_TOPIC, FRICTION_TOPIC, POUR_TOPIC, COMPARISON_TOPIC,
                                     FLOW_ESTIMATE_TOPIC)},
    LADLE_ID_TOPIC: IDENTITY_QOS, CHARGES_TOPIC: SHIFT_QOS,
    DIAGNOSTICS_TOPIC: STATUS_QOS, TF_TOPIC: STATUS_QOS, CLOCK_TOPIC: STATUS_QOS,
    TF_STATIC_TOPIC: LATCHED_QOS, ROBOT_DESCRIPTION_TOPIC: LATCHED_QOS,
}

# the rclpy message class of each topic of the contract (ladle_twin_ros.topics.MESSAGE_TYPES)
MESSAGE_CLASSES: dict[str, type] = {
    HOIST_TOPIC: HoistCommand, CELLS_TOPIC: LoadCells, ANGLE_TOPIC: LadleAngle, LADLE_ID_TOPIC: LadleIdentity,
    JOINT_STATES_TOPIC: JointState, FRICTION_TOPIC: JointFriction, POUR_TOPIC: PourState,
    COMPARISON_TOPIC: WeightComparison, CHARGES_TOPIC: ChargeSummary, FLOW_ESTIMATE_TOPIC: FlowEstimate,
    POUR_TARGET_TOPIC: PourTarget, DIAGNOSTICS_TOPIC: DiagnosticArray,
}

# s of wall time between a node's saved states: a node restarted mid-pour goes on from the last
# (what it did after it, before its death, is done again from there)
CHECKPOINT_PERIOD = 0.2
STOP_POLL = 0.1  # s of wall time at most before a node takes a stop signal (SIGINT, SIGTERM)

# diagnostic_msgs levels as ints (the message holds them as one-byte ``bytes``).
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


def status_level(status: Any) -> int:
    """A DiagnosticStatus's level as an int (rclpy gives one-byte ``bytes``)."""
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def status_node(status: Any) -> str:
    """The node a DiagnosticStatus of the twin reports on (``ladle_twin/flow_node`` -> ``flow_node``)."""
    return str(status.name).rpartition("/")[2]


def to_stamp(seconds: float, msg_stamp: Any) -> Any:
    msg_stamp.sec, msg_stamp.nanosec = split_stamp(seconds)
    return msg_stamp


class CoreReports(Protocol):
    """A core object of rules (ChargeFlow, ShadowCrane) that collects what its node reports."""

    rejections: list[tuple[str, str]]  # (reason, detail) of each input it refused
    notes: list[str]  # lines for the info log


class TwinNode(Node, Generic[P]):
    """Base of the twin's nodes: typed parameters, counts and logs bad input once per kind,
    publishes health."""

    def __init__(self, name: str, params: type[P]) -> None:
        super().__init__(name)
        # the ROS parameters are the fields of the node's dataclass (ladle_twin_ros.params), with
        # its defaults, and their values pass its checks
        for f in fields(params):
            self.declare_parameter(f.name, f.default)
        values = {f.name: self.get_parameter(f.name).value for f in fields(params)}
        self.params: P = node_params(params, values, name)
        self.checkpoints = Checkpoints(Path(self.params.state_dir) if self.params.state_dir else None, name)
        self._next_checkpoint = 0.0
        self.rejected: Counter[str] = Counter()
        self.received: Counter[str] = Counter()  # input samples heard, by topic
        # the most writers each input reader matched at once: a replay's player is the only one,
        # so a second is another graph's (kept: one that came and went between two reports shows)
        self.writers_most: Counter[str] = Counter()
        # A replay's /clock never goes back; a second player's does (another graph in the
        # domain): counted for /diagnostics (``clock_back``), the replay refuses the result.
        self.clock_back = 0
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=False),
            post_callback=self._clock_went_back)
        self._last_reject = -math.inf
        self._inputs: dict[str, float | None] = {}
        self._last_stamp: dict[str, float] = {}
        # a new reader (a replay's player) hears at once how the node is, and which of its readers
        # matched: the player waits for that before it sends anything
        self._diag_pub = self.create_publisher(
            MESSAGE_CLASSES[DIAGNOSTICS_TOPIC], DIAGNOSTICS_TOPIC, WRITER_QOS[DIAGNOSTICS_TOPIC],
            event_callbacks=PublisherEventCallbacks(matched=self._diagnostics_reader_matched))
        # on the wall clock: a node says how it is while a replay's /clock waits (after a restart)
        self.create_timer(self.params.diagnostics_period, self._publish_diagnostics, clock=self.wall_clock)

    @functools.cached_property
    def wall_clock(self) -> Clock:
        """For timers that must run whatever /clock does (``use_sim_time``)."""
        return Clock(clock_type=ClockType.STEADY_TIME)

    @functools.cached_property
    def plant(self) -> Plant:
        """The plant, loaded on first use (the PLC bridge and Foxglove nodes never need it)."""
        return load_plant(Path(self.params.plant_file) if self.params.plant_file else None)

    def checkpoint_due(self, period: float = 1.0) -> bool:
        """True at most once per ``period`` s of wall time: when to save the node's state."""
        now = time.monotonic()
        if self.checkpoints.path is None or now < self._next_checkpoint:
            return False
        self._next_checkpoint = now + period
        return True

    def _clock_went_back(self, jump: TimeJump) -> None:
        self.clock_back += 1
        self.get_logger().warning(f"the clock went back {-jump.delta.nanoseconds * 1e-9:.9f} s to "
                                  f"{self.get_clock().now().nanoseconds * 1e-9:.6f} s (#{self.clock_back})")

    def create_subscription(self, msg_type: Any, topic: str, callback: Any, qos_profile: Any,
                            **kwargs: Any) -> Any:
        """rclpy's, and on an input topic or /clock the writers its reader matches are counted
        (also the sim-time source's /clock reader, which rclpy creates through this)."""
        if (topic in INPUT_TOPICS or topic == CLOCK_TOPIC) and "event_callbacks" not in kwargs:
            kwargs["event_callbacks"] = SubscriptionEventCallbacks(
                matched=functools.partial(self._writers_matched, topic))
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)

    def writer(self, topic: str, msg_type: type | None = None) -> Any:
        """A publisher of ``topic`` with the contract's type and QoS (:data:`WRITER_QOS`)."""
        return self.create_publisher(msg_type or MESSAGE_CLASSES[topic], topic, WRITER_QOS[topic])

    def _writers_matched(self, topic: str, info: QoSSubscriptionMatchedInfo) -> None:
        if topic in INPUT_TOPICS:
            self.writers_most[topic] = max(self.writers_most[topic], info.current_count)
        if info.current_count_change > 0:
            # at once, not at the next period: a replay's player sends nothing before it hears
            # that every reader of its inputs matched it
            self._publish_diagnostics()

    def _diagnostics_reader_matched(self, info: QoSPublisherMatchedInfo) -> None:
        if info.current_count_change > 0:
            self._publish_diagnostics()

    def expect_input(self, topic: str) -> None:
        """Watch ``topic`` for staleness (no sample within ``stale_timeout`` of wall time)."""
        self._inputs[topic] = None

    def heard(self, topic: str) -> None:
        """Count an input sample (``received.<topic>`` on /diagnostics: a replay checks that its
        nodes heard no more than it sent, i.e. no other graph's inputs)."""
        self.received[topic] += 1

    def got_input(self, topic: str) -> None:
        """An input sample on a watched topic arrived (counted, and not stale)."""
        self.heard(topic)
        self._inputs[topic] = time.monotonic()

    def receive(self, topic: str, stamp: Any) -> float | None:
        """An input sample arrived: its stamp in s, or None (counted) when it goes backwards.

        Call :meth:`accept` once the sample also passed the node's own checks.
        """
        self.got_input(topic)
        t = stamp_seconds(stamp)
        last = self._last_stamp.get(topic, -math.inf)
        if t < last:
            self.reject("time_backwards", f"{topic} stamp {t:.3f} s < last {last:.3f} s")
            return None
        return t

    def accept(self, topic: str, t: float) -> None:
        self._last_stamp[topic] = t

    def receive_cells(self, msg: LoadCells) -> tuple[float, float] | None:
        """A load cell sample: (its stamp, the hot metal it weighs), or None (counted) when its
        stamp goes backwards or a value is NaN/inf."""
        t = self.receive(CELLS_TOPIC, msg.header.stamp)
        if t is None:
            return None
        hm_mass = weighed_hm_mass(msg.main_hoist_kg, msg.aux_hoist_kg, self.plant)
        if hm_mass is None:
            self.reject("non_finite_load_cells", "NaN/inf load cell value")
            return None
        self.accept(CELLS_TOPIC, t)
        return t, hm_mass

    def known_ladles(self, url: str, without: str) -> tuple[dict[str, list[tuple[float, float]]], str]:
        """Each ladle's charges that tell its c in the charge history at ``url`` (none without
        one), and why there are none when the history is away ("" else; logged as an error with
        ``without``: what the node does instead)."""
        if not url:
            return {}, ""
        from ladle_twin_ros.history import HistoryError  # noqa: PLC0415 (SQLAlchemy with a history only)
        from ladle_twin_ros.history.store import History  # noqa: PLC0415

        try:
            with History(url) as history:
                known = history.ladle_charges()
        except HistoryError as exc:
            self.get_logger().error(f"{exc}: {without}")
            return {}, str(exc)
        self.get_logger().info(f"{len(known)} ladles' charges from {history.shown_url}")
        return known, ""

    def follow_ladle_id(self, add: Callable[[float, Identity], None]) -> None:
        """Hand ``add`` each identity of the plant's ladle tracking (crane/ladle_id, transient-local
        as written: a node started or restarted mid-charge gets the ladle on the hooks) with its
        stamp (a tracking that does not stamp: when it was heard, as a bag's log time stands in
        offline), in any order (a charge picks its identity by stamp, core.ladles); ids that
        cannot be one are dropped and counted."""
        def heard(msg: LadleIdentity) -> None:
            self.heard(LADLE_ID_TOPIC)
            stamp = msg.header.stamp
            t = stamp_seconds(stamp) if stamp.sec or stamp.nanosec else \
                self.get_clock().now().nanoseconds * 1e-9
            try:
                identity = Identity(msg.ladle_id, msg.heat_id)
            except InputError as exc:
                self.reject("bad_ladle_id", str(exc))
                return
            add(t, identity)

        self.create_subscription(LadleIdentity, LADLE_ID_TOPIC, heard, WRITER_QOS[LADLE_ID_TOPIC])

    def report(self, rules: CoreReports) -> None:
        """Count the rejections a core object collected and log its notes (then it forgets them)."""
        for kind, detail in rules.rejections:
            self.reject(kind, detail)
        for line in rules.notes:
            self.get_logger().info(line)
        rules.rejections.clear()
        rules.notes.clear()

    def reject(self, kind: str, detail: str) -> None:
        """Drop a bad sample: count it, log the first of each kind (then every 100th)."""
        self.rejected[kind] += 1
        self._last_reject = time.monotonic()
        n = self.rejected[kind]
        if n == 1 or n % 100 == 0:
            self.get_logger().warning(f"dropped bad input [{kind}] (#{n}): {detail}")

    def health(self) -> tuple[int, str, dict[str, str]]:
        """Subclasses add their own level, message and values."""
        return OK, "running", {}

    def _readers_matched(self) -> dict[str, str]:
        """The writers each input and /clock reader has matched (of two readers of a topic, the
        crane model's /clock and its sim time's, the fewest): a replay's player waits for them at
        the start and after a restart (its own writers can see a reader before it sees them)."""
        # by resolved name, as the readers have it (namespaced, remapped)
        watched = {self.resolve_topic_name(t) for t in (*INPUT_TOPICS, CLOCK_TOPIC)}
        counts: dict[str, int] = {}
        for sub in self.subscriptions:
            if sub.topic_name in watched:
                key = MATCHED_KEY + sub.topic_name
                counts[key] = min(counts.get(key, sys.maxsize), sub.get_publisher_count())
        return {key: str(n) for key, n in counts.items()}

    def _publish_diagnostics(self) -> None:
        level, message, values = self.health()
        now = time.monotonic()
        timeout = self.params.stale_timeout
        stale = [t for t, last in self._inputs.items() if last is None or now - last > timeout]
        if stale:
            level = ERROR if level == ERROR else STALE
            message = f"no recent input on {', '.join(stale)}; {message}"
        if level == OK and now - self._last_reject <= self.params.reject_warn_hold:
            level = WARN
            message = f"dropped bad samples in the last {self.params.reject_warn_hold:.0f} s; {message}"
        status = DiagnosticStatus(level=bytes([level]), name=diagnostics_name(self.get_name()),
                                  message=message, hardware_id=self.get_namespace())
        pairs = {**{REJECTED_KEY + k: str(v) for k, v in sorted(self.rejected.items())},
                 **{RECEIVED_KEY + k: str(v) for k, v in sorted(self.received.items())},
                 **self._readers_matched(),
                 **{WRITERS_KEY + k: str(v) for k, v in sorted(self.writers_most.items())},
                 CLOCK_BACK_KEY: str(self.clock_back), **values}
        status.values = [KeyValue(key=k, value=v) for k, v in pairs.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._diag_pub.publish(array)


def _stop_with_launcher() -> None:
    """Started by the launcher: get SIGTERM when it dies, even by SIGKILL. An orphaned node
    would go on answering on the same topics, and the next replay in that domain would mix
    its old stamps into its results."""
    launcher = os.environ.get(LAUNCHER_PID_ENV)
    if launcher and sys.platform.startswith("linux"):
        die_with(int(launcher), sys.argv[0])


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Standard main(): init, spin until Ctrl-C / SIGTERM, shut down cleanly. The stop signals
    are taken between callbacks, within ``STOP_POLL``: rclpy's own handler shuts the context down
    at once, under a callback that may still log or publish (rcl then prints "Failed to publish
    log message to rosout: publisher's context is invalid" into a clean stop)."""
    _stop_with_launcher()
    stopped: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stopped.append(signum))
    rclpy.init(args=list(args) if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    try:
        try:
            node = factory()
        except NodeConfigError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            if CONFIG_ERROR_ENV in os.environ:
                Path(os.environ[CONFIG_ERROR_ENV]).write_text(str(exc))
            return EXIT_CONFIG
        freeze_heap()
        executor = DrainingExecutor()
        executor.add_node(node)
        while not stopped and rclpy_ok():
            executor.spin_once(timeout_sec=STOP_POLL)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # The context shut down under a callback (by another than the handlers above: a host
        # program's rclpy.shutdown), which then fails to create or publish: a normal stop.
        if rclpy_ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return 0
