"""A charge as ``replay --json`` gives it (offline and from the live graph alike, in the same
keys), and a bag's charges replayed offline into such rows: what ``replay --offline`` prints and
``batch`` stores."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from time import process_time

import numpy as np

from ladle_twin_ros.core.calibration import OfflineResult, calibrate_charge
from ladle_twin_ros.core.charges import Charge
from ladle_twin_ros.core.flow import STAMP_TOLERANCE
from ladle_twin_ros.core.ladles import UNKNOWN_LADLE, LadleIdentity, charge_c
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import finite_or_none
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.offline.pipeline import angle_charge, calibrate_record, charge_times, replay_hoist_charges
from ladle_twin_ros.params import TwinParams

Row = dict[str, object]
# per known ladle its charges that tell its c, (end stamp, optimum c) in the order they ended
# (history.store.ladle_charges)
KnownLadles = dict[str, list[tuple[float, float]]]


def charge_row(charge_id: int, start: float, end: float, initial: float, poured: float, error: float,
               first75: float, c: float, optimum_c: float | None, incomplete: bool, inputs_missing: bool,
               end_reason: str, node_restarted: bool | None = None,
               summary: str | None = None, *, joined: bool = False,
               ladle: LadleIdentity = UNKNOWN_LADLE) -> Row:
    """One charge of ``replay --json``, in the same keys whether offline or from the live graph
    (which adds whether a node restarted and where the row comes from); a value not known (a
    charge the twin did not follow: NaN) is null."""
    row: Row = {
        "charge_id": charge_id, "ladle_id": ladle.ladle_id, "heat_id": ladle.heat_id,
        "start_s": start, "end_s": end, "initial_hm_kg": initial,
        "poured_hm_kg": finite_or_none(poured), "error_percent": finite_or_none(error),
        "error_percent_first75": finite_or_none(first75), "c": finite_or_none(c),
        "optimum_c": optimum_c, "incomplete": incomplete, "inputs_missing": inputs_missing,
        "joined_mid_charge": joined}
    if node_restarted is not None:
        row["node_restarted"] = node_restarted
    row["end_reason"] = end_reason
    if summary is not None:
        row["summary"] = summary
    return row


def optimum_c(part: ChargeRecord, plant: Plant, params: TwinParams) -> float:
    """The c that fits a charge best (angle-driven calibration of it, as the comparator fits)."""
    flow = dataclasses.replace(params.flow_node, mode="angle")
    return calibrate_record(part, plant, flow).optimum.c


def poured_by_the_last_cells(part: ChargeRecord, res: OfflineResult) -> float:
    """kg poured by the charge's last load cell sample that the twin's pour reached, where its
    comparison ends (the graph's last WeightComparison of it): a pour still draining when the bag
    ends is taken there, not wherever a replay's last outputs happen to reach past it."""
    curve = res.curve
    reached = part.cells_time[part.cells_time <= curve.time[-1] + STAMP_TOLERANCE]
    at = float(reached[-1]) if reached.size else float(curve.time[-1])
    return res.initial_hm_mass - float(np.interp(at, curve.time, curve.hm_mass))


def offline_row(k: int, charge: Charge | None, part: ChargeRecord, res: OfflineResult, plant: Plant,
                optimum: float) -> Row:
    """One charge of ``replay --offline --json``: where it is, what was poured, its errors, and
    the c that fits it best (``optimum``)."""
    start, end = charge_times(charge, part)
    return charge_row(charge.charge_id if charge else k, start, end, res.initial_hm_mass,
                      poured_by_the_last_cells(part, res), res.error.error_percent,
                      res.error.error_percent_first75, res.curve.c, optimum,
                      bool(charge and charge.incomplete),
                      bool(charge and charge.inputs_missing(plant.charge_limits)),
                      charge.end_reason if charge else "the stream ended",
                      joined=bool(charge and charge.joined), ladle=part.ladle)


def offline_rows(charges: Sequence[tuple[Charge | None, ChargeRecord]],
                 replayed: Sequence[tuple[OfflineResult, float]], cs: Sequence[tuple[float, str]],
                 plant: Plant) -> list[Row]:
    """:func:`offline_row` of each charge of :func:`replay_offline`, with where its c came from."""
    return [{**offline_row(k, charge, part, res, plant, optimum), "c_source": source}
            for k, ((charge, part), (res, optimum), (_, source)) in enumerate(zip(charges, replayed, cs,
                                                                                  strict=True), 1)]


def charge_cs(charges: Sequence[tuple[Charge | None, ChargeRecord]], c: float,
              known: KnownLadles | None) -> list[tuple[float, str]]:
    """Each charge's c and where it came from: ``ladle`` (its ladle's own from ``known``,
    core.ladles.charge_c, as flow_node chooses it), else ``plant`` (``c``: the params file's or
    the plant's); all ``plant`` without ``known``."""
    if known is None:
        return [(c, "plant")] * len(charges)
    return [charge_c(charge, part.identities, known, c) if charge is not None else (c, "plant")
            for charge, part in charges]


def replay_offline(record: ChargeRecord, charges: Sequence[tuple[Charge | None, ChargeRecord]], plant: Plant,
                   params: TwinParams, cs: Sequence[tuple[float, str]], *,
                   each: Callable[[int], None] | None = None,
                   cpu: dict[str, float] | None = None) -> list[tuple[OfflineResult, float]]:
    """Each charge replayed offline at its c of ``cs`` (angle mode; hoist mode: the whole record
    through one crane at the first's c) and its optimum c; ``each`` is told how many are done,
    ``cpu`` adds the CPU seconds of the ``replay`` and the ``fit``."""
    cpu = cpu if cpu is not None else {}
    hoist = params.flow_node.mode == "hoist"
    t0 = process_time()
    hoisted = replay_hoist_charges(record, charges, plant, cs[0][0], params) if hoist and charges else None
    cpu["replay"] = cpu.get("replay", 0.0) + process_time() - t0
    out = []
    for k, ((_, part), (c, _)) in enumerate(zip(charges, cs, strict=True)):
        t0 = process_time()
        pour = angle_charge(part, plant, dataclasses.replace(params.flow_node, mode="angle"))
        res = pour.at(c) if hoisted is None else hoisted[k]
        t1 = process_time()
        optimum = calibrate_charge(pour.error).optimum.c
        cpu["replay"] = cpu.get("replay", 0.0) + t1 - t0
        cpu["fit"] = cpu.get("fit", 0.0) + process_time() - t1
        out.append((res, optimum))
        if each is not None:
            each(len(out))
    return out
