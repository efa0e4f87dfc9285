"""In-process, deterministic offline replay and calibration over the same core objects
the nodes use (no rclpy, no DDS): angle-driven mode (the paper's Sect. 4.3 validation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ladle_twin_ros.core.calibration import ChargeCalibration, calibrate_charge, mean_c
from ladle_twin_ros.core.comparison import (
    ChargeError,
    ChargeWeigher,
    compare_curves,
    implausible_charge,
    measured_hm_mass,
)
from ladle_twin_ros.core.flow import AngleDrivenFlow
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve, clean_angle_samples, simulate_angle_pour
from ladle_twin_ros.io.charge import ChargeRecord

INITIAL_WINDOW_S = 5.0


def measured_hm(record: ChargeRecord, plant: Plant) -> np.ndarray:
    return np.array([measured_hm_mass(m, a, plant)
                     for m, a in zip(record.main_hoist_kg, record.aux_hoist_kg, strict=True)])


def initial_hm_from_cells(record: ChargeRecord, plant: Plant) -> float:
    """The charge's HM mass: median of the load cells over the record's first 5 s.

    Raises ValueError when that cannot be a charge of this ladle (the flow node's rule)."""
    weighed = ChargeWeigher(INITIAL_WINDOW_S).weigh(record.cells_time, measured_hm(record, plant))
    reason = implausible_charge(weighed, float(tables_for(plant).capacity[0]) * plant.hm_density)
    if reason is not None:
        raise ValueError(f"the load cells' first {INITIAL_WINDOW_S:.0f} s {reason}: not a full ladle of "
                         "this plant (check the bag, and --plant)")
    return weighed


def check_charge(record: ChargeRecord, plant: Plant, mode: str) -> None:
    """The rules a charge must pass before any replay (live: before its nodes start): the charge
    weighs as a full ladle, every load cell sample weighs more than nothing (a gross mass <= 0
    cannot be compared), and in angle mode 2 tilt samples remain after the cleaning (range,
    order). Raises ValueError."""
    initial_hm_from_cells(record, plant)
    gross = measured_hm(record, plant) + plant.ladle.empty_mass
    if np.any(gross <= 0.0):
        k = int(np.argmax(gross <= 0.0))
        raise ValueError(f"{int(np.sum(gross <= 0.0))} load cell samples weigh a gross mass <= 0 (first at "
                         f"t = {record.cells_time[k]:.1f} s: {gross[k]:.0f} kg): no ladle on these hooks, or "
                         "the cells are not this plant's (check the bag, and --plant)")
    if mode == "angle":
        clean_angle_samples(record.angle_time, record.angle, plant.crane.min_tilt, plant.crane.max_tilt)


@dataclass(frozen=True)
class OfflineResult:
    curve: PourCurve
    error: ChargeError
    initial_hm_mass: float


def replay_angle(record: ChargeRecord, plant: Plant, c: float, dt: float = 0.01,
                 initial_hm_mass: float | None = None) -> OfflineResult:
    """Drive the flow model with the record's tilt samples; compare with its load cells."""
    tables = tables_for(plant)
    samples = clean_angle_samples(record.angle_time, record.angle, plant.crane.min_tilt,
                                  plant.crane.max_tilt)
    m0 = initial_hm_from_cells(record, plant) if initial_hm_mass is None else initial_hm_mass
    curve = simulate_angle_pour(tables, samples, c, m0, plant.hm_density, plant.ladle.lip_radius,
                                plant.gravity, dt=dt)
    error = compare_curves(record.cells_time, measured_hm(record, plant), curve.time, curve.hm_mass,
                           m0, plant.ladle.empty_mass, c)
    return OfflineResult(curve, error, m0)


JOINT_STATE_PERIOD = 0.1  # s, as crane_model_node publishes
FRICTION_PERIOD = 0.2  # s, as friction_node publishes
HM_FEEDBACK_EVERY = 10  # flow steps between HM updates to the crane, as flow_node publishes


def replay_hoist(record: ChargeRecord, plant: Plant, c: float, dt: float = 0.01,
                 initial_hm_mass: float | None = None, time_step: float = 1e-3) -> OfflineResult:
    """The whole twin in one process: the PyBullet crane driven by the record's hoist and
    trolley commands, friction terms from its tilt and HM (Eq. 2-10), the flow driven by
    its tilt (Eq. 11-15), compared with the load cells. Same objects and rates as the graph."""
    from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand  # noqa: PLC0415 - pybullet

    if record.hoist_time.size < 2:
        raise ValueError("the record has no hoist commands (crane/hoist_cmd) for hoist mode")
    m0 = initial_hm_from_cells(record, plant) if initial_hm_mass is None else initial_hm_mass
    tables = tables_for(plant)
    crane = plant.crane
    flow = AngleDrivenFlow(tables, c, m0 / plant.hm_density, plant.ladle.lip_radius, plant.gravity,
                           crane.min_tilt, crane.max_tilt, dt)
    times: list[float] = []
    masses: list[float] = []
    tilts: list[float] = []
    t0 = float(record.hoist_time[0])
    t_end = float(record.hoist_time[-1])
    with CraneModel(plant, time_step=time_step, hm_mass=m0) as model:
        k_cmd = 0
        n_states = 0
        next_friction = 0.0
        t = 0.0
        while t <= t_end - t0 + 1e-9:
            while k_cmd < record.hoist_time.size and record.hoist_time[k_cmd] - t0 <= t + 1e-9:
                model.set_command(DriveCommand(*(float(v) for v in record.hoist[k_cmd])))
                k_cmd += 1
            tilt = model.tilt()
            states, reason = flow.add_sample(t0 + t, tilt)
            if reason:
                raise ValueError(f"crane model tilt {tilt:.4f} rad at t={t:.2f} s refused by the flow: "
                                 f"{reason}")
            for s in states:
                n_states += 1
                times.append(s.time)
                masses.append(s.volume * plant.hm_density)
                tilts.append(s.tilt)
                if n_states % HM_FEEDBACK_EVERY == 0:
                    model.set_hm_mass(s.volume * plant.hm_density)
            if t >= next_friction - 1e-9:
                model.update_friction_from_loads()
                next_friction += FRICTION_PERIOD
            model.run_for(JOINT_STATE_PERIOD)
            t += JOINT_STATE_PERIOD
    time_arr, hm = np.array(times), np.array(masses)
    rate = np.zeros_like(hm)
    rate[1:] = -np.diff(hm) / np.maximum(np.diff(time_arr), 1e-12)
    curve = PourCurve(time_arr, np.array(tilts), hm, m0 - hm, rate, c, {})
    error = compare_curves(record.cells_time, measured_hm(record, plant), curve.time, curve.hm_mass,
                           m0, plant.ladle.empty_mass, c)
    return OfflineResult(curve, error, m0)


def calibrate_record(record: ChargeRecord, plant: Plant, dt: float = 0.01) -> ChargeCalibration:
    m0 = initial_hm_from_cells(record, plant)
    return calibrate_charge(lambda c: replay_angle(record, plant, c, dt, m0).error)


@dataclass(frozen=True)
class SetCalibration:
    """Tables 3-4 over a set of charges: per charge its calibration and its error at the mean c."""

    charges: dict[str, ChargeCalibration]
    mean_c: float
    at_mean_c: dict[str, ChargeError]


def calibrate_set(records: dict[str, ChargeRecord], plant: Plant, dt: float = 0.01) -> SetCalibration:
    cals = {name: calibrate_record(rec, plant, dt) for name, rec in records.items()}
    c_mean = mean_c(list(cals.values()))
    at_mean = {name: replay_angle(rec, plant, c_mean, dt).error for name, rec in records.items()}
    return SetCalibration(cals, c_mean, at_mean)
