"""A planned pour tried on the twin: the plan's commands as a bag, replayed in hoist mode (the
PyBullet crane with friction driving the flow), the twin's flow against the target. What
``ladle-twin pour-plan`` and ``bench/bench_pour_control.py`` run."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ladle_twin_ros.core.calibration import OfflineResult
from ladle_twin_ros.core.flow import AngleDrivenFlow
from ladle_twin_ros.core.flow_estimator import EstimatorSettings, FlowEstimator
from ladle_twin_ros.core.kinematics import aux_command_for_step
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour_control import (
    ControllerSettings,
    ControlOutput,
    ControlState,
    PourController,
    PourTarget,
)
from ladle_twin_ros.core.pour_plan import FlowTarget, PourPlan, plan_pour, rms_rate_error_percent
from ladle_twin_ros.core.validation import InputError, finite_or_none
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.pipeline import replay_hoist
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.params import DEFAULTS, TwinParams


@dataclass(frozen=True)
class PourTrial:
    plan: PourPlan
    twin: OfflineResult  # the twin's pour along the plan's commands
    target: FlowTarget
    bag: Path

    @property
    def rms_rate_error_percent(self) -> float:
        curve = self.twin.curve
        return rms_rate_error_percent(curve.time, curve.mass_flow_rate, self.target, self.plan.flow_start,
                                      self.plan.steady)

    @property
    def max_rate(self) -> float:
        return float(np.max(self.twin.curve.mass_flow_rate))

    @property
    def poured(self) -> float:
        return float(self.twin.curve.poured_mass[-1])

    def report(self) -> dict[str, object]:
        """``pour-plan --json``'s keys."""
        total = self.target.total
        return {"rms_rate_error_percent": finite_or_none(self.rms_rate_error_percent),
                "max_rate_kg_s": self.max_rate, "poured_kg": self.poured,
                "total_error_percent": (100.0 * (self.poured - total) / total) if total else None,
                "duration_s": float(self.plan.time[-1]), "flow_start_s": self.plan.flow_start,
                "steady_s": list(self.plan.steady), "planned_rms_rate_error_percent": finite_or_none(
                    rms_rate_error_percent(self.plan.time, self.plan.planned_rate, self.target,
                                           self.plan.flow_start, self.plan.steady)),
                "unmet": list(self.plan.unmet), "bag": str(self.bag)}


def try_pour(plant: Plant, hm_mass: float, c: float, target: FlowTarget, out: Path,
             plant_c: float | None = None, params: TwinParams = DEFAULTS) -> PourTrial:
    """Plan the pour at ``c``, write its commands (and the load cells of a ladle that pours at
    ``plant_c``, default ``c``) as the bag ``out``, and replay it through the twin in hoist mode
    at ``plant_c``: the crane the plan drives is the twin itself."""
    plan = plan_pour(plant, hm_mass, c, target)
    true_c = c if plant_c is None else plant_c
    # the plan's tilt as the "true" trajectory of a clean synthetic charge: its commands are the
    # plan's (the same kinematics at the same 0.1 s), its load cells those of a ladle pouring at c
    spec = ChargeSpec(out.name, 0, true_c, hm_mass, tuple(plan.time.tolist()),
                      tuple(np.degrees(plan.tilt).tolist()), angle_noise_deg=0.0, cell_noise_kg=0.0,
                      sway_kg=0.0)
    bag = write_charge(spec, plant, out.parent)
    twin = replay_hoist(read_charge(bag), plant, true_c, params, initial_hm_mass=hm_mass)
    return PourTrial(plan, twin, target, bag)


DEFAULT_CONTROL = ControllerSettings()


@dataclass(frozen=True)
class ClosedLoopTrial:
    time: np.ndarray  # s, the twin's flow steps
    rate: np.ndarray  # kg/s the ladle pours (the twin at the plant's c)
    tick: np.ndarray  # s, the controller's ticks
    tilt: np.ndarray  # rad, the crane's tilt at each tick
    c_estimate: np.ndarray  # the online estimate the controller used at each tick
    asked: np.ndarray  # kg/s the controller asked for at each tick
    poured: float  # kg, by the ladle
    flow_start: float | None
    stopped_at: float  # s: the controller began tilting back
    final: ControlOutput

    def rms_rate_error_percent(self, rate: float, after: float) -> float:
        """RMS of the ladle's flow against ``rate`` from ``after`` s of pouring to the tilt back, % of it."""
        if self.flow_start is None:
            return math.nan
        inside = (self.time >= self.flow_start + after) & (self.time <= self.stopped_at)
        if not inside.any():
            return math.nan
        return float(100.0 * np.sqrt(np.mean((self.rate[inside] - rate) ** 2)) / rate)


def try_closed_loop(plant: Plant, hm_mass: float, controller_c: float, plant_c: float, target: PourTarget,
                    settings: ControllerSettings = DEFAULT_CONTROL, params: TwinParams = DEFAULTS,
                    cell_noise_kg: float = 300.0, seed: int = 1,
                    max_duration: float = 600.0) -> ClosedLoopTrial:
    """The controller in the loop with the twin as the real crane: every 0.1 s the PyBullet crane's
    tilt drives a ladle pouring at ``plant_c``, its load cells (with noise) go to the online
    estimator (started from ``controller_c``), the controller takes the estimate's HM and c and
    asks for the next tilt, which the kinematics turn into aux hoist and trolley commands."""
    from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand  # noqa: PLC0415 - pybullet

    rng = np.random.default_rng(seed)
    tables = tables_for(plant)
    crane, rho, dt = plant.crane, plant.hm_density, 0.1
    ladle = AngleDrivenFlow(tables, plant_c, hm_mass / rho, plant.ladle.lip_radius, plant.gravity,
                            crane.min_tilt, crane.max_tilt, params.flow_node.integration_step)
    estimator = FlowEstimator(tables, hm_mass, rho, plant.ladle.lip_radius, plant.gravity, crane.min_tilt,
                              crane.max_tilt, EstimatorSettings(c0=controller_c))
    controller = PourController(plant, hm_mass, controller_c, settings, dt)
    times: list[float] = []
    rates: list[float] = []
    ticks, tilts, cs, asked = [], [], [], []
    held, c_now, true_hm = hm_mass, controller_c, hm_mass
    stopped = math.inf
    out = None
    with CraneModel(plant, time_step=params.crane_model_node.time_step, hm_mass=hm_mass) as model:
        t = 0.0
        while t <= max_duration:
            tilt = model.tilt()
            states, reason = ladle.add_sample(t, tilt)
            if reason:
                raise InputError(f"crane tilt {tilt:.4f} rad at t = {t:.1f} s refused by the flow: {reason}")
            for state in states:
                times.append(state.time)
                rates.append(state.flow_rate * rho)
                true_hm = state.volume * rho
            estimator.add_tilt(t, tilt)
            for est in estimator.add_cells(t, true_hm + float(rng.normal(0.0, cell_noise_kg))):
                held, c_now = est.hm_mass, est.c
            modelled = controller.inverse.q(held / rho, tilt) * rho if held > 0 else 0.0
            out = controller.step(t, tilt, t, held, t, c_now, target, measured_rate=modelled)
            ticks.append(t)
            tilts.append(tilt)
            cs.append(c_now)
            asked.append(out.rate)
            if out.state in (ControlState.STOPPING, ControlState.DONE, ControlState.ABORTED):
                stopped = min(stopped, t)
            if out.state in (ControlState.DONE, ControlState.ABORTED):
                break
            aux_rpm, aux_trolley = aux_command_for_step(t, out.base, out.tilt, dt, plant)
            model.set_command(DriveCommand(0.0, aux_rpm, 0.0, aux_trolley))
            model.set_hm_mass(true_hm)
            model.update_friction_from_loads()
            model.run_for(dt)
            t += dt
    assert out is not None
    return ClosedLoopTrial(np.array(times), np.array(rates), np.array(ticks), np.array(tilts), np.array(cs),
                           np.array(asked), hm_mass - true_hm, controller.flow_start, stopped, out)
