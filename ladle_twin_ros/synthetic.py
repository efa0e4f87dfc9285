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
from ladle_twin_ros.core.pour import AngleSamples, simulate_angle_pour
from ladle_twin_ros.io.bag import BagWriter, msgtype, ros_header, typestore
from ladle_twin_ros.topics import ANGLE_TOPIC, CELLS_TOPIC, HOIST_TOPIC, resolve_topic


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


SAMPLE_CHARGES = (
    ChargeSpec("charge_1", 1, 0.30, 331500.0, (0, 10, 40, 300), (0, 0, 19, 88)),
    ChargeSpec("charge_2", 2, 0.40, 326000.0, (0, 10, 35, 180, 280), (0, 0, 20, 50, 88)),
    ChargeSpec("charge_3", 3, 0.25, 334000.0, (0, 10, 45, 300), (0, 0, 18, 89)),
)


def write_charge(spec: ChargeSpec, plant: Plant, folder: Path, namespace: str = "") -> Path:
    """Make ``folder/<name>`` (an MCAP bag, topics resolved in ``namespace`` as a ROS 2 recorder
    stores them: ``/crane/load_cells``) and ``folder/<name>.truth.json``."""
    rng = np.random.default_rng(spec.seed)
    tables = tables_for(plant)
    geometry = LadleGeometry(plant.ladle)
    loads = LoadModel(plant, geometry)
    duration = spec.knots_s[-1]
    fine_t = np.arange(0.0, duration + 1e-9, 0.1)
    true_tilt = np.radians(np.interp(fine_t, spec.knots_s, spec.knots_deg))
    truth = simulate_angle_pour(tables, AngleSamples(fine_t, true_tilt), spec.c, spec.hm_mass,
                                plant.hm_density, plant.ladle.lip_radius, plant.gravity, dt=0.01)
    g = plant.gravity
    plc_t = np.arange(0.0, duration + 1e-9, spec.plc_period_s)
    tilt_plc = np.interp(plc_t, fine_t, true_tilt)
    hm_plc = np.interp(plc_t, truth.time, truth.hm_mass)
    sway = spec.sway_kg * np.sin(2 * math.pi * spec.sway_hz * plc_t) * np.exp(-plc_t / 60.0)
    commands = commands_from_tilt(plc_t, tilt_plc, plant)
    angle_t = np.arange(0.0, duration + 1e-9, spec.angle_period_s)
    angle_meas = np.interp(angle_t, fine_t, true_tilt) + np.radians(
        rng.normal(0.0, spec.angle_noise_deg, angle_t.size))

    store = typestore()
    cells_t, hoist_t, angle_tt = (store.types[msgtype(n)]
                                  for n in ("LoadCells", "HoistCommand", "LadleAngle"))
    path = folder / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    events: list[tuple[float, str, str, Any]] = []
    for k, t in enumerate(plc_t.tolist()):
        f = loads.loads(float(tilt_plc[k]), float(hm_plc[k]) / plant.hm_density)
        main = 2 * f.main_hook_force / g + plant.crane.main_hook_mass + 0.6 * sway[k]
        aux = max(f.aux_hook_force, 0.0) / g + plant.crane.aux_hook_mass + 0.4 * sway[k]
        main += rng.normal(0.0, spec.cell_noise_kg)
        aux += rng.normal(0.0, spec.cell_noise_kg)
        h = ros_header(t, "crane")
        events.append((t, CELLS_TOPIC, msgtype("LoadCells"),
                       cells_t(header=h, main_hoist_kg=float(main), aux_hoist_kg=float(aux))))
        events.append((t, HOIST_TOPIC, msgtype("HoistCommand"), hoist_t(
            header=h, main_hoist_rpm=float(commands.main_hoist_rpm[k]),
            aux_hoist_rpm=float(commands.aux_hoist_rpm[k]),
            main_trolley_speed=float(commands.main_trolley_speed[k]),
            aux_trolley_speed=float(commands.aux_trolley_speed[k]))))
    for t, a in zip(angle_t.tolist(), angle_meas.tolist(), strict=True):
        h = ros_header(t, "ladle")
        events.append((t, ANGLE_TOPIC, msgtype("LadleAngle"), angle_tt(header=h, angle=a, source="video")))
    events.sort(key=lambda e: (e[0], e[1]))
    if path.exists():
        raise FileExistsError(f"{path} exists: remove it first")
    with BagWriter(path) as writer:
        for t, topic, typ, msg in events:
            writer.write(resolve_topic(topic, namespace), typ, round(t * 1e9), msg)
    every_s = 1.0
    idx = np.searchsorted(truth.time, np.arange(0.0, duration + 1e-9, every_s))
    idx = np.minimum(idx, truth.time.size - 1)
    (folder / f"{spec.name}.truth.json").write_text(json.dumps({
        "spec": asdict(spec),
        "note": "ground truth of a synthetic charge (ladle_twin_ros.synthetic)",
        "true_c": spec.c,
        "hm_mass_kg": spec.hm_mass,
        "time_s": truth.time[idx].round(3).tolist(),
        "hm_mass_curve_kg": truth.hm_mass[idx].round(1).tolist(),
        "tilt_deg": np.degrees(truth.tilt[idx]).round(4).tolist(),
    }, indent=1) + "\n")
    return path
