"""`ladle-twin`: replay, calibrate and report on recorded or synthetic charges, run the live twin,
and its plant-side trial tools. One module per command group (:mod:`.live`, :mod:`.offline`,
:mod:`.opcua`), loaded only when its command runs.

Exit codes: 0 success, 1 failure of the job itself (or a bug: an internal error), 2 bad input (a
bag that is not a bag, bad arguments, bad config), 130 interrupted.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import logging
import math
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from ladle_twin_ros.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    Terminated,
    stop_signal,
)
from ladle_twin_ros.cli.progress import MODES
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.graph import GraphError
from ladle_twin_ros.graph.domains import MAX_DOMAIN_ID
from ladle_twin_ros.history import HistoryError
from ladle_twin_ros.io.bag import BagError
from ladle_twin_ros.offline import BatchError
from ladle_twin_ros.topics import ESTIMATOR_NODE, TWIN_NODES, normalize_namespace


def _command(module: str, name: str) -> Callable[[argparse.Namespace], int]:
    """The command ``name`` of ``ladle_twin_ros.cli.<module>``, imported when it runs."""
    def run(args: argparse.Namespace) -> int:
        result: int = getattr(importlib.import_module(f"ladle_twin_ros.cli.{module}"), name)(args)
        return result
    return run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ladle-twin", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", help="plant YAML (default: the shipped reference_plant.yaml)")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_demo(sub)
    _add_replay(sub)
    _add_run(sub)
    _add_serve(sub)
    _add_hmi_certs(sub)
    _add_plc_certs(sub)
    _add_plc_sim(sub)
    _add_pour_plan(sub)
    calibrate = _offline_command(sub, "calibrate", "fit c per charge and over the set (Tables 3-4)")
    calibrate.add_argument("--json", action="store_true")
    _history_arg(calibrate)
    _add_history(sub)
    _add_batch(sub)
    report = _offline_command(sub, "report", "Fig. 14 style PNGs and a markdown table")
    report.add_argument("--out", default="out")
    report.add_argument("--history", metavar="URL",
                        help="store every charge's optimum c in this charge history (as calibrate) and add "
                             "the campaign page: each ladle's c over its charges there")
    return parser


def _add_demo(sub: Any) -> None:
    demo = sub.add_parser("demo", help="the main job on the shipped sample bags: DDS replay, "
                                       "calibration, report")
    demo.add_argument("--out", default="out", help="folder for the report (default: out)")
    _params_arg(demo)
    _progress_arg(demo)
    demo.set_defaults(func=_command("offline", "cmd_demo"))


def _add_replay(sub: Any) -> None:
    replay = sub.add_parser("replay", help="replay a charge bag through the twin")
    replay.add_argument("bag")
    replay.add_argument("--offline", action="store_true", help="in-process deterministic pipeline")
    replay.add_argument("--mode", choices=("hoist", "angle"), default="angle")
    replay.add_argument("--c", type=_c_value, default=None, help="flow resistance coefficient")
    replay.add_argument("--dt", type=float, default=None,
                        help="flow integration step, s (default: flow_node's integration_step, 0.01)")
    replay.add_argument("--time-step", type=float, default=None,
                        help="PyBullet step, s (default 0.001; up to 0.005 with the implicit stick phase)")
    replay.add_argument("--record", help="write the twin's outputs to this new bag")
    replay.add_argument("--estimate-c", action="store_true",
                        help="also estimate c online during each pour (estimator_node live; offline the "
                             "same estimator): c at 25/50/75 %% poured, the 30 s prediction error, the "
                             "twin following the estimate (offline)")
    replay.add_argument("--adapt-c", action="store_true",
                        help="the live twin's flow follows the online estimate of c (implies --estimate-c)")
    replay.add_argument("--json", action="store_true",
                        help="print {\"charges\": [...]}: per charge where it is, what was poured, its "
                             "errors, the c used and the c that fits it best")
    replay.add_argument("--bag-namespace", type=_namespace, default=None,
                        help="namespace of the inputs in the bag when it is not --namespace (e.g. '/' to "
                             "replay a bag's /crane/... as crane /crane2)")
    isolation = replay.add_mutually_exclusive_group()
    isolation.add_argument("--attach", action="store_true",
                           help="start no nodes: play into a graph already running in the environment's "
                                "ROS domain (`ladle-twin run --use-sim-time`, on one host or several), "
                                "started for this replay with the same --params")
    isolation.add_argument("--domain-id", type=_domain_id, default=None,
                           help="ROS domain of the replay's graph (default: a random one of "
                                f"1-{MAX_DOMAIN_ID} other than ROS_DOMAIN_ID, this host only)")
    isolation.add_argument("--shared-domain", action="store_true",
                           help="replay in the environment's ROS domain and discovery range (to watch it "
                                "from other tools); refused if another graph shares the topics")
    pace = replay.add_mutually_exclusive_group()
    pace.add_argument("--fast", action="store_true", help="as fast as the graph keeps up (lockstep)")
    pace.add_argument("--rate", type=float, default=1.0, help="times real time (default 1)")
    _graph_args(replay)
    _progress_arg(replay)
    _history_arg(replay)
    replay.set_defaults(func=_command("live", "cmd_replay"))


def _add_run(sub: Any) -> None:
    run = sub.add_parser("run", help="start the twin's nodes for live shadowing (+ PLC, HMI, Foxglove)")
    _history_arg(run)
    run.add_argument("--mode", choices=("hoist", "angle"), default="angle")
    run.add_argument("--c", type=_c_value, default=None, help="flow resistance coefficient")
    run.add_argument("--time-step", type=float, default=None,
                     help="PyBullet step, s (default 0.001; up to 0.005 with the implicit stick phase)")
    run.add_argument("--use-sim-time", action="store_true")
    run.add_argument("--estimate-c", action="store_true",
                     help="also start estimator_node: c online during the pour, twin/flow_estimate")
    run.add_argument("--adapt-c", action="store_true",
                     help="the flow follows the online estimate of c (implies --estimate-c)")
    run.add_argument("--pour-control", action="store_true",
                     help="also start pour_controller_node: crane/pour_target -> crane/hoist_cmd "
                          "(docs/pour_control.md)")
    run.add_argument("--plc-config", help="also start plc_bridge_node with this PLC tag map "
                                          "(e.g. config/plc_reference.yaml)")
    run.add_argument("--nodes", type=_node_list, default=None, metavar="NODE,NODE",
                     help="start only these of the twin's nodes (the rest run on other hosts), e.g. "
                          "crane_model_node,friction_node; '' for none (a PLC gateway host: the bridge)")
    run.add_argument("--runway-position", type=float, default=None, metavar="M",
                     help="where this crane's bridge stands along the runway in the shared TF tree (m)")
    _server_args(run)
    _graph_args(run)
    run.set_defaults(func=_command("live", "cmd_run"))


def _add_serve(sub: Any) -> None:
    serve = sub.add_parser("serve", help="the HMI OPC UA server and/or Foxglove alone, for several cranes "
                                         "(each its own `ladle-twin run --namespace`)")
    _server_args(serve)
    serve.add_argument("--cranes", type=_namespace_list, default=None, metavar="NS,NS",
                       help="the cranes' namespaces Foxglove shows (default: the HMI config's cranes)")
    _params_arg(serve)
    serve.add_argument("--log-dir", help="write each node's output to DIR/<node>.log")
    serve.set_defaults(func=_command("live", "cmd_serve"))


def _add_hmi_certs(sub: Any) -> None:
    certs = sub.add_parser("hmi-certs", help="self-signed certificates and an HMI config for trials")
    certs.add_argument("dir", help="folder to write them to")
    certs.add_argument("--host", default="localhost", help="DNS name in the certificates (default localhost)")
    certs.set_defaults(func=_command("opcua", "cmd_hmi_certs"))


def _add_plc_certs(sub: Any) -> None:
    plc_certs = sub.add_parser("plc-certs", help="self-signed certificates, a secure plc-sim and a bridge "
                                                 "config for trials")
    plc_certs.add_argument("dir", help="folder to write them to")
    plc_certs.add_argument("--host", default="localhost",
                           help="DNS name in the certificates (default localhost)")
    plc_certs.set_defaults(func=_command("opcua", "cmd_plc_certs"))


def _add_plc_sim(sub: Any) -> None:
    sim = sub.add_parser("plc-sim", help="an OPC UA server playing a bag's inputs as crane PLC tags")
    sim.add_argument("bag")
    sim.add_argument("--plc-config", help="tag map YAML (default: config/plc_reference.yaml)")
    sim.add_argument("--endpoint", help="opc.tcp URL to listen on (default: the config's endpoint)")
    sim.add_argument("--rate", type=float, default=1.0, help="times real time (default 1)")
    sim.add_argument("--loop", action="store_true", help="start over at the end of the bag")
    sim.add_argument("--tag-skew-ms", type=float, default=0.0,
                     help="stamp the k-th tag of a message k times this after the first, as a PLC that "
                          "stamps each tag when it reads it (default 0: one stamp per sample)")
    _namespace_arg(sim)
    sim.add_argument("--security", help="YAML with a security: mapping for the server (policies, "
                                        "certificate, users; see `ladle-twin plc-certs`); default: open")
    sim.add_argument("--epoch", type=float, default=None,
                     help="Unix time of the bag's start (default: --start-in s after the server is up); "
                          "give the first run's epoch to resume after a restart where the crane is by now")
    sim.add_argument("--start-in", type=float, default=2.0, metavar="S",
                     help="without --epoch: s between the server being up and the bag's start (default 2)")
    sim.set_defaults(func=_command("opcua", "cmd_plc_sim"))


def _add_pour_plan(sub: Any) -> None:
    plan = sub.add_parser("pour-plan", help="plan the tilt for a target flow and try it on the twin (hoist "
                                            "mode): target vs twin flow")
    plan.add_argument("--target-rate", type=float, required=True, metavar="KG_S", help="steady flow, kg/s")
    plan.add_argument("--ramp", type=float, default=10.0, metavar="S",
                      help="s from the flow's start to the steady rate (default 10)")
    plan.add_argument("--profile", help="CSV of time_s,rate_kg_s from the flow's start (instead of the ramp)")
    plan.add_argument("--total", type=float, default=None, metavar="KG",
                      help="hot metal to pour (default: the whole charge, tipped out at the end)")
    plan.add_argument("--charge", type=float, default=None, metavar="KG",
                      help="hot metal in the ladle (default: the plant's charge)")
    plan.add_argument("--c", type=_c_value, default=None, help="c the plan assumes (default: the plant's)")
    plan.add_argument("--plant-c", type=_c_value, default=None,
                      help="c the twin standing for the real ladle pours at (default: --c)")
    plan.add_argument("--out", required=True, help="the bag of the plan's commands to write")
    plan.add_argument("--json", action="store_true", help="print the result as JSON")
    plan.add_argument("--plot", help="PNG: target and twin flow, tilt, hoist and trolley commands")
    _params_arg(plan)
    plan.set_defaults(func=_command("control", "cmd_pour_plan"))


def _add_history(sub: Any) -> None:
    history = sub.add_parser("history", help="the charges stored in a charge history database")
    history.add_argument("--history", required=True, metavar="URL",
                         help="an SQLite file's path, or postgresql://user@host/db")
    history.add_argument("--ladle", help="only this ladle's charges")
    history.add_argument("--since", help="charges hooked at or after this ISO 8601 time (a bag not dated by "
                                         "the plant's clock: stored at or after it)")
    history.add_argument("--until", help="charges hooked before this ISO 8601 time (or stored before it)")
    history.add_argument("--json", action="store_true", help='print {"charges": [...], "ladles": {...}}')
    history.add_argument("--csv", metavar="FILE", help="also write the charges to this CSV file")
    history.add_argument("--parquet", metavar="FILE", help="also write the charges to this Parquet file")
    history.add_argument("--plot", metavar="PNG", help="also draw each ladle's optimum c over its charges")
    history.set_defaults(func=_command("history", "cmd_history"))


def _add_batch(sub: Any) -> None:
    batch = sub.add_parser("batch", help="every charge of many bags replayed offline and calibrated on Dask, "
                                         "into the charge history")
    batch.add_argument("bags", nargs="+", metavar="BAG_OR_DIR",
                       help="bags (rosbag2 folders, .mcap or .db3 files) and folders searched for them")
    batch.add_argument("--history", metavar="URL", help="the charge history to store them in (default: the "
                                                        "params file's history_node: history)")
    cluster = batch.add_mutually_exclusive_group()
    cluster.add_argument("--workers", type=int, default=None, metavar="N",
                         help="worker processes of a Dask LocalCluster on this machine (default: one a core)")
    cluster.add_argument("--scheduler", metavar="tcp://HOST:8786",
                         help="an existing Dask cluster's scheduler (`dask scheduler` + `dask worker` on the "
                              "plant's machines; each worker reads the bags at the paths given here)")
    batch.add_argument("--mode", choices=("angle", "hoist"), default="angle")
    batch.add_argument("--force", action="store_true",
                       help="replay the bags this twin version has already stored too (e.g. after a change "
                            "of the plant config, which the history does not record)")
    batch.add_argument("--json", action="store_true",
                       help='print {"bags", "charges", "stored", "skipped", "failed": [{"bag", "error"}], '
                            '"cpu_s"}')
    _namespace_arg(batch)
    _params_arg(batch)
    _progress_arg(batch)
    batch.set_defaults(func=_command("batch", "cmd_batch"))


def _history_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--history", metavar="URL", help="store every charge in this charge history: an "
                                                        "SQLite file's path, or postgresql://user@host/db")


def _offline_command(sub: Any, name: str, text: str) -> argparse.ArgumentParser:
    """An offline command over a set of bags (its own options added by the caller)."""
    cmd: argparse.ArgumentParser = sub.add_parser(name, help=text)
    cmd.add_argument("bags", nargs="+")
    _namespace_arg(cmd)
    _params_arg(cmd)
    _progress_arg(cmd)
    cmd.set_defaults(func=_command("offline", f"cmd_{name}"))
    return cmd


def _server_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hmi-config", help="start hmi_server_node (OPC UA for HMI/SCADA) with this config "
                                             "(see `ladle-twin hmi-certs`; cranes: one object per crane)")
    parser.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                        help="serve the topics to Foxglove on ws://127.0.0.1:PORT (default 8765); "
                             "layout: config/foxglove_layout.json")


def _node_list(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    known = (*TWIN_NODES, ESTIMATOR_NODE)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown node {', '.join(unknown)}: the twin's nodes are "
                                         f"{', '.join(known)} (PLC, HMI and Foxglove have options)")
    return names


def _namespace_list(text: str) -> list[str]:
    return [_namespace(ns) for ns in text.split(",") if ns.strip()]


def _progress_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--progress", choices=MODES, default="auto",
                        help="auto: progress on stderr when it is a terminal (default); lines: a plain "
                             "line every 10 s of bag or every charge, also in a log or pipe; off")


def _graph_args(parser: argparse.ArgumentParser) -> None:
    _params_arg(parser)
    _namespace_arg(parser)
    parser.add_argument("--log-dir", help="write each node's output to DIR/<node>.log")


def _params_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", help="node parameter YAML (default: the shipped config/twin.yaml); "
                                         "the offline commands take the flow's from it")


def _namespace_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--namespace", type=_namespace, default="",
                        help="ROS namespace of the crane, e.g. /crane2: its inputs are read from the bag "
                             "as /crane2/crane/... (default: /crane/...)")


def _namespace(text: str) -> str:
    try:
        return normalize_namespace(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _domain_id(text: str) -> int:
    value = int(text)
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise argparse.ArgumentTypeError(f"domain id must be in 0..{MAX_DOMAIN_ID}, got {text}")
    return value


def _c_value(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"c must be in (0, 1], got {text}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING)
    args = build_parser().parse_args(argv)

    def terminate(signum: int, _frame: object) -> None:
        raise stop_signal(signum)

    signal.signal(signal.SIGTERM, terminate)  # commands with a graph take it at their next poll
    try:
        result: int = args.func(args)
    except (BagError, InputError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError:  # not one of the project's checks: a bug, not the user's input

        traceback.print_exc()
        print(f"error: ladle-twin {args.command}: internal error (a bug; please report it with the "
              "traceback above)", file=sys.stderr)
        return EXIT_FAILED
    except (GraphError, HistoryError, BatchError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:  # the machine's part: a port in use (configuration), a disk full, ...
        if exc.errno == errno.EADDRINUSE:
            print(f"error: ladle-twin {args.command}: {exc.strerror} (another program holds the port: "
                  "set another endpoint)", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"error: ladle-twin {args.command}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except Terminated:
        print(f"ladle-twin {args.command}: stopped (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:  # Ctrl-C is a normal way to stop; what was recorded is closed
        print(f"ladle-twin {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return result
