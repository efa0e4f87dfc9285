"""In-process, deterministic offline replay and calibration over the same core objects
the nodes use (no rclpy, no DDS): angle-driven mode (the paper's Sect. 4.3 validation).
Steps, rates and the weighing window are the nodes' (:class:`~ladle_twin_ros.params.TwinParams`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ladle_twin_ros.core.calibration import (
    AnglePour,
    ChargeCalibration,
    OfflineResult,
    calibrate_charge,
    mean_c,
)
from ladle_twin_ros.core.charges import Charge, ChargeTracker, charge_limits
from ladle_twin_ros.core.comparison import (
    ChargeError,
    ChargeWeigher,
    compare_curves,
)
from ladle_twin_ros.core.flow_estimator import (
    EstimatorOutput,
    EstimatorSettings,
    FlowEstimate,
    ShiftEstimator,
)
from ladle_twin_ros.core.ladle_geometry import charge_capacity, tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve, clean_angle_samples, simulate_angle_pour
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.params import DEFAULTS, FlowParams, TwinParams
from ladle_twin_ros.topics import ANGLE_TOPIC

# a bag's tilts outside the crane's range, at most (a few bad samples are dropped and counted)
TILTS_OUTSIDE_ALLOWED = 0.1


def weigh_cells(record: ChargeRecord, plant: Plant,
                window: float = DEFAULTS.flow_node.weigh_window) -> tuple[float, float]:
    """The charge's HM mass and the stamp its weighing began: the median of the load cells over
    the record's first ``window`` s, or over the first later window that can be a full ladle, as
    the flow node weighs (:class:`~ladle_twin_ros.core.comparison.ChargeWeigher`). Raises
    InputError when none can."""
    capacity = charge_capacity(plant)
    weigher = ChargeWeigher(window, capacity, plant.charge_limits.weigh_spread * capacity)
    try:
        mass = weigher.weigh(record.cells_time, record.measured_hm(plant))
    except ValueError as exc:
        raise InputError(f"the load cells' first {window:g} s {exc}, nor any later {window:g} s: not a full "
                         "ladle of this plant (check the bag, and --plant)") from None
    assert weigher.start is not None
    return mass, weigher.start


def initial_hm_from_cells(record: ChargeRecord, plant: Plant,
                          window: float = DEFAULTS.flow_node.weigh_window) -> float:
    """The charge's HM mass, weighed (:func:`weigh_cells`)."""
    return weigh_cells(record, plant, window)[0]


def check_charge(record: ChargeRecord, plant: Plant, flow: FlowParams) -> None:
    """The rules a charge must pass before any replay (live: before its nodes start): the charge
    weighs as a full ladle, every load cell sample weighs more than nothing (a gross mass <= 0
    cannot be compared), and in angle mode 2 tilt samples remain after the cleaning (range,
    order). Raises ValueError."""
    if record.joined_hm_mass is None:  # joined mid-pour: weighed where it stood
        initial_hm_from_cells(record, plant, flow.weigh_window)
    gross = record.measured_hm(plant) + plant.ladle.empty_mass
    if np.any(gross <= 0.0):
        k = int(np.argmax(gross <= 0.0))
        raise InputError(f"{int(np.sum(gross <= 0.0))} load cell samples weigh a gross mass <= 0 (first at "
                         f"t = {record.cells_time[k]:.1f} s: {gross[k]:.0f} kg): no ladle on these hooks, or "
                         "the cells are not this plant's (check the bag, and --plant)")
    check_tilts(record, plant, flow)


def check_tilts(record: ChargeRecord, plant: Plant, flow: FlowParams) -> None:
    """In angle mode, 2 tilt samples remain after the cleaning (range, order): what a whole bag
    played into the graph must pass (its hooks-only stretches are compared with nothing)."""
    if flow.mode == "angle":
        _check_tilt_range(record, plant)
        clean_angle_samples(record.angle_time, record.angle, plant.crane.min_tilt, plant.crane.max_tilt)


def _check_tilt_range(record: ChargeRecord, plant: Plant) -> None:
    """Most tilts inside the crane's range: a tilt recorded in another unit (degrees) is refused
    as that, not later as a pour the load cells never show."""
    tilt = record.angle[np.isfinite(record.angle)]
    lo, hi = plant.crane.min_tilt, plant.crane.max_tilt
    outside = int(np.sum((tilt < lo) | (tilt > hi)))
    if outside > TILTS_OUTSIDE_ALLOWED * max(tilt.size, 1):
        most = float(np.max(np.abs(tilt)))
        unit = " (in degrees? the contract is radians, REP-103)" if 2.0 * math.pi < most <= 360.0 else ""
        raise InputError(f"{outside} of {tilt.size} tilt samples ({ANGLE_TOPIC}) lie outside the crane's "
                         f"range [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg, up to "
                         f"{np.max(tilt):.4g} rad{unit}: check the bag's tilt, and --plant")


def initial_hm(record: ChargeRecord, plant: Plant, flow: FlowParams, given: float | None = None) -> float:
    """The charge's HM mass: ``given``, else the flow's ``initial_hm_mass`` when > 0, else the HM
    left when a record joined mid-pour begins, else weighed."""
    if given is not None:
        return given
    if record.joined_hm_mass is not None and flow.initial_hm_mass <= 0.0:
        return record.joined_hm_mass
    if flow.initial_hm_mass > 0.0:
        return flow.initial_hm_mass
    return initial_hm_from_cells(record, plant, flow.weigh_window)


def split_charges(record: ChargeRecord, plant: Plant,
                  weigh_window: float = DEFAULTS.flow_node.weigh_window) -> list[tuple[Charge, ChargeRecord]]:
    """The charges of a record (a shift, or one charge), each with its samples from the ladle
    hooked to the set-down's fall, the ladle set down or the next one hooked (what the twin
    compares; :class:`~ladle_twin_ros.core.charges.
    ChargeTracker` over the load cells and the tilt, in stamp order, with the plant's thresholds
    and the flow's ``weigh_window``), and the identity of its ladle (core.ladles)."""
    limits = charge_limits(plant, weigh_window)
    tracker = ChargeTracker(plant.ladle.empty_mass, charge_capacity(plant), limits)
    hm = record.measured_hm(plant)
    events = sorted([(float(t), 0, float(a)) for t, a in zip(record.angle_time, record.angle, strict=True)]
                    + [(float(t), 1, float(m)) for t, m in zip(record.cells_time, hm, strict=True)])
    for t, kind, value in events:
        if kind == 0:
            tracker.add_tilt(t, value)
        else:
            tracker.add_cells(t, value)
    end = events[-1][0] if events else 0.0
    tracker.finish(end)
    out = []
    for charge in tracker.charges:
        assert charge.ended_at is not None
        # the last charge keeps the stream's last sample
        stop = charge.ended_at if charge.end_reason != "the stream ended" else math.inf
        if charge.setting_down_at is not None:
            stop = charge.setting_down_at
        part = record.between(charge.hooked_at, stop)
        part = dataclasses.replace(part, ladle=record.identities.of_charge(charge))
        out.append((charge, _followed(charge, part)))
    return out


def checked_charges(record: ChargeRecord, bag: Path, plant: Plant,
                    flow: FlowParams) -> list[tuple[Charge | None, ChargeRecord]]:
    """The charges of a bag's record (one with no pour found: the whole record), each checked
    for what a replay needs; the error names the bag, and the charge when there are several."""
    charges: list[tuple[Charge | None, ChargeRecord]] = [*split_charges(record, plant, flow.weigh_window)]
    if not charges:  # no pour found: the whole record, its ladle the one named by its first weighing
        t0 = float(record.cells_time[0]) if record.cells_time.size else 0.0
        whole = dataclasses.replace(record, ladle=record.identities.pick(-math.inf, t0, math.inf))
        charges = [(None, whole)]
    for charge, part in charges:
        try:
            check_charge(part, plant, flow)
        except InputError as exc:
            where = f" charge {charge.charge_id}" if charge is not None and len(charges) > 1 else ""
            raise InputError(f"{bag}{where}: {exc}") from None
    return charges


def _followed(charge: Charge, part: ChargeRecord) -> ChargeRecord:
    """What the twin follows of a charge: all of it, or one joined mid-pour from its weighing on,
    the tilt interpolated there (as the flow starts it), with the HM left then."""
    at = charge.weighed_at
    if not charge.joined or at is None or charge.initial_hm_mass is None:
        return part
    later = part.between(at, math.inf)
    before, after = part.angle_time < at, part.angle_time > at
    if before.any() and after.any():
        tilt = float(np.interp(at, part.angle_time, part.angle))
        later = dataclasses.replace(later, angle_time=np.concatenate([[at], part.angle_time[after]]),
                                    angle=np.concatenate([[tilt], part.angle[after]]))
    return dataclasses.replace(later, joined_hm_mass=charge.initial_hm_mass)


def charge_times(charge: Charge | None, part: ChargeRecord) -> tuple[float, float]:
    """(start, end) of a charge in stamp time, s: its ladle hooked, and set down or the next one
    hooked (the stream's last load cell sample when it ended on it); ``charge`` None: the record's."""
    start = charge.hooked_at if charge is not None else float(part.cells_time[0])
    ended = charge is not None and charge.ended_at is not None and charge.end_reason != "the stream ended"
    end = charge.ended_at if ended and charge is not None and charge.ended_at is not None \
        else float(part.cells_time[-1])
    return float(start), float(end)


def replay_angle(record: ChargeRecord, plant: Plant, c: float, flow: FlowParams = DEFAULTS.flow_node,
                 initial_hm_mass: float | None = None) -> OfflineResult:
    """Drive the flow model with the record's tilt samples; compare with its load cells."""
    return angle_charge(record, plant, flow, initial_hm_mass).at(c)


def angle_charge(record: ChargeRecord, plant: Plant, flow: FlowParams = DEFAULTS.flow_node,
                 initial_hm_mass: float | None = None) -> AnglePour:
    """The record's angle-driven pour (:class:`AnglePour`), from its HM (:func:`initial_hm`)."""
    return AnglePour(record.angle_time, record.angle, record.cells_time, record.measured_hm(plant),
                     initial_hm(record, plant, flow, initial_hm_mass), plant, flow.integration_step)


def replay_hoist(record: ChargeRecord, plant: Plant, c: float, params: TwinParams = DEFAULTS,
                 initial_hm_mass: float | None = None) -> OfflineResult:
    """The whole twin in one process, as the DDS graph runs it (:mod:`ladle_twin_ros.offline.hoist`):
    the PyBullet crane driven by the record's hoist and trolley commands, the flow driven by its
    tilt (Eq. 11-15), friction terms from its tilt and HM (Eq. 2-10), compared with the load
    cells: the record's first charge."""
    return replay_hoist_charges(record, [(None, record)], plant, c, params, initial_hm_mass)[0]


def replay_hoist_charges(record: ChargeRecord, charges: Sequence[tuple[Charge | None, ChargeRecord]],
                         plant: Plant, c: float, params: TwinParams = DEFAULTS,
                         initial_hm_mass: float | None = None) -> list[OfflineResult]:
    """Hoist mode over the whole ``record`` (one crane through the day, as live), each of
    ``charges`` (:func:`split_charges`; None: the first the flow followed) compared with its
    part's load cells."""
    from ladle_twin_ros.offline.hoist import run_hoist  # noqa: PLC0415 - pybullet

    if record.hoist_time.size < 2:
        raise InputError("the record has no hoist commands (crane/hoist_cmd) for hoist mode")
    run = run_hoist(record, plant, c, params, initial_hm_mass)
    refused = [detail for reason, detail in run.rejections if reason == "tilt_out_of_range"]
    if refused:
        raise InputError(f"crane model tilts refused by the flow ({len(refused)}), the first: {refused[0]}")
    results = []
    for charge, part in charges:
        followed = run.charges[0] if charge is None and run.charges else \
            run.charge_hooked_at(charge.hooked_at) if charge is not None else None
        outputs = run.outputs.get(followed.charge_id, []) if followed is not None else []
        if not outputs:
            where = "the record" if charge is None else f"the charge hooked at t = {charge.hooked_at:.1f} s"
            raise InputError(f"the twin's flow never poured {where} in hoist mode (not weighed?)")
        time_arr = np.array([o.state.time for o in outputs])
        hm = np.array([o.state.volume * plant.hm_density for o in outputs])
        m0 = outputs[0].initial_hm_mass
        rate = np.zeros_like(hm)
        rate[1:] = -np.diff(hm) / np.maximum(np.diff(time_arr), 1e-12)
        curve = PourCurve(time_arr, np.array([o.state.tilt for o in outputs]), hm, m0 - hm, rate, c, {})
        error = compare_curves(part.cells_time, part.measured_hm(plant), curve.time, curve.hm_mass,
                               m0, plant.ladle.empty_mass, c)
        results.append(OfflineResult(curve, error, m0))
    return results


def calibrate_record(record: ChargeRecord, plant: Plant,
                     flow: FlowParams = DEFAULTS.flow_node) -> ChargeCalibration:
    return calibrate_charge(angle_charge(record, plant, flow).error)


@dataclass(frozen=True)
class SetCalibration:
    """Tables 3-4 over a set of charges: per charge its calibration and its error at the mean c."""

    charges: dict[str, ChargeCalibration]
    mean_c: float
    at_mean_c: dict[str, ChargeError]


def calibrate_set(records: dict[str, ChargeRecord], plant: Plant, flow: FlowParams = DEFAULTS.flow_node,
                  each: Callable[[int], None] | None = None) -> SetCalibration:
    """Each charge's calibration (``each`` is told how many are done), the set's mean c and the
    errors at it."""
    cals = {}
    for name, rec in records.items():
        cals[name] = calibrate_record(rec, plant, flow)
        if each is not None:
            each(len(cals))
    c_mean = mean_c(list(cals.values()))
    at_mean = {name: replay_angle(rec, plant, c_mean, flow).error for name, rec in records.items()}
    return SetCalibration(cals, c_mean, at_mean)


@dataclass(frozen=True)
class EstimationResult:
    """The online estimate of c over one charge, as a live estimator would have given it."""

    estimates: list[FlowEstimate]
    c_estimate_at: dict[float, float]  # the estimate when that fraction of the charge was poured
    prediction_error_percent_30s: float  # mean |predicted - measured| HM 30 s ahead, % of the charge
    adaptive: OfflineResult  # the twin following the estimate (its c the latest at each step)
    initial_hm_mass: float


POURED_MARKS = (0.25, 0.5, 0.75)


def estimate_charge(record: ChargeRecord, plant: Plant, flow: FlowParams = DEFAULTS.flow_node,
                    settings: EstimatorSettings | None = None, predict_every: int = 5) -> EstimationResult:
    """The record's first charge through a :class:`ShiftEstimator` (its tilts and load cells by
    stamp; what a live estimator node gives for the same samples), a prediction with every
    ``predict_every``-th estimate (the ones the node publishes; 0: none), each 30 s prediction made
    while pouring scored against the load cells 30 s on; c at 25/50/75 % poured from the
    published estimates (all, with none); and the twin following the estimate."""
    c0 = flow.coefficient(plant.flow_resistance_coefficient)
    shift = ShiftEstimator(tables_for(plant), plant, charge_limits(plant, flow.weigh_window),
                           settings or EstimatorSettings(c0=c0), predict_every)
    measured = record.measured_hm(plant)
    events = sorted([(float(t), 0, float(a)) for t, a in zip(record.angle_time, record.angle, strict=True)]
                    + [(float(t), 1, float(m)) for t, m in zip(record.cells_time, measured, strict=True)])
    outputs: list[EstimatorOutput] = []
    for t, kind, value in events:
        outputs += shift.add_tilt(t, value) if kind == 0 else shift.add_cells(t, value)
    if not outputs:
        raise InputError("no charge weighed, or no load cell sample after its first tilt: "
                         "nothing to estimate")
    first = outputs[0].charge_id
    estimates = [o.estimate for o in outputs if o.charge_id == first]
    m0 = outputs[0].initial_hm_mass
    # c at the marks from the estimates a node publishes (those with a prediction), or all
    published = [e for e in estimates if e.prediction is not None] if predict_every else estimates
    marks = poured_marks([(e.poured_fraction, e.c) for e in published])
    predicted = [(e.time, e.prediction.hm_in_30s) for e in estimates
                 if e.prediction is not None and e.pouring]
    stamps = np.array([e.time for e in estimates])
    schedule = (stamps, np.array([e.c for e in estimates]))
    # the twin following the estimate takes its tilt offset too (0 unless estimated)
    offset = np.interp(record.angle_time, stamps, [e.tilt_offset for e in estimates])
    samples = clean_angle_samples(record.angle_time, record.angle + offset, plant.crane.min_tilt,
                                  plant.crane.max_tilt)
    curve = simulate_angle_pour(tables_for(plant), samples, c0, m0, plant.hm_density, plant.ladle.lip_radius,
                                plant.gravity, dt=flow.integration_step, c_schedule=schedule)
    error = compare_curves(record.cells_time, measured, curve.time, curve.hm_mass, m0, plant.ladle.empty_mass,
                           c0)
    return EstimationResult(estimates, marks, prediction_error_percent(predicted, record, plant, m0),
                            OfflineResult(curve, error, m0), m0)


def poured_marks(estimates: list[tuple[float, float]]) -> dict[float, float]:
    """The first estimate of c, of (poured fraction, c) in stamp order, at each of POURED_MARKS."""
    marks: dict[float, float] = {}
    for fraction, c in estimates:
        for f in POURED_MARKS:
            if f not in marks and fraction >= f:
                marks[f] = c
    return marks


def prediction_error_percent(predicted: list[tuple[float, float]], record: ChargeRecord, plant: Plant,
                             initial_hm_mass: float) -> float:
    """Mean |predicted - measured| HM 30 s on, % of the charge, of (stamp, HM predicted 30 s on)
    made while pouring, against the record's load cells (NaN: none to score)."""
    end = float(record.cells_time[-1])
    measured = record.measured_hm(plant)
    errors = [abs(hm - float(np.interp(t + 30.0, record.cells_time, measured))) for t, hm in predicted
              if t + 30.0 <= end]
    return float(np.mean(errors)) / initial_hm_mass * 100.0 if errors else math.nan
