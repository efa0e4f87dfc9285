"""The live graph: ``replay`` (offline too) and ``run``."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from ladle_twin_ros.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    check_graph_config,
    history_of,
    params_file,
    plant_of,
    stop_signal,
)
from ladle_twin_ros.cli.progress import Progress
from ladle_twin_ros.core.calibration import OfflineResult
from ladle_twin_ros.core.charges import INCOMPLETE, Charge
from ladle_twin_ros.core.flow_estimator import EstimatorSettings
from ladle_twin_ros.core.ladles import LadleIdentity
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, finite_or_none
from ladle_twin_ros.graph.domains import isolate
from ladle_twin_ros.graph.launcher import NODES, Launcher
from ladle_twin_ros.io.bag import BagMessage
from ladle_twin_ros.io.charge import ChargeRecord, charge_record, check_replayable, read_inputs
from ladle_twin_ros.io.outputs import ReplayedCharge, write_offline_outputs
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes import freeze_heap
from ladle_twin_ros.offline.pipeline import (
    POURED_MARKS,
    EstimationResult,
    charge_times,
    check_tilts,
    checked_charges,
    estimate_charge,
    poured_marks,
    prediction_error_percent,
)
from ladle_twin_ros.offline.rows import charge_cs, charge_row, offline_rows, optimum_c, replay_offline
from ladle_twin_ros.params import TwinParams
from ladle_twin_ros.topics import (
    COMPARATOR_NODE,
    CRANE_MODEL_NODE,
    ESTIMATOR_NODE,
    FLOW_NODE,
    FOXGLOVE_NODE,
    HISTORY_NODE,
    HMI_SERVER_NODE,
    PLC_BRIDGE_NODE,
    POUR_CONTROLLER_NODE,
    diagnostics_name,
)

if TYPE_CHECKING:  # rclpy is loaded for the live graph only
    from ladle_twin_msgs.msg import ChargeSummary

    from ladle_twin_ros.graph.replay import ReplayResult

BEHIND_NOTE = 1.0  # s of wall time a replay by the clock fell behind its rate: said


def cmd_replay(args: argparse.Namespace) -> int:
    bag = Path(args.bag)
    args.estimate_c = args.estimate_c or args.adapt_c  # the flow follows the estimator's c
    _check_replay_args(args)
    params = check_graph_config(args)
    args.history = history_of(args, params)
    bag_ns = args.namespace if args.bag_namespace is None else args.bag_namespace
    # the whole bag is read and checked before anything runs (before any node starts, live)
    inputs = read_inputs(bag, bag_ns)
    record = charge_record(inputs, bag, bag_ns)
    check_replayable(record, args.mode, bag, bag_ns)
    plant = plant_of(args)
    charges = checked_charges(record, bag, plant, params.flow_node)
    if len(charges) == 1 and (not args.offline or args.record):
        check_tilts(record, plant, params.flow_node)  # they play the whole bag, not just its charge
    if not args.offline:
        return replay_live(args, inputs, params, charges, plant)
    return _replay_offline(args, record, params, charges, plant)


def _check_replay_args(args: argparse.Namespace) -> None:
    """Options that contradict each other, refused in one line before the bag is read."""
    if args.record and Path(args.record).exists():
        raise InputError(f"--record {args.record} exists: give a new path (a bag is never overwritten)")
    if args.offline and args.mode == "angle" and args.time_step is not None:
        raise InputError("--time-step is the crane model's step: it applies to --mode hoist or the live "
                         "graph, not to the offline angle-driven flow (see --dt)")
    if args.attach:
        given = [o for o, v in (("--c", args.c), ("--dt", args.dt), ("--time-step", args.time_step),
                                ("--offline", args.offline or None)) if v is not None]
        if given:
            raise InputError(f"--attach plays into a running graph: {', '.join(given)} would not reach its "
                             "nodes (give them to its `ladle-twin run`)")


def _replay_offline(args: argparse.Namespace, record: ChargeRecord, params: TwinParams,
                    charges: list[tuple[Charge | None, ChargeRecord]], plant: Plant) -> int:
    """``replay --offline``: each charge through the in-process pipeline, at its ladle's own c
    when the history knows the ladle (angle mode), and its optimum c."""
    c = params.flow_node.coefficient(plant.flow_resistance_coefficient)
    sources = _c_sources(args, charges, c)
    shown = Progress("replay", len(charges), "charges", args.progress,
                     line="charge {done:.0f} of {total:.0f}")
    try:
        replayed = replay_offline(record, charges, plant, params, sources, each=shown.update)
    finally:
        shown.close()
    rows = [(charge, part, res) for (charge, part), (res, _) in zip(charges, replayed, strict=True)]
    optima = [optimum for _, optimum in replayed]
    if args.record:
        write_offline_outputs(Path(args.record), [_replayed(k, charge, part, res, plant, optimum)
                                                  for k, ((charge, part, res), optimum)
                                                  in enumerate(zip(rows, optima, strict=True), 1)],
                              plant, args.namespace)
    estimates = [estimate_charge(part, plant, params.flow_node, _estimator_settings(params, plant),
                                 params.estimator_node.publish_every)
                 if args.estimate_c else None for _, part, _ in rows]
    if args.json or args.history:
        table = offline_rows(charges, replayed, sources, plant)
        for row, est in zip(table, estimates, strict=True):
            if est is not None:
                row.update(_estimate_json(est))
        _store(args, table, "offline")
        if args.json:
            print(_result_json([], table))
            return 0
    _print_offline(args, rows, c, sources)
    for k, est in enumerate(estimates, 1):
        if est is not None:
            print(f"  {f'charge {k}: ' if len(rows) > 1 else ''}{_estimate_line(est)}")
    dropped = {**record.rejected, **{k: v for _, _, r in rows for k, v in r.curve.rejected.items()}}
    if dropped:
        print(f"  dropped samples: {dropped}")
    return 0


def _c_sources(args: argparse.Namespace, charges: list[tuple[Charge | None, ChargeRecord]],
               c: float) -> list[tuple[float, str]]:
    """Each charge's c and where it came from: ``given`` (--c), ``ladle`` (with a history, angle
    mode: its ladle's own, offline.rows.charge_cs), else ``plant`` (the params file's or the
    plant's); ``unknown`` into a running graph (--attach: its own choice)."""
    if getattr(args, "attach", False):
        return [(c, "unknown")] * len(charges)
    if args.c is not None:
        return [(c, "given")] * len(charges)
    if not args.history or args.mode != "angle" or not any(len(part.identities) for _, part in charges):
        return charge_cs(charges, c, None)
    from ladle_twin_ros.history.store import History  # noqa: PLC0415 (SQLAlchemy on demand)

    with History(args.history) as history:
        return charge_cs(charges, c, history.ladle_charges())


def _c_said(part: ChargeRecord, res: OfflineResult, source: str) -> str:
    ladle = f"ladle {part.ladle.ladle_id}" if part.ladle.known else ""
    own = f" ({ladle}'s own, from the history)" if source == "ladle" else f" ({ladle})" if ladle else ""
    return f"c = {res.curve.c:.3f}{own}"


def _print_offline(args: argparse.Namespace, rows: list[tuple[Charge | None, ChargeRecord, OfflineResult]],
                   c: float, sources: list[tuple[float, str]]) -> None:
    if len(rows) == 1:
        charge, part, res = rows[0]
        flag = f" [{INCOMPLETE}]" if charge is not None and charge.incomplete else ""
        weighed = f"joined mid-pour at t = {charge.weighed_at:.1f} s: the HM left then" \
            if charge is not None and charge.joined else "from the load cells"
        print(f"{args.bag}: {_c_said(part, res, sources[0][1])}, initial HM "
              f"{res.initial_hm_mass / 1e3:.1f} t ({weighed}){flag}")
        print(f"  error % over the pour: {res.error.error_percent:.2f}  "
              f"first 75 %: {res.error.error_percent_first75:.2f}  ({res.error.samples} load cell samples)")
    else:
        print(f"{args.bag}: {len(rows)} charges, c = {c:.3f}")
        for (charge, part, res), (_, source) in zip(rows, sources, strict=True):
            assert charge is not None
            flag = f", {INCOMPLETE}" if charge.incomplete else ""
            flag += ", joined mid-pour" if charge.joined else ""
            span = f"t {part.cells_time[0]:.1f}-{part.cells_time[-1]:.1f} s{flag}"
            said = f"{_c_said(part, res, source)}, "
            print(f"  charge {charge.charge_id} ({span}): {said}"
                  f"initial HM {res.initial_hm_mass / 1e3:.1f} t, error % {res.error.error_percent:.2f}, "
                  f"first 75 % {res.error.error_percent_first75:.2f}")
        means = [float(np.mean([r.error.error_percent for _, _, r in rows])),
                 float(np.mean([r.error.error_percent_first75 for _, _, r in rows]))]
        print(f"  shift: mean error % {means[0]:.2f}, first 75 % {means[1]:.2f}")


def _replayed(k: int, charge: Charge | None, part: ChargeRecord, res: OfflineResult, plant: Plant,
              optimum: float) -> ReplayedCharge:
    """A charge of an offline replay as --record writes it (with its summary when it ended)."""
    start, end = charge_times(charge, part)
    reason = charge.end_reason if charge is not None else "the stream ended"
    return ReplayedCharge(charge.charge_id if charge else k, part, res.curve, res.initial_hm_mass, start, end,
                          reason, bool(charge and charge.incomplete),
                          bool(charge and charge.inputs_missing(plant.charge_limits)),
                          charge.input_gap if charge else 0.0,
                          optimum if reason != "the stream ended" else math.nan,
                          bool(charge and charge.joined))


def _estimator_settings(params: TwinParams, plant: Plant) -> EstimatorSettings:
    p = params.estimator_node
    return EstimatorSettings(c0=p.coefficient(plant.flow_resistance_coefficient),
                             offset=p.estimate_tilt_offset)


def _marks_json(marks: dict[float, float]) -> dict[str, float]:
    return {f"{f:g}": c for f, c in marks.items()}


def _estimate_json(est: EstimationResult) -> dict[str, object]:
    """``--estimate-c`` offline: c at 25/50/75 % poured, the last estimate, the 30 s prediction
    error and the twin's error following the estimate."""
    last = est.estimates[-1]
    return {"c_estimate_at": _marks_json(est.c_estimate_at), "c_estimate_final": last.c,
            "c_estimate_sigma_final": last.c_sigma, "tilt_offset_deg": math.degrees(last.tilt_offset),
            "prediction_error_percent_30s": finite_or_none(est.prediction_error_percent_30s),
            "error_percent_adaptive": est.adaptive.error.error_percent}


def _estimate_line(est: EstimationResult) -> str:
    marks = "/".join(f"{est.c_estimate_at[f]:.3f}" if f in est.c_estimate_at else "-" for f in POURED_MARKS)
    last = est.estimates[-1]
    return (f"online c {marks} at 25/50/75 % poured, last {last.c:.3f} +- {last.c_sigma:.3f}; HM predicted "
            f"30 s ahead off by {est.prediction_error_percent_30s:.2f} % of the charge; the twin following "
            f"the estimate {est.adaptive.error.error_percent:.2f} %")


def _live_estimate_json(cid: int, part: ChargeRecord, result: ReplayResult,
                        plant: Plant) -> dict[str, object]:
    """``--estimate-c`` live: from the graph's twin/flow_estimate of the charge (c at 25/50/75 %
    poured, the last one) and its 30 s predictions scored against the bag's load cells."""
    got = result.estimates.get(cid, [])
    if not got:
        return {"c_estimate_at": {}, "c_estimate_final": None, "prediction_error_percent_30s": None}
    marks = poured_marks([(e.poured_fraction, e.flow_resistance_coefficient) for e in got])
    predicted = [(stamp_seconds(e.header.stamp), e.remaining_mass_in_30s) for e in got if e.pouring]
    return {"c_estimate_at": _marks_json(marks), "c_estimate_final": got[-1].flow_resistance_coefficient,
            "c_estimate_sigma_final": got[-1].flow_resistance_coefficient_sigma,
            "prediction_error_percent_30s": finite_or_none(
                prediction_error_percent(predicted, part, plant, got[-1].initial_mass))}


def _summary_json(s: ChargeSummary) -> dict[str, object]:
    """One charge of ``replay --json`` (live) from the graph's summary on twin/charges."""
    return charge_row(s.charge_id, stamp_seconds(s.start), stamp_seconds(s.end), s.initial_mass,
                      s.poured_mass, s.mean_error_percent, s.mean_error_percent_first75,
                      s.flow_resistance_coefficient, finite_or_none(s.optimum_flow_resistance_coefficient),
                      s.incomplete, s.inputs_missing, s.end_reason, s.node_restarted, "twin/charges",
                      joined=s.joined_mid_charge, ladle=LadleIdentity(s.ladle_id, s.heat_id))


def _open_charge_json(k: int, charge: Charge | None, part: ChargeRecord, result: ReplayResult,
                      plant: Plant, params: TwinParams) -> dict[str, object] | None:
    """A charge the bag ended on, its ladle still on the hooks (no summary from the graph): from the
    graph's last comparison and pour state of it, flagged as the bag's split says."""
    cid = charge.charge_id if charge else k
    cmp, pour = result.comparisons.get(cid), result.pours.get(cid)
    if cmp is None or pour is None:
        return None
    start, end = charge_times(charge, part)
    # poured by its last load cell sample compared, as the offline replay's row takes it
    return charge_row(cid, start, end, pour.initial_mass, pour.initial_mass - cmp.simulated_hm_mass,
                      cmp.mean_error_percent, cmp.mean_error_percent_first75,
                      pour.flow_resistance_coefficient, optimum_c(part, plant, params),
                      bool(charge and charge.incomplete), False, "the stream ended", bool(pour.resumed),
                      "the bag ended with the ladle on the hooks: the graph's last outputs of it",
                      joined=bool(pour.joined_mid_charge), ladle=part.ladle)


def replay_live(args: argparse.Namespace, inputs: list[tuple[str, BagMessage]], params: TwinParams,
                charges: list[tuple[Charge | None, ChargeRecord]], plant: Plant) -> int:
    """The bag through the DDS graph; one line per charge (or ``--json``) from the graph's
    outputs: its summaries on twin/charges, and for a charge the bag ends on (its ladle still on
    the hooks) its last comparison."""
    bag = Path(args.bag)
    if args.rate <= 0 or not math.isfinite(args.rate):
        raise InputError(f"--rate must be > 0, got {args.rate}")
    if args.history and args.mode == "angle" and args.c is None and not args.attach:
        # the ladles' own c from the history as it is now, as offline: not the bag's own charges
        params = params.with_values(FLOW_NODE, history=_node_history(args.history), learn_ladle_c=False)
    out = sys.stderr if args.json else sys.stdout  # --json: stdout holds the JSON only
    nodes = (*NODES, ESTIMATOR_NODE) if args.estimate_c else NODES
    # --attach: the graph runs already (`ladle-twin run --use-sim-time`, on this host or spread
    # over several), in the environment's domain; this process only plays and listens
    launcher = None if args.attach else Launcher(
        params_file(args), namespace=args.namespace, use_sim_time=True, overrides=params.overrides(),
        nodes=nodes, log_dir=Path(args.log_dir) if args.log_dir else None)
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    where = (f"into the running graph in ROS domain {domain}" if launcher is None
             else f"in the environment's ROS domain {domain}" if args.shared_domain
             else isolate(args.domain_id))
    print(f"replay: {bag} {where}", file=out, flush=True)
    if launcher is not None:
        launcher.start()  # the nodes start up while this process loads rclpy and the player
    try:
        result = _play(args, inputs, params, charges, launcher, out)
    finally:
        if launcher is not None:
            launcher.stop()
    print(f"{bag}: replayed {result.sim_time:.1f} s of bag in {result.wall_time:.1f} s through the DDS graph "
          f"(mode {args.mode}{', fast' if args.fast else f', rate {args.rate:g}'})", file=out)
    if result.behind > BEHIND_NOTE:
        print(f"  note: the player fell up to {result.behind:.1f} s behind --rate {args.rate:g} (this "
              "machine could not keep that pace): the bag played in order, slower", file=out)
    if args.record:
        print(f"  recorded: {result.outputs}", file=out)
    if result.last_comparison is None:
        said = result.node_status.get(diagnostics_name(COMPARATOR_NODE), "no diagnostics heard")
        return _verdict(args, [f"the graph produced no weight comparison (comparator_node: {said})"], [])
    rows, missing = _live_rows(args, result, params, charges, plant)
    if missing:
        return _verdict(args, [missing], rows)
    return _verdict(args, _live_problems(args, launcher, result, out), rows,
                    lambda: _print_live_rows(rows, result, len(charges) > 1, out))


def _result_json(problems: list[str], rows: list[dict[str, object]]) -> str:
    """``replay --json``: the charges' rows and whether they are a valid result, and why not."""
    return json.dumps({"valid": not problems, "invalid_because": problems, "charges": rows}, indent=2)


def _verdict(args: argparse.Namespace, problems: list[str], rows: list[dict[str, object]],
             show: Callable[[], None] | None = None) -> int:
    """The rows (``--json``, then ``show`` them as text), each reason the result is not valid in a
    line; exit 1 with any."""
    if args.json:
        print(_result_json(problems, rows))
    if show is not None:
        show()
    for why in problems:
        print(f"error: {why}: this result is not valid", file=sys.stderr)
    if problems:
        if args.history:
            print("history: nothing stored: the result is not valid", file=sys.stderr)
        return EXIT_FAILED
    _store(args, rows, "dds")
    return 0


def _store(args: argparse.Namespace, rows: list[dict[str, object]], source: str) -> None:
    """``--history``: the charges of a valid result, stored."""
    if args.history:
        from ladle_twin_ros.cli.history import replay_rows, store  # noqa: PLC0415 (SQLAlchemy on demand)

        store(args.history, replay_rows(rows, Path(args.bag), args.namespace, source))


def _play(args: argparse.Namespace, inputs: list[tuple[str, BagMessage]], params: TwinParams,
          charges: list[tuple[Charge | None, ChargeRecord]], launcher: Launcher | None,
          out: TextIO) -> ReplayResult:
    """The bag through the graph (rclpy loaded here only), with the launcher's restarts and the
    progress shown."""
    spans = [c.span(params.flow_node.weigh_window) for c, _ in charges if c is not None] or None
    freeze_heap()  # before rclpy's import, whose allocations would walk the bag's inputs
    import rclpy  # noqa: PLC0415 - the player only: `run` starts nodes without rclpy here
    from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415
    from rclpy.utilities import try_shutdown  # noqa: PLC0415

    from ladle_twin_ros.graph.replay import replay  # noqa: PLC0415

    # Ctrl-C and SIGTERM are taken at the player's next poll, not wherever Python is: a
    # KeyboardInterrupt raised inside an rclpy call (taking a message) surfaces as a pybind11 TypeError
    interrupted: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: interrupted.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}

    def poll() -> bool:
        if interrupted:
            raise stop_signal(interrupted[0])
        events = launcher.poll() if launcher is not None else []
        for event in events:
            print(f"launcher: {event}", file=sys.stderr)
        return bool(events)  # a node died: the player waits for it to rejoin

    stamps = [item.stamp_ns * 1e-9 for _, item in inputs]
    t_first = min(stamps)
    shown = Progress("replay", max(stamps) - t_first, "s of bag", args.progress, line="t = {done:.0f} s",
                     line_every=10.0, lines_to=out)
    starts = [c.hooked_at for c, _ in charges if c is not None] if len(charges) > 1 else []

    def progress(t: float) -> None:
        k = sum(start <= t_first + t for start in starts)
        shown.update(t, f"charge {k} of {len(charges)}" if k else "")

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # SIGINT is the handler's above
    try:
        result = replay(inputs, params, fast=args.fast, rate=args.rate,
                        record=Path(args.record) if args.record else None, namespace=args.namespace,
                        poll=poll, progress=progress, charges=spans, estimator=args.estimate_c)
    finally:
        shown.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        try_shutdown()
    return result


def _live_rows(args: argparse.Namespace, result: ReplayResult, params: TwinParams,
               charges: list[tuple[Charge | None, ChargeRecord]],
               plant: Plant) -> tuple[list[dict[str, object]], str]:
    """One row per charge from the graph's outputs, up to a charge the graph never compared (and
    then what is missing)."""
    rows: list[dict[str, object]] = []
    # where each charge's c came from, by the flow node's rule (its c is in the graph's outputs)
    sources = _c_sources(args, charges, params.flow_node.coefficient(plant.flow_resistance_coefficient))
    for k, ((charge, part), (_, source)) in enumerate(zip(charges, sources, strict=True), 1):
        summary = result.summaries.get(charge.charge_id if charge else k)
        row = (_summary_json(summary) if summary is not None
               else _open_charge_json(k, charge, part, result, plant, params))
        if row is None:
            return rows, (f"the graph compared {len(result.comparisons)} of the bag's {len(charges)} "
                          f"charges (none of charge {charge.charge_id if charge else k})")
        row["c_source"] = source
        if args.estimate_c:
            row.update(_live_estimate_json(int(row["charge_id"]), part, result, plant))  # type: ignore[call-overload]
        if args.adapt_c:  # the graph's twin followed the estimate: its error is the adaptive one
            row["error_percent_adaptive"] = row["error_percent"]
        rows.append(row)
    return rows, ""


def _print_live_rows(rows: list[dict[str, object]], result: ReplayResult, several: bool, out: TextIO) -> None:
    for row in rows:
        cmp = result.comparisons.get(int(row["charge_id"]))  # type: ignore[call-overload]
        samples = f" ({cmp.sample_count} load cell samples)" if cmp is not None else ""
        flags = [f for f in ("incomplete", "inputs_missing", "node_restarted", "joined_mid_charge")
                 if row.get(f)]
        optimum = row["optimum_c"]
        name = f"charge {row['charge_id']}: " if several else ""
        error, first75 = (row[k] if row[k] is not None else math.nan for k in ("error_percent",
                                                                              "error_percent_first75"))
        print(f"  {name}error % over the pour: {error:.2f}  first 75 %: {first75:.2f}{samples}"
              + (f", optimum c {optimum:.3f}" if isinstance(optimum, float) else "")
              + (f" [{', '.join(flags)}]" if flags else ""), file=out)
        marks = row.get("c_estimate_at")
        if isinstance(marks, dict) and marks:
            at = "/".join(f"{marks[f'{f:g}']:.3f}" if f"{f:g}" in marks else "-" for f in POURED_MARKS)
            print(f"  {name}online c {at} at 25/50/75 % poured, last {row['c_estimate_final']:.3f}; HM "
                  f"predicted 30 s ahead off by {row['prediction_error_percent_30s'] or math.nan:.2f} % of "
                  "the charge", file=out)


def _live_problems(args: argparse.Namespace, launcher: Launcher | None, result: ReplayResult,
                   out: TextIO) -> list[str]:
    """Why the result is not valid (none: it is): a hoist-mode crane that lost its state, a graph
    that did not keep up."""
    restarts = {n.name: len(n.exits) for n in launcher.nodes.values() if n.exits} if launcher else {}
    if restarts:
        print(f"  restarted nodes: {restarts} (flow and comparator resume from their checkpoints)", file=out)
    problems = []
    if args.mode == "hoist" and CRANE_MODEL_NODE in restarts:
        problems.append("the crane model restarted mid-replay and lost its state (in hoist mode it starts "
                        "over upright)")
    late = {k: v for k, v in result.lateness.items() if v}
    if args.mode == "hoist" and result.short_of_end > 0.0:
        late["crane states short of the bag's end (s)"] = math.ceil(result.short_of_end)
    if result.sync_timeouts or (args.mode == "hoist" and late):
        why = (f"did not answer within 30 s {result.sync_timeouts} times" if result.sync_timeouts else
               f"did not keep up with the clock ({', '.join(f'{k} {v}' for k, v in late.items())})")
        pace = "" if args.fast else f" at --rate {args.rate:g}; try a lower rate or --fast"
        problems.append(f"the graph {why}{pace}")
    return problems


def cmd_run(args: argparse.Namespace) -> int:
    args.estimate_c = args.estimate_c or args.adapt_c  # the flow follows the estimator's c
    params = check_graph_config(args)
    if args.namespace not in ("", "/") and not params.crane_model_node.frame_prefix:
        # several cranes in one TF tree (a melt shop's Foxglove or RViz): each its own frames
        params = params.with_values(CRANE_MODEL_NODE, frame_prefix=args.namespace.strip("/") + "/")
    overrides = params.overrides()
    nodes: tuple[str, ...] = (args.nodes if args.nodes is not None
                              else (*NODES, ESTIMATOR_NODE) if args.estimate_c else NODES)
    if args.plc_config:
        from ladle_twin_ros.opcua.plc_tags import load_plc_config  # noqa: PLC0415 - asyncua, only with a PLC

        load_plc_config(Path(args.plc_config))  # a bad config fails here, before any node starts
        nodes = (*nodes, PLC_BRIDGE_NODE)
        overrides[PLC_BRIDGE_NODE] = {"plc_config": str(Path(args.plc_config).resolve())}
    if args.pour_control:
        nodes = (*nodes, POUR_CONTROLLER_NODE)
    url = history_of(args, params)
    if url:
        nodes = (*nodes, HISTORY_NODE)
        given = _history_overrides(url, args.namespace)
        overrides[HISTORY_NODE] = {**given, **overrides.get(HISTORY_NODE, {}),
                                   **({"history": given["history"]} if args.history else {})}
        # the ladles' own c from the history it stores into (and the twin's own charges)
        overrides.setdefault(FLOW_NODE, {})["history"] = overrides[HISTORY_NODE]["history"]
    nodes = (*nodes, *_plant_servers(args, overrides))
    if url and HMI_SERVER_NODE in nodes:  # every known ladle on the HMI from the start
        overrides.setdefault(HMI_SERVER_NODE, {})["history"] = overrides[HISTORY_NODE]["history"]
    if not nodes:
        raise InputError("run: --nodes '' starts none of the twin's nodes; give --plc-config, --hmi-config "
                         "or --foxglove for this host")
    launcher = Launcher(params_file(args), namespace=args.namespace, use_sim_time=args.use_sim_time,
                        overrides=overrides, nodes=nodes,
                        log_dir=Path(args.log_dir) if args.log_dir else None)
    return _run_until_stopped(launcher, "run")


def _history_overrides(url: str, namespace: str) -> dict[str, str]:
    """history_node's parameters for ``run --history``: the URL (:func:`_node_history`), and its
    pending charges in the user's state folder, where they outlive the run."""
    state = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state") / "ladle_twin"
    crane = namespace.strip("/").replace("/", "_") or "crane"
    return {"history": _node_history(url), "pending_file": str(state / f"history_pending_{crane}.jsonl")}


def _node_history(url: str) -> str:
    """A history URL as a node takes it: an SQLite file's path made absolute (a node's working
    folder is not the command's)."""
    from ladle_twin_ros.history.store import history_url  # noqa: PLC0415 (SQLAlchemy on demand)

    resolved = history_url(url)
    return resolved.removeprefix("sqlite:///") if resolved.startswith("sqlite:///") else url


def cmd_serve(args: argparse.Namespace) -> int:
    """The plant-facing servers alone, for the cranes each ``ladle-twin run --namespace`` runs."""
    if not (args.hmi_config or args.foxglove is not None):
        raise InputError("serve: give --hmi-config, --foxglove or both")
    overrides: dict[str, dict[str, str]] = {}
    nodes = _plant_servers(args, overrides)
    launcher = Launcher(params_file(args), overrides=overrides, nodes=nodes,
                        log_dir=Path(args.log_dir) if args.log_dir else None)
    return _run_until_stopped(launcher, "serve")


def _plant_servers(args: argparse.Namespace, overrides: dict[str, dict[str, str]]) -> tuple[str, ...]:
    """hmi_server_node (--hmi-config) and foxglove_node (--foxglove), their configs checked before
    any node starts. Foxglove shows the HMI config's cranes, or those of --cranes."""
    nodes: tuple[str, ...] = ()
    cranes = ",".join(getattr(args, "cranes", None) or [])
    if args.hmi_config:
        from ladle_twin_ros.opcua.hmi_server import load_hmi_config  # noqa: PLC0415 - asyncua, only with an HMI

        config = load_hmi_config(Path(args.hmi_config))
        nodes = (*nodes, HMI_SERVER_NODE)
        overrides[HMI_SERVER_NODE] = {"hmi_config": str(Path(args.hmi_config).resolve())}
        cranes = cranes or ",".join(c.namespace for c in config.cranes if c.namespace)
    if args.foxglove is not None:
        nodes = (*nodes, FOXGLOVE_NODE)
        overrides[FOXGLOVE_NODE] = {"port": str(args.foxglove), **({"cranes": cranes} if cranes else {})}
    return nodes


def _run_until_stopped(launcher: Launcher, command: str) -> int:
    stopping = False

    def stop(_sig: int, _frame: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    launcher.start()
    print(f"ladle-twin {command}: started {', '.join(launcher.nodes)} (Ctrl-C to stop)", flush=True)
    try:
        while not stopping and not launcher.failed:
            for event in launcher.poll():
                print(f"launcher: {event}", file=sys.stderr, flush=True)
            time.sleep(0.2)
    finally:
        launcher.stop()
    if launcher.misconfigured:
        print(f"error: ladle-twin {command}: {'; '.join(launcher.failed.values())}", file=sys.stderr,
              flush=True)
        return EXIT_BAD_INPUT
    if launcher.failed:
        print(f"error: ladle-twin {command}: {'; '.join(launcher.failed.values())} (see the node's log)",
              file=sys.stderr, flush=True)
        return EXIT_FAILED
    print(f"ladle-twin {command}: stopped", flush=True)
    return 0
