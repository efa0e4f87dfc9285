"""Live replay of a charge bag through the DDS node graph, with /clock and recording.

The player publishes the bag's input topics (decoded with the bag's own definitions) and
``/clock``; the node processes run with ``use_sim_time``. ``fast`` advances the clock in
``SLICE`` steps and waits, after each, until the graph has caught up
(:class:`~ladle_twin_ros.graph.lockstep.Lockstep`), so nothing is dropped however fast the
machine is. Otherwise the bag is played at ``rate`` times real time. The twin's outputs are
recorded to a new bag when asked.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ladle_twin_msgs.msg import ChargeSummary, FlowEstimate, PourState, WeightComparison

from ladle_twin_ros.core.charges import ChargeSpan
from ladle_twin_ros.graph import GraphError
from ladle_twin_ros.graph.guard import GraphGuard, Poll
from ladle_twin_ros.graph.lockstep import END_SLICES, SLICE, Lockstep, Timing
from ladle_twin_ros.graph.player import BagPlayer, to_rclpy
from ladle_twin_ros.io.bag import BagError, BagMessage
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.params import TwinParams
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    DIAGNOSTICS_TOPIC,
    ESTIMATOR_NODE,
    FLOW_ESTIMATE_TOPIC,
    HOIST_TOPIC,
    JOINT_STATES_TOPIC,
    LADLE_ID_TOPIC,
    NUMERIC_FIELDS,
    TWIN_NODES,
    diagnostics_name,
)

Progress = Callable[[float], None]  # told the bag time played, every 1 s of it
SYNC_TIMEOUT = 30.0  # s of wall time to wait for the graph per slice before going on (counted)
MAX_SYNC_TIMEOUTS = 3  # then play on without waiting (a node lost its state), and say so
END_MARGIN = 1.0  # s: a charge set down this long before the bag's last stamp has its summary
# /clock readers of the replayed graph: the nodes' sim-time sources and the crane's tick
CLOCK_READERS = len(TWIN_NODES) + 1


@dataclass(frozen=True)
class _Input:
    log_time: float  # s, the bag's: the player's clock follows it
    topic: str
    msg: Any  # the rclpy message
    stamp: float  # s, its header's
    taken: bool  # finite: the nodes take it (they drop NaN/inf)

    @classmethod
    def of(cls, topic: str, item: BagMessage) -> _Input:
        msg = to_rclpy(topic, item)  # the contract's numeric fields, copied from the bag's message
        return cls(item.stamp_ns * 1e-9, topic, msg, stamp_seconds(msg.header.stamp),
                   all(math.isfinite(getattr(msg, name)) for name in NUMERIC_FIELDS.get(topic, ())))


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
    behind: float = 0.0  # s of wall time the player fell behind ``rate`` at most (a slow machine)
    short_of_end: float = 0.0  # s of bag the crane's states had not reached 10 s after its end


def replay(inputs: list[tuple[str, BagMessage]], params: TwinParams, *, fast: bool, rate: float,
           record: Path | None, namespace: str = "", graph_ready_timeout: float = 90.0,
           poll: Poll | None = None, progress: Progress | None = None,
           charges: list[ChargeSpan] | None = None, estimator: bool = False) -> ReplayResult:
    """Play a bag's ``inputs`` (:func:`ladle_twin_ros.io.charge.read_inputs`) into a running graph
    (started by the caller with ``params``). ``poll`` is called often (the launcher's restart
    check). ``charges``: the bag's charges (default: one, from its first sample). ``estimator``:
    estimator_node runs too (it reads the load cells and the tilt; its outputs are waited for at
    the end)."""
    timing = Timing.of(params)
    if not inputs:
        raise BagError("no input messages to replay")
    # Played in the bag's (log time) order, the clock following the log time as ros2 bag play
    # does; header stamps are passed on untouched, so stamps out of order reach the nodes as such.
    msgs = [_Input.of(topic, item) for topic, item in inputs]
    node = BagPlayer(record, namespace)
    # readers of each input in the graph: the crane; the crane, the flow and the comparator; the flow;
    needed = {HOIST_TOPIC: 1, CELLS_TOPIC: 3 + estimator,
              ANGLE_TOPIC: (1 if timing.mode == "angle" else 0) + estimator,
              LADLE_ID_TOPIC: 2}  # the flow (its charge's c) and the comparator (its summary)
    guard = GraphGuard(node, poll, graph_ready_timeout, needed)
    nodes = (*TWIN_NODES, *((ESTIMATOR_NODE,) if estimator else ()))
    result = ReplayResult()
    t_first, t_last = msgs[0].log_time, msgs[-1].log_time
    try:
        def ready() -> bool:
            # The player's writers count the readers they have matched, and each node reports
            # the writers its own input and /clock readers matched: a tick or an input sent
            # before both is lost (its reader may match the writer later than the writer matched
            # it), and the lockstep would wait for its answer, or a charge be weighed from its
            # third load cell sample. The player's readers of the twin's outputs count the
            # writers they matched: those are transient-local, so what was sent before is not lost.
            guard.poll()
            subs = all(node.pubs[t].get_subscription_count() >= n for t, n in needed.items())
            # every node's /clock reader: the crane model steps only from the first tick on
            ticks = node.clock_pub.get_subscription_count() >= CLOCK_READERS + estimator
            outs = all(sub.get_publisher_count() >= 1 for t, sub in node.readers.items()
                       if t != DIAGNOSTICS_TOPIC and (estimator or t != FLOW_ESTIMATE_TOPIC))
            matched = all(node.reports.inputs_matched(diagnostics_name(n)) for n in nodes)
            return subs and ticks and outs and matched

        if not node.spin_until(ready, graph_ready_timeout):
            raise GraphError(f"the node graph did not come up within {graph_ready_timeout:.0f} s")
        guard.check_alone(strict=True)
        # only now: a tick sent before that could reach another replay's nodes, and take their
        # clock back
        node.publish_clock(max(t_first - SLICE, 0.0))
        wall0 = time.monotonic()
        spans = charges or [ChargeSpan(-math.inf, t_first + timing.weigh_window)]
        if fast:
            _play_fast(node, msgs, Lockstep(timing, spans), result, guard, progress)
        else:
            result.behind = _play_realtime(node, msgs, rate, guard, progress)
            # let the last outputs arrive
            node.publish_clock(t_last + END_SLICES * SLICE)
            if not node.spin_until(lambda: node.latest.get(JOINT_STATES_TOPIC, -math.inf) >= t_last - 0.05,
                                   10.0):
                result.short_of_end = t_last - node.latest.get(JOINT_STATES_TOPIC, -math.inf)
            node.spin_until(lambda: False, 0.5)
        # the summaries of the charges that ended (set down) in the bag: those the twin's outputs
        # did not reach to the end of (a sparse tilt) once the comparator hears nothing more
        ended = sum(span.end + END_MARGIN <= t_last for span in spans)
        node.spin_until(lambda: len(node.summaries) >= ended, SYNC_TIMEOUT)
        # a graph that appeared near the end would have mixed into the last outputs
        guard.check_alone(strict=not guard.died, now=True)
        guard.check_inputs_own(t_last + END_SLICES * SLICE if fast else t_last)
        if estimator:  # it answers no lockstep: wait until it has taken every load cell sample
            name = diagnostics_name(ESTIMATOR_NODE)
            node.spin_until(lambda: node.reports.heard.get(name, (0.0, {}))[1].get(CELLS_TOPIC, 0)
                            >= node.sent.get(CELLS_TOPIC, 0), SYNC_TIMEOUT)
            node.spin_until(lambda: False, 0.3)  # its last estimates on their way
        result.wall_time = time.monotonic() - wall0
        result.sim_time = t_last - t_first
    finally:
        _take_outputs(node, result)
        node.close()
        node.destroy_node()
    return result


def _take_outputs(node: BagPlayer, result: ReplayResult) -> None:
    """What the player heard of the twin's outputs, into ``result`` (also when the replay failed)."""
    result.outputs = dict(node.counts)
    result.lateness = dict(node.reports.lateness)
    result.node_status = dict(node.reports.status)
    result.last_comparison = node.last_comparison
    result.comparisons = dict(node.comparisons)
    result.pours = dict(node.pours)
    result.summaries = dict(node.summaries)
    result.estimates = dict(node.estimates)


def _play_fast(node: BagPlayer, msgs: list[_Input], lockstep: Lockstep, result: ReplayResult,
               guard: GraphGuard, progress: Progress | None) -> None:
    k = 0
    t_first = clock = msgs[0].log_time
    while k < len(msgs) or clock < msgs[-1].log_time + END_SLICES * SLICE - 1e-9:
        if guard.rejoin():
            lockstep.forget()
            # /clock is volatile: the restarted node missed the last tick, and a crane model
            # steps on nothing before its first (it would wait for the next, the player for it)
            node.publish_clock(clock)
        clock += SLICE
        while k < len(msgs) and msgs[k].log_time <= clock + 1e-9:
            node.publish_input(msgs[k].topic, msgs[k].msg)
            lockstep.sent(msgs[k].topic, msgs[k].stamp, msgs[k].taken)
            k += 1
        due = lockstep.command_due
        if due is not None:
            # The crane steps to each command's stamp when it gets it: wait for that before the
            # clock tick, so no tick can overtake a command in flight (DDS orders per topic only).
            def commands_in(stamp: float = due) -> bool:
                guard.poll()
                return guard.node_down or lockstep.crane_stepped(node.latest, stamp)

            if not node.spin_until(commands_in, SYNC_TIMEOUT):
                guard.refuse_mixed()  # a graph that stalls may be one another player reached
                result.sync_timeouts += 1
                node.get_logger().warning(
                    f"the crane model did not step to the command stamped {due:.2f} s within "
                    f"{SYNC_TIMEOUT:.0f} s (latest joint state {node.latest.get(JOINT_STATES_TOPIC)})")
            lockstep.command_synced = due
        node.publish_clock(clock)
        if progress is not None:
            progress(clock - t_first)

        def caught_up(clock: float = clock) -> bool:
            guard.poll()
            return guard.node_down or lockstep.caught_up(node.latest, clock)  # rejoin() waits for it

        if result.sync_timeouts < MAX_SYNC_TIMEOUTS and not node.spin_until(caught_up, SYNC_TIMEOUT):
            guard.refuse_mixed()
            result.sync_timeouts += 1
            seen = {k: round(v, 3) for k, v in node.latest.items()}
            node.get_logger().warning(
                f"graph did not catch up with t={clock:.1f} s within {SYNC_TIMEOUT:.0f} s "
                f"(latest output stamps {seen}, flow output due at {lockstep.flow_target(clock):.2f} s)"
                + ("; no longer waiting for it" if result.sync_timeouts == MAX_SYNC_TIMEOUTS else ""))
        else:
            node.spin_once(0.0)


def _play_realtime(node: BagPlayer, msgs: list[_Input], rate: float, guard: GraphGuard,
                   progress: Progress | None = None) -> float:
    """Play by the wall clock at ``rate``; returns how far (s of wall time) it fell behind at most
    (then it sends as fast as it can, in order)."""
    wall0 = time.monotonic()
    behind = 0.0
    t_first = msgs[0].log_time
    next_clock = 0.0
    told = 0.0  # bag time last told to ``progress``, every 1 s of it
    for item in msgs:
        t = item.log_time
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
            guard.poll()
        behind = max(behind, time.monotonic() - due)
        node.publish_clock(t)
        node.publish_input(item.topic, item.msg)
    return behind
