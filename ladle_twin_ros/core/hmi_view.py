"""What a crane's object on the plant HMI shows, from the twin's outputs as they come.

The rules of the HMI server node, without rclpy or OPC UA: the alarm flags (a limit held for a
while, :class:`~ladle_twin_ros.core.alarms.HeldLimit`, on the messages' own time), the charge
state (the lifecycle's own tracker, from the load cells and the twin's tilt), the count of
finished charges (a summary heard again, as a restarted HMI hears the shift, counts once), each
node's health and its staleness (no diagnostics for ``DIAGNOSTICS_SILENT`` s of wall time), and
``Alarms/InputsStale`` (no twin output for the limits' ``stale_after``), and each ladle the
shift's summaries name or a charge history holds (``Ladles/<id>/``: its latest optimum c, the c
of its next charge and ``CDrift``, the drift rule's alarm, core.drift, over its complete charges,
in the order they ended; a charge heard again counts once). Each call returns the
variables to write (names of :func:`ladle_twin_ros.opcua.hmi_server.hmi_variables`, values in
the HMI's units); ``wall`` arguments are a monotonic wall clock (s).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from ladle_twin_ros.core.alarms import AlarmLimits, HeldLimit
from ladle_twin_ros.core.charges import ChargeTracker
from ladle_twin_ros.core.comparison import weighed_hm_mass
from ladle_twin_ros.core.drift import judge
from ladle_twin_ros.core.ladle_geometry import charge_capacity
from ladle_twin_ros.core.plant import Plant

LADLES = "Ladles"  # the folder of the HMI's per-ladle variables: Ladles/<id>/<LADLE_VALUES>
LADLE_VALUES = ("OptimumC", "NextC", "CDrift", "Charges")
DIAGNOSTICS_SILENT = 5.0  # s of wall time without a node's diagnostics -> its Health says STALE
ERROR_LEVEL, STALE_LEVEL = 2, 3  # diagnostic_msgs' levels


class CraneView:
    """One crane's HMI values (nothing is shared between cranes)."""

    def __init__(self, plant: Plant, limits: AlarmLimits) -> None:
        self.plant, self.limits = plant, limits
        self.pour_rate_alarm = HeldLimit(limits.max_pour_rate, limits.hold_time)
        self.error_alarm = HeldLimit(limits.max_weight_error_percent, limits.hold_time)
        self.node_levels: dict[str, int] = {}
        self.node_heard: dict[str, float] = {}  # wall time of each node's last diagnostics
        self.last_output: float | None = None  # wall time of the last twin output
        self.tracker = ChargeTracker(plant.ladle.empty_mass, charge_capacity(plant), plant.charge_limits)
        self.charge_state = ""
        self.finished: set[tuple[int, float]] = set()  # (charge_id, start) of each summary heard
        self.ladles: dict[str, dict[float, float]] = {}  # ladle -> end stamp -> optimum c, complete charges

    def pour(self, t: float, tilt: float, rate: float, poured: float, remaining: float, initial: float,
             pouring: bool, charge_id: int, wall: float) -> dict[str, Any]:
        """A twin/pour state stamped ``t`` (tilt in rad, masses in kg, rate in kg/s)."""
        self.last_output = wall
        self.pour_rate_alarm.update(t, rate)
        self.tracker.add_tilt(t, tilt)
        return {"TiltAngle": math.degrees(tilt), "PourRate": rate, "PouredMass": poured,
                "RemainingMass": remaining, "InitialMass": initial, "Pouring": pouring, "ChargeId": charge_id,
                **self._charge_state(), **self.alarm_values(wall)}

    def comparison(self, t: float, measured: float, simulated: float, error_percent: float,
                   mean_percent: float, mean_first75_percent: float, wall: float) -> dict[str, Any]:
        """A twin/weight_comparison; the means are NaN until the pour started ("no value yet")."""
        self.last_output = wall
        self.error_alarm.update(t, error_percent)
        return {"MeasuredHmMass": measured, "SimulatedHmMass": simulated, "WeightError": error_percent,
                "MeanWeightError": mean_percent, "MeanWeightErrorFirst75": mean_first75_percent,
                **self.alarm_values(wall)}

    def summary(self, charge_id: int, start: float, initial: float, poured: float, mean_percent: float,
                mean_first75_percent: float, optimum_c: float, incomplete: bool,
                joined: bool = False, ladle_id: str = "", heat_id: str = "",
                end: float | None = None) -> dict[str, Any]:
        """A finished charge's summary (twin/charges; ``end`` its end stamp, default its start)."""
        self.finished.add((charge_id, start))
        ladle: dict[str, Any] = {}
        if ladle_id and math.isfinite(optimum_c) and not (incomplete or joined):
            self.ladles.setdefault(ladle_id, {})[start if end is None else end] = optimum_c
            ladle = self._ladle(ladle_id)
        return {**ladle, "ChargeCount": len(self.finished), "LastCharge/ChargeId": charge_id,
                "LastCharge/LadleId": ladle_id, "LastCharge/HeatId": heat_id,
                "LastCharge/InitialMass": initial, "LastCharge/PouredMass": poured,
                "LastCharge/MeanWeightError": mean_percent,
                "LastCharge/MeanWeightErrorFirst75": mean_first75_percent,
                "LastCharge/OptimumC": optimum_c, "LastCharge/Incomplete": incomplete,
                "LastCharge/JoinedMidCharge": joined}

    def known_ladles(self, known: Mapping[str, Iterable[tuple[float, float]]]) -> dict[str, Any]:
        """The ladles of a charge history (ladle -> its complete charges' end stamps and optimum
        c): each one's variables. A charge heard again on twin/charges (the same end) is one."""
        out: dict[str, Any] = {}
        for ladle_id, charges in known.items():
            self.ladles.setdefault(ladle_id, {}).update(charges)
            out.update(self._ladle(ladle_id))
        return out

    def _ladle(self, ladle_id: str) -> dict[str, Any]:
        charges = self.ladles[ladle_id]
        verdict = judge([charges[t] for t in sorted(charges)])
        said = (verdict.c_latest, verdict.c_next, verdict.drift, verdict.charges)
        return {f"{LADLES}/{ladle_id}/{name}": v for name, v in zip(LADLE_VALUES, said, strict=True)}

    def cells(self, t: float, main_hoist_kg: float, aux_hoist_kg: float) -> dict[str, Any]:
        """A load cell sample (one with a NaN/inf cell tells no ladle)."""
        hm_mass = weighed_hm_mass(main_hoist_kg, aux_hoist_kg, self.plant)
        if hm_mass is not None:
            self.tracker.add_cells(t, hm_mass)
        return {"MainHoistLoad": main_hoist_kg, "AuxHoistLoad": aux_hoist_kg, **self._charge_state()}

    def health(self, statuses: Iterable[tuple[str, int, str]], wall: float) -> dict[str, Any]:
        """Nodes' diagnostics: (node name, level, message) each."""
        values: dict[str, Any] = {}
        for node, level, message in statuses:
            self.node_levels[node] = level
            self.node_heard[node] = wall
            values[f"Health/{node}Level"] = level
            values[f"Health/{node}Message"] = message
        return {**values, **self.alarm_values(wall)} if values else {}

    def check_stale(self, wall: float) -> dict[str, Any]:
        """Every second: a node silent too long shows STALE, and InputsStale rises even when
        nothing else arrives (clients are notified of changes only)."""
        values: dict[str, Any] = {}
        for node, heard in self.node_heard.items():
            if wall - heard > DIAGNOSTICS_SILENT and self.node_levels.get(node) != STALE_LEVEL:
                self.node_levels[node] = STALE_LEVEL
                values[f"Health/{node}Level"] = STALE_LEVEL
                values[f"Health/{node}Message"] = f"no diagnostics for {wall - heard:.0f} s"
        return {**values, **self.alarm_values(wall)}

    def alarm_values(self, wall: float) -> dict[str, bool]:
        stale_output = self.last_output is None or wall - self.last_output > self.limits.stale_after
        return {
            "Alarms/PourRateHigh": self.pour_rate_alarm.active,
            "Alarms/WeightErrorHigh": self.error_alarm.active,
            "Alarms/InputsStale": stale_output or STALE_LEVEL in self.node_levels.values(),
            "Alarms/TwinFault": ERROR_LEVEL in self.node_levels.values(),
        }

    def _charge_state(self) -> dict[str, str]:
        """ChargeState when it changed (clients are notified of changes only)."""
        state = self.tracker.phase.value
        if state == self.charge_state:
            return {}
        self.charge_state = state
        return {"ChargeState": state}
