"""comparator_node: load cells vs the twin's HM -> twin/weight_comparison (paper Table 3),
and one summary per finished charge -> twin/charges.

Subscribes ``twin/pour``, ``crane/load_cells`` and (optional) ``crane/ladle_id``, the plant's
ladle tracking: a summary names its ladle (:mod:`~ladle_twin_ros.core.ladles`). A load cell sample is compared
once the twin's output covers its stamp (the flow may trail the measurements),
with the twin interpolated at that stamp; only while a ladle is on the hooks. Each
charge (``PourState.charge_id``) has its own running means; when its ladle has left
the hooks and the twin's outputs of it are compared (:class:`~ladle_twin_ros.core.shift.ShiftLog`)
its summary goes out, with
the c that fits it best (angle-driven calibration over its tilts and load cells,
:func:`~ladle_twin_ros.core.calibration.fit_charge`, ~0.7 s of CPU: on a thread of its own, so the
comparisons go on meanwhile; summaries go out in order).
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from ladle_twin_msgs.msg import ChargeSummary, LoadCells, PourState, WeightComparison

from ladle_twin_ros.core.calibration import fit_charge
from ladle_twin_ros.core.comparison import ComparisonSample, TrailingComparator
from ladle_twin_ros.core.ladle_geometry import charge_capacity
from ladle_twin_ros.core.shift import ChargeSamples, ShiftLog
from ladle_twin_ros.core.shift import ChargeSummary as Summary
from ladle_twin_ros.nodes import RESTARTED_ENV
from ladle_twin_ros.nodes.common import (
    CHECKPOINT_PERIOD,
    OK,
    STREAM_QOS,
    TWIN_QOS,
    WARN,
    TwinNode,
    run_node,
    to_stamp,
)
from ladle_twin_ros.params import DEFAULTS, ComparatorParams
from ladle_twin_ros.topics import (
    CELLS_TOPIC,
    CHARGES_TOPIC,
    COMPARATOR_NODE,
    COMPARISON_TOPIC,
    POUR_TOPIC,
    charge_summary_fields,
)

FIT_POLL_PERIOD = 0.05  # s of wall time between looks for finished fits
# s of wall time without load cells or twin outputs: the stream stopped (a replay's end, the PLC
# away), and the charges that ended get their summaries (ShiftLog.inputs_stopped)
INPUTS_STOPPED = 2.0


class ComparatorNode(TwinNode[ComparatorParams]):
    def __init__(self) -> None:
        super().__init__(COMPARATOR_NODE, ComparatorParams)
        self.trailing = TrailingComparator(self.plant.ladle.empty_mass)
        self.pub = self.writer(COMPARISON_TOPIC)
        self.charges_pub = self.writer(CHARGES_TOPIC)
        # fitted here, off the executor (_fit_summaries)
        self.shift = ShiftLog(self.plant.ladle.empty_mass, charge_capacity(self.plant),
                              self.plant.charge_limits)
        self.last_summary: Summary | None = None
        self._fitter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="charge_fit")
        self._fitting: deque[Future[Summary]] = deque()
        self.create_timer(FIT_POLL_PERIOD, self._publish_fitted, clock=self.wall_clock)
        self._input_wall = time.monotonic()
        self.create_subscription(PourState, POUR_TOPIC, self.on_pour, TWIN_QOS)
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        self.follow_ladle_id(self.shift.add_identity)
        self.expect_input(CELLS_TOPIC)
        self.expect_input(POUR_TOPIC)
        self.latest: WeightComparison | None = None
        self.charge_id = 0  # the charge being compared (twin/pour's charge_id)
        self.resumed = self._resume(self.checkpoints.load())
        self.resumed_charge = self.charge_id if self.resumed else None  # its running means go on
        if self.resumed or os.environ.get(RESTARTED_ENV) == "1":  # restarted before its first checkpoint
            self.shift.mark_restarted()

    def _fit(self, samples: ChargeSamples) -> float:
        # the offline calibration's step: a summary's optimum c is the one `calibrate` gives
        return fit_charge(samples, self.plant, DEFAULTS.flow_node.integration_step).optimum.c

    def _resume(self, saved: dict[str, Any] | None) -> bool:
        """A restart mid-pour goes on with the previous process's running means."""
        if saved is None:
            return False
        try:
            self.trailing.restore(saved)
            self.charge_id = int(saved.get("charge_id", 0))
        except (KeyError, TypeError, ValueError) as exc:
            self.trailing = TrailingComparator(self.plant.ladle.empty_mass)
            self.get_logger().error(f"checkpoint {self.checkpoints.path} unusable ({exc}): starting clean")
            return False
        self.get_logger().warning(f"restarted mid-pour: the running means go on from the checkpoint "
                                  f"({saved['n']} samples); load cells missed while down are lost")
        return True

    def on_cells(self, msg: LoadCells) -> None:
        self._input_wall = time.monotonic()
        sample = self.receive_cells(msg)
        if sample is None:
            return
        t, measured = sample
        on_hooks, summaries = self.shift.add_cells(t, measured)
        self._fit_summaries(summaries)
        if on_hooks:  # hooks only (a ladle set down): nothing to compare, and nothing wrong
            self._publish(self.trailing.add_cell(t, measured, next_charge=not self.shift.comparing))

    def on_pour(self, msg: PourState) -> None:
        self._input_wall = time.monotonic()
        t = self.receive(POUR_TOPIC, msg.header.stamp)
        if t is None:
            return
        if not (math.isfinite(msg.remaining_mass) and msg.initial_mass > 0):
            self.reject("bad_pour_state", f"remaining={msg.remaining_mass}, initial={msg.initial_mass}")
            return
        self.accept(POUR_TOPIC, t)
        if self.shift.is_over(t, msg.charge_id, msg.initial_mass):
            self._fit_summaries(self.shift.passed(t, msg.charge_id, msg.initial_mass))
            self.reject("pour_state_of_a_finished_charge", f"twin/pour of charge {msg.charge_id} at t = "
                        f"{t:.2f} s: its ladle left the hooks before it, or its summary went out")
            return
        new, summaries = self.shift.add_pour(t, msg.charge_id, msg.tilt_angle, msg.initial_mass,
                                             msg.poured_mass, msg.flow_resistance_coefficient, msg.resumed,
                                             msg.joined_mid_charge)
        self._fit_summaries(summaries)
        if new and msg.charge_id == self.resumed_charge:
            self.resumed_charge = None
        elif new:  # the next charge: its own running means
            if self.charge_id:
                self.get_logger().info(f"charge {msg.charge_id}: comparing from t = {t:.1f} s")
            self.trailing = self.trailing.next_charge()
            self.charge_id = msg.charge_id
        self._publish(self.trailing.add_twin(t, msg.remaining_mass, msg.initial_mass))

    def _publish(self, samples: list[tuple[float, ComparisonSample]]) -> None:
        empty = self.plant.ladle.empty_mass
        for stamp, sample in samples:
            out = WeightComparison()
            to_stamp(stamp, out.header.stamp)
            out.header.frame_id = "crane"
            out.charge_id = self.charge_id
            out.measured_hm_mass = sample.measured_hm
            out.simulated_hm_mass = sample.simulated_hm
            out.measured_gross_mass = sample.measured_hm + empty
            out.simulated_gross_mass = sample.simulated_hm + empty
            out.error_percent = sample.error_percent
            out.mean_error_percent = sample.mean_error_percent
            out.mean_error_percent_first75 = sample.mean_error_percent_first75
            out.sample_count = sample.sample_count
            out.pouring_started = sample.pouring_started
            self.pub.publish(out)
            self.latest = out
            self._fit_summaries(self.shift.add_comparison(stamp, sample))
        if samples and self.checkpoint_due(CHECKPOINT_PERIOD):
            snapshot = self.trailing.snapshot()
            if snapshot is not None:
                self.checkpoints.save({**snapshot, "charge_id": self.charge_id})

    def _fit_summaries(self, summaries: list[Summary]) -> None:
        for s in summaries:
            self._fitting.append(self._fitter.submit(s.fitted, self._fit))

    def _publish_fitted(self) -> None:
        if time.monotonic() - self._input_wall > INPUTS_STOPPED:
            self._fit_summaries(self.shift.inputs_stopped())
        while self._fitting and self._fitting[0].done():
            self._publish_summary(self._fitting.popleft().result())

    def destroy_node(self) -> None:
        self._fitter.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()

    def _publish_summary(self, s: Summary) -> None:
        out = ChargeSummary()
        to_stamp(s.end, out.header.stamp)
        out.header.frame_id = "crane"
        values, stamps = charge_summary_fields(s)
        for name, value in values.items():
            setattr(out, name, value)
        for name, t in stamps.items():
            if math.isfinite(t):
                to_stamp(t, getattr(out, name))
        self.charges_pub.publish(out)
        self.last_summary = s
        fit = f"optimum c {s.optimum_c:.3f}" if math.isfinite(s.optimum_c) else f"no fit: {s.fit_failure}"
        self.get_logger().info(f"charge {s.charge_id} over ({s.end_reason}): error "
                               f"{s.mean_error_percent:.2f} %, {fit}")

    def health(self) -> tuple[int, str, dict[str, str]]:
        level, message, values = super().health()
        values["cells_before_twin_output"] = str(self.trailing.dropped_before_twin)
        values["charges_finished"] = str(self.shift.finished)
        values["charge_phase"] = self.shift.phase.value
        if self.last_summary is not None:
            last = self.last_summary
            values["last_charge"] = f"{last.charge_id}: {last.mean_error_percent:.2f} % ({last.end_reason})"
        if self.resumed:
            values["resumed_from_checkpoint"] = "true"
            if level == OK:
                level, message = WARN, "restarted mid-pour, running means resumed from the checkpoint"
        if self.latest is not None:
            values["error_percent"] = f"{self.latest.error_percent:.3f}"
            values["mean_error_percent"] = f"{self.latest.mean_error_percent:.3f}"
        return level, message, values


def main() -> int:
    return run_node(ComparatorNode)


if __name__ == "__main__":
    raise SystemExit(main())
