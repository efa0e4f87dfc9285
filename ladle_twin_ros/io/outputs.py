"""Write the twin's outputs (twin/pour, twin/weight_comparison, twin/charges) of an offline
replay to a bag, as the live graph's recorder writes them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ladle_twin_ros.core.comparison import WeightComparator
from ladle_twin_ros.core.flow import describe_flow
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve
from ladle_twin_ros.core.shift import ChargeSummary
from ladle_twin_ros.io.bag import BagWriter, msgtype, ros_header, typestore
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.io.stamps import split_stamp
from ladle_twin_ros.topics import (
    CHARGES_TOPIC,
    COMPARISON_TOPIC,
    POUR_TOPIC,
    charge_summary_fields,
    pour_state_fields,
    resolve_topic,
)

OUTPUT_PERIOD_S = 0.1


@dataclass(frozen=True)
class ReplayedCharge:
    """One charge of an offline replay: its samples, the twin's curve and where it ends."""

    charge_id: int
    record: ChargeRecord
    curve: PourCurve
    initial_hm_mass: float
    start: float  # s, the ladle hooked
    end: float  # s, set down or the next ladle hooked (or the record's last sample)
    end_reason: str  # "the stream ended": the bag ended on it, no summary (as live)
    incomplete: bool = False
    inputs_missing: bool = False
    longest_input_gap: float = 0.0
    optimum_c: float = math.nan
    joined: bool = False  # joined mid-pour: the record begins there, its initial mass the HM left then


def write_offline_outputs(path: Path, charges: list[ReplayedCharge], plant: Plant,
                          namespace: str = "") -> None:
    """twin/pour at 10 Hz and twin/weight_comparison at every load cell sample of each charge,
    and twin/charges for each charge that ended before the bag did, under their resolved names
    in ``namespace`` (``/twin/pour``), as the live recorder writes them."""
    topics = {t: resolve_topic(t, namespace) for t in (POUR_TOPIC, COMPARISON_TOPIC, CHARGES_TOPIC)}
    events: list[Event] = []
    for charge in charges:
        events += _charge_events(charge, plant, topics)
    events.sort(key=lambda e: (e[0], e[1]))
    with BagWriter(path) as writer:
        for t, topic, typ, msg in events:
            writer.write(topic, typ, round(t * 1e9), msg)


Event = tuple[float, str, str, Any]  # (stamp s, topic, message type, message)


def _charge_events(charge: ReplayedCharge, plant: Plant, topics: dict[str, str]) -> list[Event]:
    store = typestore()
    pour_t = store.types[msgtype("PourState")]
    comp_t = store.types[msgtype("WeightComparison")]
    curve, record, m0 = charge.curve, charge.record, charge.initial_hm_mass
    stride = max(1, round(OUTPUT_PERIOD_S / max(float(curve.time[1] - curve.time[0]), 1e-9)))
    events: list[Event] = []
    tables, rho = tables_for(plant), plant.hm_density
    for k in range(0, curve.time.size, stride):
        t = float(curve.time[k])
        state = describe_flow(tables, t, float(curve.tilt[k]), float(curve.hm_mass[k]) / rho,
                              float(curve.poured_mass[k]) / rho, float(curve.mass_flow_rate[k]) / rho,
                              plant.ladle.lip_radius)
        events.append((t, topics[POUR_TOPIC], msgtype("PourState"), pour_t(
            header=ros_header(t, "ladle"), charge_id=charge.charge_id, resumed=False,
            joined_mid_charge=charge.joined,
            **pour_state_fields(state, m0, curve.c, rho))))
    comp = WeightComparator(m0, plant.ladle.empty_mass)
    meas = record.measured_hm(plant)
    inside = (record.cells_time >= curve.time[0]) & (record.cells_time <= curve.time[-1])
    sim = np.interp(record.cells_time, curve.time, curve.hm_mass)
    pour_start, sample = math.nan, None
    for t, m, s in zip(record.cells_time[inside].tolist(), meas[inside].tolist(), sim[inside].tolist(),
                       strict=True):
        sample = comp.update(m, s)
        if sample.pouring_started and math.isnan(pour_start):
            pour_start = t
        events.append((t, topics[COMPARISON_TOPIC], msgtype("WeightComparison"), comp_t(
            header=ros_header(t, "crane"), charge_id=charge.charge_id, measured_hm_mass=m,
            simulated_hm_mass=s, measured_gross_mass=m + plant.ladle.empty_mass,
            simulated_gross_mass=s + plant.ladle.empty_mass,
            error_percent=sample.error_percent, mean_error_percent=sample.mean_error_percent,
            mean_error_percent_first75=sample.mean_error_percent_first75,
            sample_count=sample.sample_count, pouring_started=sample.pouring_started)))
    if charge.end_reason != "the stream ended" and sample is not None:
        time_t = store.types["builtin_interfaces/msg/Time"]
        values, stamps = charge_summary_fields(ChargeSummary(
            charge.charge_id, charge.start, charge.end, pour_start, charge.end_reason, m0,
            float(curve.poured_mass[-1]), sample.mean_error_percent, sample.mean_error_percent_first75,
            sample.sample_count, curve.c, charge.optimum_c, charge.longest_input_gap, charge.incomplete,
            charge.inputs_missing, False, charge.joined, charge.record.ladle.ladle_id,
            charge.record.ladle.heat_id))
        events.append((charge.end, topics[CHARGES_TOPIC], msgtype("ChargeSummary"),
                       store.types[msgtype("ChargeSummary")](
            header=ros_header(charge.end, "crane"), **values,
            **{k: time_t(*split_stamp(t)) if math.isfinite(t) else time_t(0, 0) for k, t in stamps.items()})))
    return events
