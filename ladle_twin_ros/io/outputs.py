"""Write the twin's outputs (twin/pour, twin/weight_comparison) of an offline replay to a bag."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ladle_twin_ros.core.comparison import WeightComparator
from ladle_twin_ros.core.flow import describe_flow
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve
from ladle_twin_ros.io.bag import BagWriter, msgtype, ros_header, typestore
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.topics import pour_state_fields, resolve_topic

OUTPUT_PERIOD_S = 0.1


def write_offline_outputs(path: Path, record: ChargeRecord, curve: PourCurve, initial_hm_mass: float,
                          plant: Plant, namespace: str = "", charge_id: int = 1) -> None:
    """twin/pour at 10 Hz and twin/weight_comparison at every load cell sample, under their
    resolved names in ``namespace`` (``/twin/pour``), as the live recorder writes them."""
    pour_topic = resolve_topic("twin/pour", namespace)
    comparison_topic = resolve_topic("twin/weight_comparison", namespace)
    store = typestore()
    pour_t = store.types[msgtype("PourState")]
    comp_t = store.types[msgtype("WeightComparison")]
    stride = max(1, round(OUTPUT_PERIOD_S / max(float(curve.time[1] - curve.time[0]), 1e-9)))
    events: list[tuple[float, str, str, Any]] = []
    tables, rho = tables_for(plant), plant.hm_density
    for k in range(0, curve.time.size, stride):
        t = float(curve.time[k])
        state = describe_flow(tables, t, float(curve.tilt[k]), float(curve.hm_mass[k]) / rho,
                              float(curve.poured_mass[k]) / rho, float(curve.mass_flow_rate[k]) / rho,
                              curve.c, plant.ladle.lip_radius, plant.gravity)
        events.append((t, pour_topic, msgtype("PourState"), pour_t(
            header=ros_header(t, "ladle"), charge_id=charge_id,
            **pour_state_fields(state, initial_hm_mass, curve.c, rho))))
    comp = WeightComparator(initial_hm_mass, plant.ladle.empty_mass)
    meas = record.measured_hm(plant)
    inside = (record.cells_time >= curve.time[0]) & (record.cells_time <= curve.time[-1])
    sim = np.interp(record.cells_time, curve.time, curve.hm_mass)
    for t, m, s in zip(record.cells_time[inside].tolist(), meas[inside].tolist(), sim[inside].tolist(),
                       strict=True):
        sample = comp.update(m, s)
        events.append((t, comparison_topic, msgtype("WeightComparison"), comp_t(
            header=ros_header(t, "crane"), charge_id=charge_id, measured_hm_mass=m, simulated_hm_mass=s,
            measured_gross_mass=m + plant.ladle.empty_mass, simulated_gross_mass=s + plant.ladle.empty_mass,
            error_percent=sample.error_percent, mean_error_percent=sample.mean_error_percent,
            mean_error_percent_first75=sample.mean_error_percent_first75,
            sample_count=sample.sample_count, pouring_started=sample.pouring_started)))
    events.sort(key=lambda e: (e[0], e[1]))
    with BagWriter(path) as writer:
        for t, topic, typ, msg in events:
            writer.write(topic, typ, round(t * 1e9), msg)
