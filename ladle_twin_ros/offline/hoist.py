"""Hoist mode in one process: the crane model, the flow and the friction estimator as the DDS
graph runs them, on the same core objects and by the same rules
(:class:`~ladle_twin_ros.core.shadow_crane.ShadowCrane`,
:class:`~ladle_twin_ros.core.charge_flow.ChargeFlow`,
:class:`~ladle_twin_ros.core.friction.PourStateFriction`), fed as the ``--fast`` player feeds the
graph: the record's load cells and commands one clock step (``SLICE``) at a time, then the clock.
Each crane state goes to the flow, each of the flow's outputs back to the crane and to the
friction estimator, its answer back to the crane, until nothing more comes. The crane steps on
from a state only with its answers, so the order in which the nodes hear each other does not
matter, and a DDS replay gives the same outputs as this.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from ladle_twin_ros.core.charge_flow import ChargeFlow, FlowSettings, PourOutput
from ladle_twin_ros.core.charges import Charge
from ladle_twin_ros.core.crane_model import DriveCommand
from ladle_twin_ros.core.friction import FrictionEstimator, PourStateFriction, StampedFriction
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.shadow_crane import ModelSample, ShadowCrane
from ladle_twin_ros.graph.lockstep import END_SLICES, SLICE
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.params import TwinParams

CELLS_WAIT = 1.0  # s of the (made-up) wall clock: it stands still, so nothing waits out but at the end
END_WALL = 1.0e9  # the wall clock at the record's end: every wait is over


@dataclass
class HoistRun:
    """What the in-process graph gave: the flow's outputs by charge, and its charges."""

    outputs: dict[int, list[PourOutput]] = field(default_factory=dict)
    charges: list[Charge] = field(default_factory=list)  # those the flow followed, in order
    rejections: list[tuple[str, str]] = field(default_factory=list)  # the crane's and the flow's

    def charge_hooked_at(self, hooked_at: float, tolerance: float = 1e-6) -> Charge | None:
        return next((c for c in self.charges if abs(c.hooked_at - hooked_at) <= tolerance), None)


def run_hoist(record: ChargeRecord, plant: Plant, c: float, params: TwinParams,
              initial_hm_mass: float | None = None) -> HoistRun:
    """The record through the crane model, the flow (``c``) and the friction estimator."""
    graph = _Graph(plant, c, params, initial_hm_mass)
    # in stamp order; a load cell sample before the commands of its moment, as the crane model takes them
    events = sorted([(float(t), 0, k) for k, t in enumerate(record.cells_time)]
                    + [(float(t), 1, k) for k, t in enumerate(record.hoist_time)])
    stamps = [float(t) for a in (record.angle_time, record.cells_time, record.hoist_time) for t in a[[0, -1]]
              if a.size]
    t_first, t_last = min(stamps), max(stamps)
    try:
        graph.tick(max(t_first - SLICE, 0.0))
        clock, k = t_first, 0
        while k < len(events) or clock < t_last + END_SLICES * SLICE - 1e-9:
            clock += SLICE
            while k < len(events) and events[k][0] <= clock + 1e-9:
                t, kind, i = events[k]
                if kind == 0:
                    graph.cells(t, float(record.main_hoist_kg[i]), float(record.aux_hoist_kg[i]))
                else:
                    graph.command(t, DriveCommand(*(float(v) for v in record.hoist[i])))
                k += 1
            graph.tick(clock)
        graph.end()
    finally:
        graph.crane.close()
    graph.run.rejections = graph.crane.rejections + graph.flow.rejections
    return graph.run


class _Graph:
    """The nodes' core objects wired as the topics wire them; ``wall`` stands still until the end."""

    def __init__(self, plant: Plant, c: float, params: TwinParams, initial_hm_mass: float | None) -> None:
        crane_p, flow_p = params.crane_model_node, params.flow_node
        given = initial_hm_mass if initial_hm_mass is not None else flow_p.initial_hm_mass
        self.plant, self.latency = plant, crane_p.command_latency
        self.flow = ChargeFlow(plant, FlowSettings("hoist", c, flow_p.integration_step, flow_p.publish_every,
                                                   given, flow_p.weigh_window))
        self.crane = ShadowCrane(plant, crane_p.time_step, crane_p.publish_period, CELLS_WAIT, hoist=True,
                                 weigh_window=flow_p.weigh_window)
        self.friction = PourStateFriction(FrictionEstimator(plant))
        self.names = [j.name for j in plant.joints]
        self.run = HoistRun()
        self.wall = 0.0
        self.states: deque[ModelSample] = deque()

    def cells(self, t: float, main_hoist_kg: float, aux_hoist_kg: float) -> None:
        self._settle(self.crane.add_cells(t, main_hoist_kg, aux_hoist_kg, self.wall))
        self._answer(self.flow.add_cells(t, main_hoist_kg, aux_hoist_kg))
        self._settle(())

    def command(self, t: float, command: DriveCommand) -> None:
        self._settle(self.crane.add_command(t, command, self.wall))

    def tick(self, clock: float) -> None:
        self._settle(self.crane.tick(clock, self.latency, self.wall))

    def end(self) -> None:
        """The inputs ended: what still waits for them goes on."""
        self.wall = END_WALL
        self._settle(self.crane.late(self.wall))
        self._answer(self.flow.drain(wait_for_cells=False))
        self._settle(())

    def _answer(self, outputs: Iterable[PourOutput]) -> None:
        """The flow's outputs, to the crane and to the friction estimator, whose answers go to the crane."""
        for out in outputs:
            self.run.outputs.setdefault(out.charge_id, []).append(out)
            if self.flow.charge is not None and not any(ch is self.flow.charge for ch in self.run.charges):
                self.run.charges.append(self.flow.charge)
            t, remaining = out.state.time, out.state.volume * self.plant.hm_density
            self.states.extend(self.crane.add_pour(t, remaining, self.wall))
            self._answer_friction(self.friction.add_pour(t, out.state.tilt, remaining))

    def _settle(self, samples: Iterable[ModelSample]) -> None:
        """Each crane state to the flow and the friction estimator, until nothing more comes."""
        self.states.extend(samples)
        while self.states:
            sample = self.states.popleft()
            speeds = dict(zip(sample.state.joint_names, sample.state.velocity, strict=True))
            self._answer_friction(self.friction.add_state(sample.time, [speeds[n] for n in self.names]))
            self._answer(self.flow.add_tilt(sample.time, sample.state.tilt))

    def _answer_friction(self, answers: Iterable[StampedFriction]) -> None:
        for terms in answers:
            if terms.estimate is not None:
                self.states.extend(self.crane.set_friction_terms(terms.time, terms.estimate.terms, self.wall))
