"""The offline commands on angle-driven charges: ``calibrate``, ``report``, ``demo``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
from pathlib import Path

from ladle_twin_ros.cli import build_parser
from ladle_twin_ros.cli.common import history_of, plant_of, sample_bags, twin_params
from ladle_twin_ros.cli.live import cmd_replay
from ladle_twin_ros.cli.progress import Mode, Progress
from ladle_twin_ros.core.charges import INCOMPLETE, Charge
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.charge import ChargeRecord, check_replayable, read_charge
from ladle_twin_ros.offline.pipeline import (
    SetCalibration,
    calibrate_set,
    charge_times,
    checked_charges,
    initial_hm,
    replay_angle,
)
from ladle_twin_ros.offline.report import ReportCharge, calibrate_report, charge_names, write_report
from ladle_twin_ros.params import FlowParams


def bag_charges(bags: list[Path], namespace: str, plant: Plant,
                flow: FlowParams) -> list[tuple[Path, Charge | None, ChargeRecord]]:
    """Every charge of every bag (a shift bag holds several; a bag where no pour is found is one),
    each checked for what the angle-driven (offline) model needs."""
    out: list[tuple[Path, Charge | None, ChargeRecord]] = []
    for bag in bags:
        record = read_charge(bag, namespace)
        check_replayable(record, "angle", bag, namespace)
        out += [(bag, charge, part) for charge, part in checked_charges(record, bag, plant, flow)]
    return out


def angle_flow(args: argparse.Namespace) -> FlowParams:
    """The flow's parameters for the angle-driven (offline) commands."""
    return dataclasses.replace(twin_params(args).flow_node, mode="angle")


def calibrate(bags: list[Path], plant: Plant, namespace: str, flow: FlowParams,
              progress: Mode = "off") -> dict[str, object]:
    """Tables 3-4 over every charge of the bags; per bag its ``charges`` (and, for a bag of one
    charge, that charge's keys at the bag's level too)."""
    found = bag_charges(bags, namespace, plant, flow)
    keys = [f"{bag}#{charge.charge_id}" if charge is not None else str(bag) for bag, charge, _ in found]
    shown = Progress("calibrate", len(found), "charges", progress, line="charge {done:.0f} of {total:.0f}")
    try:
        records = {key: part for key, (_, _, part) in zip(keys, found, strict=True)}
        result = calibrate_set(records, plant, flow, shown.update)
    finally:
        shown.close()
    return calibration_json(found, keys, result, plant, flow)


def calibration_json(found: list[tuple[Path, Charge | None, ChargeRecord]], keys: list[str],
                     result: SetCalibration, plant: Plant, flow: FlowParams) -> dict[str, object]:
    """``calibrate --json``: per bag of ``found`` its ``charges`` from ``result`` (each charge by
    its key of ``keys``; a bag of one charge: that charge's keys at the bag's level too)."""
    per_bag: dict[str, dict[str, object]] = {}
    for key, (bag, charge, part) in zip(keys, found, strict=True):
        cal, at_mean = result.charges[key], result.at_mean_c[key]
        row: dict[str, object] = {
            "charge_id": charge.charge_id if charge is not None else 1,
            "ladle_id": part.ladle.ladle_id, "heat_id": part.ladle.heat_id,
            "start_s": float(part.cells_time[0]), "end_s": float(part.cells_time[-1]),
            "initial_hm_kg": initial_hm(part, plant, flow),
            "best_c": cal.best_sweep.c,
            "error_percent": cal.best_sweep.error_percent,
            "error_percent_first75": cal.best_sweep.error_percent_first75,
            "optimum_c": cal.optimum.c,
            "optimum_error_percent": cal.optimum.error_percent,
            "optimum_error_percent_first75": cal.optimum.error_percent_first75,
            "sweep": {f"{e.c:.1f}": e.error_percent for e in cal.sweep},
            "error_percent_at_mean_c": at_mean.error_percent,
            "error_percent_first75_at_mean_c": at_mean.error_percent_first75,
            "incomplete": bool(charge and charge.incomplete),
        }
        per_bag.setdefault(str(bag), {"charges": []})["charges"].append(row)  # type: ignore[attr-defined]
    for entry in per_bag.values():
        charges = entry["charges"]
        assert isinstance(charges, list)
        if len(charges) == 1:
            entry.update({k: v for k, v in charges[0].items()
                          if k not in ("charge_id", "ladle_id", "heat_id", "start_s", "end_s")})
    return {"bags": per_bag, "mean_c": result.mean_c}


def cmd_calibrate(args: argparse.Namespace) -> int:
    result = calibrate([Path(b) for b in args.bags], plant_of(args), args.namespace, angle_flow(args),
                       args.progress)
    url = history_of(args)
    if url:
        from ladle_twin_ros.cli.history import calibration_rows, store  # noqa: PLC0415 (SQLAlchemy on demand)

        store(url, calibration_rows(result, args.namespace))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print("charge: best c (sweep 1.0..0.2) / error %, continuous optimum, first-75 % error, error at mean c")
    for bag, entry in result["bags"].items():  # type: ignore[attr-defined]
        for r in entry["charges"]:
            name = bag if len(entry["charges"]) == 1 else f"{bag} charge {r['charge_id']}"
            print(f"  {name}: c={r['best_c']:.1f} {r['error_percent']:.2f} %, optimum c={r['optimum_c']:.3f} "
                  f"{r['optimum_error_percent']:.2f} %, first-75 % {r['error_percent_first75']:.2f} %, "
                  f"at mean c {r['error_percent_at_mean_c']:.2f} %"
                  + (f" [{INCOMPLETE}: its c fits part of a pour]" if r["incomplete"] else ""))
    print(f"mean c = {result['mean_c']:.3f}")
    return 0


def report_bags(bags: list[Path], plant: Plant, out: Path, flow: FlowParams,
                namespace: str = "", progress: Mode = "off", history: str | None = None) -> list[Path]:
    """A Fig. 14 panel per charge (a bag of several: ``<bag>_charge_<n>``), Tables 3-4 over all
    of them, and a table per shift bag; with a ``history``, each charge's optimum c stored there
    (as ``calibrate --history``) and the campaign page from it."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    names = dict(zip(bags, charge_names(bags), strict=True))
    found = bag_charges(bags, namespace, plant, flow)
    several = {bag for bag in bags if sum(b == bag for b, _, _ in found) > 1}
    charges = []
    for bag, charge, part in found:
        shift = names[bag] if bag in several and charge is not None else None
        name = f"{shift}_charge_{charge.charge_id}" if shift and charge else names[bag]
        charges.append(ReportCharge(name, part, shift, *charge_times(charge, part),
                                    bool(charge and charge.incomplete)))
    shown = Progress("report", 2 * len(charges), "steps", progress, line="step {done:.0f} of {total:.0f}")
    try:
        result = calibrate_report(charges, plant, flow, shown.update)
        ladles = None
        if history:  # the calibration's charges stored (as calibrate's), then the campaign from all
            from ladle_twin_ros.cli.history import calibration_rows, store  # noqa: PLC0415 (SQLAlchemy on demand)
            from ladle_twin_ros.history.store import History  # noqa: PLC0415

            table = calibration_json(found, [ch.name for ch in charges], result, plant, flow)
            store(history, calibration_rows(table, namespace))
            with History(history) as stored:
                ladles = stored.ladle_charges()
        return write_report(charges, result, plant, out, flow, shown.update, ladles)
    finally:
        shown.close()


def cmd_report(args: argparse.Namespace) -> int:
    url = history_of(args)
    for path in report_bags([Path(b) for b in args.bags], plant_of(args), Path(args.out), angle_flow(args),
                            args.namespace, args.progress, url):
        print(f"wrote {path}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    plant = plant_of(args)
    bags = sample_bags()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    first = bags[0]
    record = out / f"{first.name}_twin"
    shutil.rmtree(record, ignore_errors=True)
    print(f"ladle-twin demo 1/2: {first.name} through the live DDS graph (four node processes, "
          f"lockstep /clock), recording the twin's outputs to {record}", flush=True)
    # the replay command's own defaults (parsed, not copied), with the demo's plant
    live = build_parser().parse_args([*(["--plant", args.plant] if args.plant else []), "replay", str(first),
                                      "--fast", "--record", str(record), "--progress", args.progress,
                                      *(["--params", args.params] if args.params else [])])
    code = cmd_replay(live)
    if code != 0:
        return code
    print("ladle-twin demo 2/2: offline calibration of c and the Fig. 14 / Tables 3-4 report "
          "on every sample charge", flush=True)

    flow = angle_flow(args)
    c = flow.coefficient(plant.flow_resistance_coefficient)
    for bag, charge, part in bag_charges(bags, "", plant, flow):
        res = replay_angle(part, plant, c, flow)
        truth = json.loads((bag.parent / f"{bag.name}.truth.json").read_text())
        shift = "charges" in truth  # a shift: the truth of each of its charges
        if shift:
            truth = truth["charges"][charge.charge_id - 1 if charge else 0]
        name = f"{bag.name} charge {charge.charge_id}" if shift and charge else bag.name
        name += f" (ladle {part.ladle.ladle_id})" if part.ladle.known else ""
        print(f"  {name}: at c = {c:.2f} error {res.error.error_percent:.2f} % "
              f"(first 75 %: {res.error.error_percent_first75:.2f} %); true c of this synthetic "
              f"charge {truth['true_c']:.2f}")
    # the sample charges' optimum c into an SQLite history (each once, however often the demo runs)
    history = str(out / "history.sqlite")
    for path in report_bags(bags, plant, out, flow, progress=args.progress, history=history):
        print(f"  wrote {path}")
    print((out / "report.md").read_text())
    from ladle_twin_ros.cli.history import ladle_lines  # noqa: PLC0415 (SQLAlchemy on demand)

    print(f"the charge history {history}, each ladle:")
    for line in ladle_lines(history):
        print(f"  {line}")
    return 0
