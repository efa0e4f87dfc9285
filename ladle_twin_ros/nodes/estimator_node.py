"""estimator_node: the flow resistance coefficient c estimated online during the pour, and what
comes next -> twin/flow_estimate (started with ``--estimate-c``).

Subscribes ``crane/load_cells`` and ``crane/ladle_angle``. Each charge is weighed as the flow
node weighs it (a tracker of its own over the same load cells, the same ``weigh_window``); an
extended Kalman filter on the liquid held and c over the twin's flow model (Eq. 11-15,
:class:`~ladle_twin_ros.core.flow_estimator.ShiftEstimator`) takes each load cell sample once
the tilt is known past it. Every ``publish_every``-th estimate goes out with its predictions:
the HM held 10 s and 30 s on, the time until the ladle is empty at the current tilt rate, the
poured mass if the tilt stopped now. The estimates equal the offline pipeline's
(``replay --offline --estimate-c``) for the same samples.
"""

from __future__ import annotations

import math

from ladle_twin_msgs.msg import FlowEstimate, LadleAngle, LoadCells

from ladle_twin_ros.core.charges import charge_limits
from ladle_twin_ros.core.flow_estimator import EstimatorOutput, EstimatorSettings, ShiftEstimator
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.nodes.common import OK, STREAM_QOS, WARN, TwinNode, run_node, to_stamp
from ladle_twin_ros.params import EstimatorParams
from ladle_twin_ros.topics import ANGLE_TOPIC, CELLS_TOPIC, ESTIMATOR_NODE, FLOW_ESTIMATE_TOPIC


class EstimatorNode(TwinNode[EstimatorParams]):
    def __init__(self) -> None:
        super().__init__(ESTIMATOR_NODE, EstimatorParams)
        p = self.params
        settings = EstimatorSettings(c0=p.coefficient(self.plant.flow_resistance_coefficient),
                                     offset=p.estimate_tilt_offset)
        limits = charge_limits(self.plant, p.weigh_window)
        self.shift = ShiftEstimator(tables_for(self.plant), self.plant, limits, settings, p.publish_every)
        self.pub = self.writer(FLOW_ESTIMATE_TOPIC)
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        self.create_subscription(LadleAngle, ANGLE_TOPIC, self.on_angle, STREAM_QOS)
        self.expect_input(CELLS_TOPIC)
        self.expect_input(ANGLE_TOPIC)
        self.last: EstimatorOutput | None = None

    def on_cells(self, msg: LoadCells) -> None:
        sample = self.receive_cells(msg)
        if sample is not None:
            self._publish(self.shift.add_cells(*sample))

    def on_angle(self, msg: LadleAngle) -> None:
        t = self.receive(ANGLE_TOPIC, msg.header.stamp)
        if t is None:
            return
        if not math.isfinite(msg.angle):
            self.reject("non_finite_angle", "NaN/inf tilt")
            return
        self.accept(ANGLE_TOPIC, t)
        self._publish(self.shift.add_tilt(t, msg.angle))

    def _publish(self, outputs: list[EstimatorOutput]) -> None:
        for out in outputs:
            e, p = out.estimate, out.estimate.prediction
            if p is None:
                continue
            msg = FlowEstimate()
            to_stamp(e.time, msg.header.stamp)
            msg.header.frame_id = "ladle"
            msg.charge_id = out.charge_id
            msg.flow_resistance_coefficient = e.c
            msg.flow_resistance_coefficient_sigma = e.c_sigma
            msg.tilt_offset = e.tilt_offset
            msg.tilt_offset_sigma = e.tilt_offset_sigma
            msg.remaining_mass = e.hm_mass
            msg.initial_mass = out.initial_hm_mass
            msg.poured_fraction = e.poured_fraction
            msg.pouring = bool(e.pouring)
            msg.remaining_mass_in_10s = p.hm_in_10s
            msg.remaining_mass_in_30s = p.hm_in_30s
            msg.time_to_empty = p.time_to_empty
            msg.final_poured_mass_if_stopped = p.final_poured_if_stopped
            self.pub.publish(msg)
            self.last = out

    def health(self) -> tuple[int, str, dict[str, str]]:
        level, message, values = super().health()
        if self.last is None:
            return (WARN if level == OK else level), "waiting for a weighed charge", values
        e = self.last.estimate
        values.update({"charge_id": str(self.last.charge_id), "c": f"{e.c:.4f}",
                       "c_sigma": f"{e.c_sigma:.4f}", "pouring": str(bool(e.pouring)).lower()})
        return level, message, values


def main() -> int:
    return run_node(EstimatorNode)


if __name__ == "__main__":
    raise SystemExit(main())
