"""The lockstep of a ``--fast`` replay: what the graph will answer to, and when it has.

The player advances ``/clock`` in ``SLICE`` steps and, after each, waits until the graph has
answered what it was sent: the crane's joint states up to the clock less its trail, the flow's
output for the newest tilt sample it integrates (angle mode) or up to the crane's newest joint
state (hoist mode), and the comparator's output for every load cell sample that output covers.
Pure: the player feeds it what it sent and the newest stamp of each output it heard.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ladle_twin_ros.core.charges import ChargeSpan
from ladle_twin_ros.params import TwinParams
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    COMPARISON_TOPIC,
    HOIST_TOPIC,
    JOINT_STATES_TOPIC,
    POUR_TOPIC,
)

SLICE = 1.0  # s of bag time per clock step
END_SLICES = 2  # clock steps played past the bag's last message, so the graph answers it too
STAMP_EPS = 1e-6  # s: stamps equal within this are the same sample's


@dataclass(frozen=True)
class Timing:
    """What the lockstep waits for, from the nodes' own parameters."""

    joint_state_period: float  # s between the crane's joint states
    crane_trail: float  # s the crane model trails the clock: its command latency + one joint-state period
    flow_publish_period: float  # s of pour between the flow's outputs (hoist mode)
    weigh_window: float  # s of load cells the flow weighs the charge over before its first output
    mode: str

    @classmethod
    def of(cls, params: TwinParams) -> Timing:
        crane, flow = params.crane_model_node, params.flow_node
        return cls(crane.publish_period, crane.command_latency + crane.publish_period, flow.publish_period,
                   flow.weigh_window, flow.mode)


class Lockstep:
    """Tell it each input sample sent (:meth:`sent`, with its header stamp and whether the nodes
    take it), then ask whether the graph has answered (:meth:`crane_stepped`, :meth:`caught_up`)
    from the newest stamp heard on each output."""

    def __init__(self, timing: Timing, spans: Sequence[ChargeSpan]) -> None:
        self.timing, self.spans = timing, list(spans)
        self.angles = [-math.inf]  # the tilt samples the flow will answer, newest last
        self.cells: list[float] = []  # load cell stamps the comparator will answer, in order
        self.cells_heard = -math.inf  # the newest load cell stamp sent
        self.last_command = -math.inf  # the newest command the crane will step to
        self.command_synced = -math.inf  # the newest command the crane was seen stepping to

    def forget(self) -> None:
        """A node restarted: what was sent while it was down is lost to it (the inputs are
        volatile), so its answer is waited for only to what is sent from here."""
        self.angles = [-math.inf]
        self.cells.clear()

    def sent(self, topic: str, t: float, taken: bool) -> None:
        """An input sample stamped ``t``; ``taken`` False: the nodes drop it (NaN/inf), so no
        output answers it. Stamps going backwards are dropped too. Between charges the flow
        answers no tilt and the comparator no load cell; while a charge is weighed its tilts are
        answered with the first one after."""
        if not taken:
            return
        if topic == ANGLE_TOPIC and t > self.angles[-1] and any(span.answers(t) for span in self.spans):
            self.angles = [self.angles[-1], t]
        elif topic == CELLS_TOPIC:
            self.cells_heard = max(self.cells_heard, t)
            if (not self.cells or t >= self.cells[-1]) and any(span.holds(t) for span in self.spans):
                self.cells.append(t)
        elif topic == HOIST_TOPIC:
            self.last_command = max(self.last_command, t)

    @property
    def command_due(self) -> float | None:
        """A command the crane must step to before the next clock tick (DDS orders per topic
        only: a tick could overtake a command in flight), or None."""
        return self.last_command if self.last_command > self.command_synced else None

    def crane_stepped(self, latest: Mapping[str, float], stamp: float) -> bool:
        """The crane's joint states reached the command stamped ``stamp``."""
        stepped = latest.get(JOINT_STATES_TOPIC, -math.inf)
        return stepped >= stamp - self.timing.joint_state_period - STAMP_EPS

    def flow_target(self, clock: float) -> float:
        """The stamp the flow's output must reach for the slice ending at ``clock``. Angle mode:
        the newest tilt sample, once the load cells reached it (the flow holds the newest back
        for them); hoist mode: the crane's newest joint state, less one publish period."""
        if self.timing.mode == "angle":
            return self.angles[-1] if self.angles[-1] <= self.cells_heard else self.angles[0]
        return clock - self.timing.crane_trail - self.timing.flow_publish_period

    def weighing_over(self, clock: float) -> bool:
        """A charge is weighed before the slice ending at ``clock`` (the flow answers from then);
        in hoist mode also not past its set-down (the slice that brings its fall ends that)."""
        angle = self.timing.mode == "angle"
        return any(span.answers_from < clock - SLICE and (angle or clock < span.answered_until)
                   for span in self.spans)

    def caught_up(self, latest: Mapping[str, float], clock: float) -> bool:
        """The graph has answered everything up to ``clock``: the crane's joint states up to the
        clock less its trail, the flow's output for :meth:`flow_target`, and the comparator's
        for every load cell sample the flow's output covers."""
        if latest.get(JOINT_STATES_TOPIC, -math.inf) < clock - self.timing.crane_trail:
            return False
        if not self.weighing_over(clock):
            return True
        pour = latest.get(POUR_TOPIC, -math.inf)
        if pour < self.flow_target(clock) - STAMP_EPS:
            return False
        covered = bisect.bisect_right(self.cells, pour)
        return covered == 0 or latest.get(COMPARISON_TOPIC, -math.inf) >= self.cells[covered - 1] - STAMP_EPS
