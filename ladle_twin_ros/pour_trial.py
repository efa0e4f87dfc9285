"""A planned pour tried on the twin: the plan's commands as a bag, replayed in hoist mode (the
PyBullet crane with friction driving the flow), the twin's flow against the target. What
``ladle-twin pour-plan`` and ``bench/bench_pour_control.py`` run."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour_plan import FlowTarget, PourPlan, plan_pour, rms_rate_error_percent
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.params import DEFAULTS, TwinParams
from ladle_twin_ros.pipeline import OfflineResult, replay_hoist
from ladle_twin_ros.synthetic import ChargeSpec, write_charge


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
        return {"rms_rate_error_percent": _finite_or_none(self.rms_rate_error_percent),
                "max_rate_kg_s": self.max_rate, "poured_kg": self.poured,
                "total_error_percent": (100.0 * (self.poured - total) / total) if total else None,
                "duration_s": float(self.plan.time[-1]), "flow_start_s": self.plan.flow_start,
                "steady_s": list(self.plan.steady), "planned_rms_rate_error_percent": _finite_or_none(
                    rms_rate_error_percent(self.plan.time, self.plan.planned_rate, self.target,
                                           self.plan.flow_start, self.plan.steady)),
                "unmet": list(self.plan.unmet), "bag": str(self.bag)}


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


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
