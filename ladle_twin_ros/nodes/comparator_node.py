"""comparator_node: load cells vs the twin's HM -> twin/weight_comparison (paper Table 3).

Subscribes ``twin/pour`` and ``crane/load_cells``. A load cell sample is compared
once the twin's output covers its stamp (the flow may trail the measurements),
with the twin interpolated at that stamp.
"""

from __future__ import annotations

import math
from typing import Any

from ladle_twin_msgs.msg import LoadCells, PourState, WeightComparison

from ladle_twin_ros.core.comparison import ComparisonSample, TrailingComparator, measured_hm_mass
from ladle_twin_ros.nodes.common import OK, STREAM_QOS, TWIN_QOS, WARN, TwinNode, run_node, to_stamp
from ladle_twin_ros.params import ComparatorParams
from ladle_twin_ros.topics import CELLS_TOPIC, COMPARISON_TOPIC, POUR_TOPIC

CHECKPOINT_PERIOD = 0.2  # s of wall time between saved states


class ComparatorNode(TwinNode[ComparatorParams]):
    def __init__(self) -> None:
        super().__init__("comparator_node", ComparatorParams)
        self.trailing = TrailingComparator(self.plant.ladle.empty_mass)
        self.pub = self.create_publisher(WeightComparison, COMPARISON_TOPIC, TWIN_QOS)
        self.create_subscription(PourState, POUR_TOPIC, self.on_pour, TWIN_QOS)
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        self.expect_input(CELLS_TOPIC)
        self.expect_input(POUR_TOPIC)
        self.latest: WeightComparison | None = None
        self.charge_id = 0  # the charge being compared (twin/pour's charge_id)
        self.resumed = self._resume(self.checkpoints.load())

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
        t = self.receive(CELLS_TOPIC, msg.header.stamp)
        if t is None:
            return
        if not (math.isfinite(msg.main_hoist_kg) and math.isfinite(msg.aux_hoist_kg)):
            self.reject("non_finite_load_cells", "NaN/inf load cell value")
            return
        try:
            measured = measured_hm_mass(msg.main_hoist_kg, msg.aux_hoist_kg, self.plant)
            samples = self.trailing.add_cell(t, measured)
        except ValueError as exc:
            self.reject("implausible_load_cells", str(exc))
            return
        self.accept(CELLS_TOPIC, t)
        self._publish(samples)

    def on_pour(self, msg: PourState) -> None:
        t = self.receive(POUR_TOPIC, msg.header.stamp)
        if t is None:
            return
        if not (math.isfinite(msg.remaining_mass) and msg.initial_mass > 0):
            self.reject("bad_pour_state", f"remaining={msg.remaining_mass}, initial={msg.initial_mass}")
            return
        self.accept(POUR_TOPIC, t)
        if msg.charge_id != self.charge_id:  # the next charge: its own running means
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
        if samples and self.checkpoint_due(CHECKPOINT_PERIOD):
            snapshot = self.trailing.snapshot()
            if snapshot is not None:
                self.checkpoints.save({**snapshot, "charge_id": self.charge_id})

    def health(self) -> tuple[int, str, dict[str, str]]:
        level, message, values = super().health()
        values["cells_before_twin_output"] = str(self.trailing.dropped_before_twin)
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
