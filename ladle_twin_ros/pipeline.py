"""In-process, deterministic offline replay and calibration over the same core objects
the nodes use (no rclpy, no DDS): angle-driven mode (the paper's Sect. 4.3 validation)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np

from ladle_twin_ros.core.calibration import ChargeCalibration, calibrate_charge
from ladle_twin_ros.core.comparison import ChargeError, compare_curves, measured_hm_mass
from ladle_twin_ros.core.ladle_geometry import LadleGeometry, LadleTables
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve, clean_angle_samples, simulate_angle_pour
from ladle_twin_ros.io.charge import ChargeRecord

TABLE_STEP = math.radians(0.1)
INITIAL_WINDOW_S = 5.0


@cache
def _tables_for(plant: Plant) -> LadleTables:
    return LadleGeometry(plant.ladle).tables(plant.crane.min_tilt, plant.crane.max_tilt, TABLE_STEP)


def tables_for(plant: Plant) -> LadleTables:
    """The plant's V_lad / A_surf tables at 0.1 deg (cached per plant)."""
    return _tables_for(plant)


def measured_hm(record: ChargeRecord, plant: Plant) -> np.ndarray:
    return np.array([measured_hm_mass(m, a, plant)
                     for m, a in zip(record.main_hoist_kg, record.aux_hoist_kg, strict=True)])


def initial_hm_from_cells(record: ChargeRecord, plant: Plant) -> float:
    """The charge's HM mass: median of the load cells over the record's first 5 s."""
    if record.cells_time.size == 0:
        raise ValueError("the record has no load cell samples to weigh the charge")
    early = record.cells_time <= record.cells_time[0] + INITIAL_WINDOW_S
    return float(np.median(measured_hm(record, plant)[early]))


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


def calibrate_record(record: ChargeRecord, plant: Plant, dt: float = 0.01) -> ChargeCalibration:
    m0 = initial_hm_from_cells(record, plant)
    return calibrate_charge(lambda c: replay_angle(record, plant, c, dt, m0).error)
