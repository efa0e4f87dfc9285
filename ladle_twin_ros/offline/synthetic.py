"""Seeded synthetic charges of the reference plant, written as rosbag2 MCAP bags.

A charge is made from a true tilt trajectory and a true c: the angle-driven
flow model gives the true HM curve; the quasi-static joint loads (Eq. 5-9)
split the weight between the hoists; the load cells add sway (a decaying
vertical bounce) and noise; the ladle angle is "read from video" every 2 s
with noise; the hoist commands follow the true tilt (vertical ropes).
The ground truth goes beside the bag as JSON. ``tools/make_sample_bags.py``
makes the shipped ``bags/`` with this module.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ladle_twin_ros.core.kinematics import commands_from_tilt
from ladle_twin_ros.core.ladle_geometry import LadleGeometry, tables_for
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import AngleSamples, PourCurve, simulate_angle_pour
from ladle_twin_ros.io.bag import BagWriter, msgtype, ros_header, typestore
from ladle_twin_ros.topics import ANGLE_TOPIC, CELLS_TOPIC, HOIST_TOPIC, LADLE_ID_TOPIC, resolve_topic


@dataclass(frozen=True)
class ChargeSpec:
    name: str
    seed: int
    c: float  # true flow resistance coefficient
    hm_mass: float  # kg
    knots_s: tuple[float, ...]  # true tilt trajectory, piecewise linear
    knots_deg: tuple[float, ...]
    angle_period_s: float = 2.0  # video frames read every 2 s (paper Sect. 4.3)
    angle_noise_deg: float = 0.3
    plc_period_s: float = 0.1  # load cells and hoist commands at 10 Hz
    cell_noise_kg: float = 300.0
    sway_kg: float = 1500.0  # initial amplitude of the vertical bounce, decays over 60 s
    sway_hz: float = 0.3
    lift_s: float = 0.0  # s the load cells take the ladle's weight before t = 0 (0: hooked full)
    set_down_s: float = 0.0  # s the ladle's weight leaves the load cells after the last knot (0: kept)
    # c at the last knot, linear in time from ``c`` at t = 0 (skull or slag on the lip); None: c throughout
    c_end: float | None = None
    # the plant's ladle tracking (crane/ladle_id): the ladle and heat, said at the hook and then
    # every ``ladle_id_every_s`` s (0: once); "": none
    ladle_id: str = ""
    heat_id: str = ""
    ladle_id_every_s: float = 30.0
    start_s: float = 0.0  # s of the plant's clock at the bag's first sample (a campaign's charges apart)


SAMPLE_CHARGES = (
    ChargeSpec("charge_1", 1, 0.30, 331500.0, (0, 10, 40, 300), (0, 0, 19, 88), ladle_id="L04",
               heat_id="H26-4711", ladle_id_every_s=0.0),
    ChargeSpec("charge_2", 2, 0.40, 326000.0, (0, 10, 35, 180, 280), (0, 0, 20, 50, 88), ladle_id="L07",
               heat_id="H26-4712"),
    ChargeSpec("charge_3", 3, 0.25, 334000.0, (0, 10, 45, 300), (0, 0, 18, 89), ladle_id="L04",
               heat_id="H26-4715"),
)


Event = tuple[float, str, str, Any]  # (stamp s, contract topic, message type, message)


def _type(name: str) -> Any:
    return typestore().types[msgtype(name)]


def _plc_events(t: float, main_kg: float, aux_kg: float,
                rpm: tuple[float, float, float, float]) -> list[Event]:
    """The PLC's sample at ``t``: the load cells and the hoist commands."""
    h = ros_header(t, "crane")
    return [(t, CELLS_TOPIC, msgtype("LoadCells"), _type("LoadCells")(header=h, main_hoist_kg=float(main_kg),
                                                                    aux_hoist_kg=float(aux_kg))),
            (t, HOIST_TOPIC, msgtype("HoistCommand"), _type("HoistCommand")(
                header=h, main_hoist_rpm=rpm[0], aux_hoist_rpm=rpm[1], main_trolley_speed=rpm[2],
                aux_trolley_speed=rpm[3]))]


def _charge_events(spec: ChargeSpec, plant: Plant) -> tuple[list[Event], PourCurve]:
    """The inputs of one charge (from ``-spec.lift_s`` to its last knot + ``spec.set_down_s``)
    and its true HM curve."""
    rng = np.random.default_rng(spec.seed)
    tables = tables_for(plant)
    geometry = LadleGeometry(plant.ladle)
    loads = LoadModel(plant, geometry)
    duration = spec.knots_s[-1]
    fine_t = np.arange(0.0, duration + 1e-9, 0.1)
    true_tilt = np.radians(np.interp(fine_t, spec.knots_s, spec.knots_deg))
    truth = simulate_angle_pour(tables, AngleSamples(fine_t, true_tilt), spec.c, spec.hm_mass,
                                plant.hm_density, plant.ladle.lip_radius, plant.gravity, dt=0.01,
                                c_schedule=None if spec.c_end is None else
                                (np.array([0.0, duration]), np.array([spec.c, spec.c_end])))
    g = plant.gravity
    plc_t = np.arange(0.0, duration + 1e-9, spec.plc_period_s)
    tilt_plc = np.interp(plc_t, fine_t, true_tilt)
    hm_plc = np.interp(plc_t, truth.time, truth.hm_mass)
    sway = spec.sway_kg * np.sin(2 * math.pi * spec.sway_hz * plc_t) * np.exp(-plc_t / 60.0)
    commands = commands_from_tilt(plc_t, tilt_plc, plant)
    angle_t = np.arange(0.0, duration + 1e-9, spec.angle_period_s)
    angle_meas = np.interp(angle_t, fine_t, true_tilt) + np.radians(
        rng.normal(0.0, spec.angle_noise_deg, angle_t.size))

    events: list[Event] = []
    ladle_loads = []  # (main, aux) kg the ladle puts on the hooks at each PLC sample
    for k in range(plc_t.size):
        f = loads.loads(float(tilt_plc[k]), float(hm_plc[k]) / plant.hm_density)
        ladle_loads.append((2 * f.main_hook_force / g + 0.6 * sway[k],
                            max(f.aux_hook_force, 0.0) / g + 0.4 * sway[k]))
    # the ladle's weight coming onto the hooks before t = 0 and leaving them after the last knot,
    # the ropes still (the crane lifts or lowers it on the main hoist, slowly)
    period = spec.plc_period_s
    lift = [(-spec.lift_s + j * period, j * period / spec.lift_s, 0)
            for j in range(round(spec.lift_s / period))]
    down = [(duration + j * period, 1.0 - j * period / spec.set_down_s, plc_t.size - 1)
            for j in range(1, round(spec.set_down_s / period) + 1)]
    plc = lift + [(float(t), 1.0, k) for k, t in enumerate(plc_t.tolist())] + down
    for t, share, k in plc:
        main, aux = ladle_loads[k]
        rpm = (0.0, 0.0, 0.0, 0.0) if share < 1.0 else (
            float(commands.main_hoist_rpm[k]), float(commands.aux_hoist_rpm[k]),
            float(commands.main_trolley_speed[k]), float(commands.aux_trolley_speed[k]))
        noisy_main = share * main + plant.crane.main_hook_mass + rng.normal(0.0, spec.cell_noise_kg)
        noisy_aux = share * aux + plant.crane.aux_hook_mass + rng.normal(0.0, spec.cell_noise_kg)
        events += _plc_events(t, noisy_main, noisy_aux, rpm)
    for t, a in zip(angle_t.tolist(), angle_meas.tolist(), strict=True):
        events.append((t, ANGLE_TOPIC, msgtype("LadleAngle"), _type("LadleAngle")(
            header=ros_header(t, "ladle"), angle=a, source="video")))
    if spec.ladle_id:  # at the hook (the first sample), then again and again
        every = spec.ladle_id_every_s or math.inf
        t = -spec.lift_s
        while t <= duration + spec.set_down_s:
            events.append((t, LADLE_ID_TOPIC, msgtype("LadleIdentity"), _type("LadleIdentity")(
                header=ros_header(t, "crane"), ladle_id=spec.ladle_id, heat_id=spec.heat_id)))
            t += every
    return events, truth


def _write(folder: Path, name: str, events: list[Event], namespace: str) -> Path:
    path = folder / name
    if path.exists():
        raise FileExistsError(f"{path} exists: remove it first")
    folder.mkdir(parents=True, exist_ok=True)
    events.sort(key=lambda e: (e[0], e[1]))
    with BagWriter(path) as writer:
        for t, topic, typ, msg in events:
            writer.write(resolve_topic(topic, namespace), typ, round(t * 1e9), msg)
    return path


def write_charge(spec: ChargeSpec, plant: Plant, folder: Path, namespace: str = "") -> Path:
    """Make ``folder/<name>`` (an MCAP bag, topics resolved in ``namespace`` as a ROS 2 recorder
    stores them: ``/crane/load_cells``) and ``folder/<name>.truth.json``."""
    events, truth = _charge_events(spec, plant)
    offset = spec.lift_s + spec.start_s  # the bag begins with the lift (a log time is never negative)
    if offset:
        events = [(t + offset, topic, typ, _restamped(msg, t + offset)) for t, topic, typ, msg in events]
    path = _write(folder, spec.name, events, namespace)
    duration = spec.knots_s[-1]
    every_s = 1.0
    idx = np.searchsorted(truth.time, np.arange(0.0, duration + 1e-9, every_s))
    idx = np.minimum(idx, truth.time.size - 1)
    (folder / f"{spec.name}.truth.json").write_text(json.dumps({
        "spec": asdict(spec),
        "note": "ground truth of a synthetic charge (ladle_twin_ros.offline.synthetic)",
        "true_c": spec.c,
        "hm_mass_kg": spec.hm_mass,
        **({"offset_s": offset} if offset else {}),  # where the knots' t = 0 lies in the bag
        "time_s": truth.time[idx].round(3).tolist(),
        "hm_mass_curve_kg": truth.hm_mass[idx].round(1).tolist(),
        "tilt_deg": np.degrees(truth.tilt[idx]).round(4).tolist(),
    }, indent=1) + "\n")
    return path


@dataclass(frozen=True)
class ShiftSpec:
    """A crane's shift: charges one after the other. ``hooks_only_s[k]`` is what follows charge k:
    > 0, its ladle set down (its ``set_down_s``) and the hooks empty that long before the next
    ladle is lifted (its ``lift_s``); 0, the next ladle's first sample at once (a splice)."""

    name: str
    seed: int  # of the hooks-only stretches' noise (each charge has its own seed)
    charges: tuple[ChargeSpec, ...]
    hooks_only_s: tuple[float, ...]  # one per charge
    cell_noise_kg: float = 300.0


SHIFT_1 = ShiftSpec("shift_1", 100, (
    ChargeSpec("shift_1_charge_1", 11, 0.30, 331000.0, (0, 10, 40, 170, 190, 200), (0, 0, 19, 88, 0, 0),
               lift_s=4.0, set_down_s=4.0, ladle_id="L02", heat_id="H26-4801"),
    ChargeSpec("shift_1_charge_2", 12, 0.40, 318000.0, (0, 10, 35, 120, 160, 180, 195),
               (0, 0, 20, 50, 88, 0, 0), lift_s=4.0, set_down_s=4.0, ladle_id="L05", heat_id="H26-4802"),
    ChargeSpec("shift_1_charge_3", 13, 0.25, 334000.0, (0, 10, 45, 190), (0, 0, 18, 89), lift_s=4.0,
               ladle_id="L04", heat_id="H26-4803"),
    ChargeSpec("shift_1_charge_4", 14, 0.35, 325000.0, (0, 10, 40, 170, 190, 200), (0, 0, 19, 88, 0, 0),
               set_down_s=4.0, ladle_id="L07", heat_id="H26-4804", ladle_id_every_s=0.0),
), hooks_only_s=(40.0, 30.0, 0.0, 10.0))


def write_shift(spec: ShiftSpec, plant: Plant, folder: Path, namespace: str = "") -> Path:
    """Make ``folder/<name>`` (one MCAP bag, the charges of ``spec`` back to back, each with the
    samples :func:`write_charge` makes for it, shifted in time) and ``folder/<name>.truth.json``
    (per charge its c, mass and where it lies in the bag)."""
    rng = np.random.default_rng(spec.seed)
    events: list[Event] = []
    truth: list[dict[str, Any]] = []
    period = spec.charges[0].plc_period_s
    t = 0.0  # where the next ladle's first sample goes
    for charge, hooks_only in zip(spec.charges, spec.hooks_only_s, strict=True):
        offset = t + charge.lift_s
        own, _ = _charge_events(charge, plant)
        events += [(s + offset, topic, typ, _restamped(msg, s + offset)) for s, topic, typ, msg in own]
        end = offset + charge.knots_s[-1] + charge.set_down_s
        truth.append({"name": charge.name, "true_c": charge.c, "hm_mass_kg": charge.hm_mass,
                      "offset_s": round(offset, 6), "lift_start_s": round(t, 6),
                      "set_down_end_s": round(end, 6), "then_hooks_only_s": hooks_only})
        for k in range(1, round(hooks_only / period) + 1):
            main = plant.crane.main_hook_mass + rng.normal(0.0, spec.cell_noise_kg)
            aux = plant.crane.aux_hook_mass + rng.normal(0.0, spec.cell_noise_kg)
            events += _plc_events(end + k * period, main, aux, (0.0, 0.0, 0.0, 0.0))
        t = end + hooks_only + period
    path = _write(folder, spec.name, events, namespace)
    (folder / f"{spec.name}.truth.json").write_text(json.dumps({
        "note": "ground truth of a synthetic shift (ladle_twin_ros.offline.synthetic.write_shift); each "
                "charge is the samples write_charge makes for it, offset_s later",
        "charges": truth, "spec": asdict(spec)}, indent=1) + "\n")
    return path


def _restamped(msg: Any, t: float) -> Any:
    msg.header = ros_header(t, msg.header.frame_id)
    return msg


def ladle_campaign(ladle_id: str, c_first: float, c_last: float, charges: int, seed: int = 0,
                   start_s: float = 1.8e9, every_s: float = 4.0 * 3600.0) -> list[ChargeSpec]:
    """A ladle's campaign: ``charges`` charges ``every_s`` apart from ``start_s`` (s of the
    plant's clock), its c falling linearly from ``c_first`` to ``c_last`` (skull building up on
    the lip), each charge of its own mass, tilt profile and noise (seeded)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(charges):
        c = c_first + (c_last - c_first) * k / max(charges - 1, 1)
        hold, fast, slow = rng.uniform(8.0, 14.0), rng.uniform(25.0, 45.0), rng.uniform(100.0, 180.0)
        knots_s = (0.0, hold, hold + fast, hold + fast + slow)
        knots_deg = (0.0, 0.0, float(rng.uniform(17.0, 22.0)), float(rng.uniform(86.0, 90.0)))
        out.append(ChargeSpec(f"{ladle_id}_{k + 1:02d}", seed * 1000 + k, round(c, 6),
                              float(rng.uniform(322e3, 336e3)), knots_s, knots_deg,
                              angle_noise_deg=float(rng.uniform(0.2, 0.4)),
                              cell_noise_kg=float(rng.uniform(200, 400)), lift_s=4.0, set_down_s=4.0,
                              ladle_id=ladle_id, heat_id=f"H{seed:02d}{k + 1:03d}",
                              start_s=start_s + k * every_s))
    return out
