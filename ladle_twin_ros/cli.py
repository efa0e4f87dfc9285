"""`ladle-twin`: replay, calibrate and report on recorded or synthetic charges.

Exit codes: 0 success, 1 failure of the job itself, 2 bad input (a bag that is
not a bag, bad arguments, bad config).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ladle_twin_ros.core.plant import Plant, load_plant
from ladle_twin_ros.io.bag import BagError, BagMessage
from ladle_twin_ros.launcher import NODES, GraphError
from ladle_twin_ros.params import FlowParams, TwinParams, load_twin_params
from ladle_twin_ros.topics import normalize_namespace

if TYPE_CHECKING:
    from ladle_twin_ros.io.charge import ChargeRecord

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
MAX_DOMAIN_ID = 101  # the largest ROS domain id Fast DDS's default port mapping allows on Linux
EXIT_INTERRUPTED = 130  # as a shell reports a process stopped by SIGINT


def _plant(args: argparse.Namespace) -> Plant:
    return load_plant(Path(args.plant) if args.plant else None)


def _sample_bags() -> list[Path]:
    from ladle_twin_ros.resources import share_dir  # noqa: PLC0415

    bags = sorted(p for p in (share_dir() / "bags").iterdir() if (p / "metadata.yaml").is_file())
    if not bags:
        raise FileNotFoundError("no sample bags in the package's bags/ folder")
    return bags


def _cmd_replay(args: argparse.Namespace) -> int:
    from ladle_twin_ros.io.charge import charge_record, check_replayable, read_inputs  # noqa: PLC0415
    from ladle_twin_ros.pipeline import replay_angle  # noqa: PLC0415

    bag = Path(args.bag)
    if args.record and Path(args.record).exists():
        raise ValueError(f"--record {args.record} exists: give a new path (a bag is never overwritten)")
    if args.offline and args.mode == "angle" and args.time_step is not None:
        raise ValueError("--time-step is the crane model's step: it applies to --mode hoist or the live "
                         "graph, not to the offline angle-driven flow (see --dt)")
    params = _check_graph_config(args)
    bag_ns = args.namespace if args.bag_namespace is None else args.bag_namespace
    # the whole bag is read and checked before anything runs (before any node starts, live)
    inputs = read_inputs(bag, bag_ns)
    record = charge_record(inputs, bag, bag_ns)
    check_replayable(record, args.mode, bag, bag_ns)
    from ladle_twin_ros.pipeline import check_charge  # noqa: PLC0415

    plant = _plant(args)
    check_charge(record, plant, params.flow_node)
    if not args.offline:
        return _replay_live(args, inputs, params)
    c = params.flow_node.coefficient(plant.flow_resistance_coefficient)
    if args.mode == "angle":
        res = replay_angle(record, plant, c, params.flow_node)
    else:
        from ladle_twin_ros.pipeline import replay_hoist  # noqa: PLC0415

        res = replay_hoist(record, plant, c, params)
    if args.record:
        from ladle_twin_ros.io.outputs import write_offline_outputs  # noqa: PLC0415

        write_offline_outputs(Path(args.record), record, res.curve, res.initial_hm_mass, plant,
                              args.namespace)
    print(f"{args.bag}: c = {c:.3f}, initial HM {res.initial_hm_mass / 1e3:.1f} t (from the load cells)")
    print(f"  error % over the pour: {res.error.error_percent:.2f}  "
          f"first 75 %: {res.error.error_percent_first75:.2f}  ({res.error.samples} load cell samples)")
    dropped = {**record.rejected, **res.curve.rejected}
    if dropped:
        print(f"  dropped samples: {dropped}")
    return 0


def _twin_params(args: argparse.Namespace) -> TwinParams:
    """The nodes' parameters, for the nodes, the offline pipeline and the player alike: the
    ``--params`` file (default config/twin.yaml) with the command line's changes, all checked."""
    params = load_twin_params(_params_file(args), "--params file")
    changes = [("crane_model_node", "--time-step", "time_step", getattr(args, "time_step", None)),
               ("flow_node", "--mode", "mode", getattr(args, "mode", None)),
               ("flow_node", "--c", "flow_resistance_coefficient", getattr(args, "c", None)),
               ("flow_node", "--dt", "integration_step", getattr(args, "dt", None))]
    if args.plant:
        plant_file = str(Path(args.plant).resolve())
        changes += [(node, "--plant", "plant_file", plant_file) for node in NODES]
    for node, option, name, value in changes:
        if value is None:
            continue
        try:
            params = params.with_values(node, **{name: value})
        except ValueError as exc:
            raise ValueError(f"{option}: {exc}") from None
    return params


def _check_graph_config(args: argparse.Namespace) -> TwinParams:
    """What the nodes will load, checked before any of them starts (a node that cannot start
    would only print a traceback into its log and be restarted in vain)."""
    _plant(args)
    return _twin_params(args)


def _params_file(args: argparse.Namespace) -> Path:
    from ladle_twin_ros.resources import config_path  # noqa: PLC0415

    return Path(args.params) if args.params else config_path("twin.yaml")


def _isolate(args: argparse.Namespace) -> str:
    """Put this process and the nodes it starts in the replay's own ROS domain, discovered on
    this host only, so no other graph can mix into the result (nor this replay's inputs reach a
    live twin); ``--shared-domain`` keeps the environment's. Returns how, for the log."""
    import os  # noqa: PLC0415

    if args.shared_domain:
        return f"in the environment's ROS domain {os.environ.get('ROS_DOMAIN_ID', '0')}"
    domain = args.domain_id if args.domain_id is not None else _claim_domain(
        int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return f"in ROS domain {domain} of its own, this host only (ROS_DOMAIN_ID={domain} to watch it)"


_claimed: list[object] = []  # the open lock file of this process's domain, held until it exits


def _claim_domain(current: int) -> int:
    """A random ROS domain (not ``current``) that no other replay on this host holds: each holds
    an flock on ``<tmp>/ladle_twin_domains/<id>.lock`` while it runs, released when it exits."""
    import fcntl  # noqa: PLC0415
    import random  # noqa: PLC0415
    import tempfile  # noqa: PLC0415

    folder = Path(tempfile.gettempdir()) / "ladle_twin_domains"
    folder.mkdir(exist_ok=True)
    candidates = [d for d in range(1, MAX_DOMAIN_ID + 1) if d != current]
    random.SystemRandom().shuffle(candidates)
    for domain in candidates:
        lock = (folder / f"{domain}.lock").open("w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _claimed.append(lock)
        return domain
    raise GraphError(f"all ROS domains 1-{MAX_DOMAIN_ID} are held by other replays on this host")


def _replay_live(args: argparse.Namespace, inputs: list[tuple[str, BagMessage]], params: TwinParams) -> int:
    from ladle_twin_ros.launcher import Launcher  # noqa: PLC0415

    bag = Path(args.bag)
    if args.rate <= 0 or not math.isfinite(args.rate):
        raise ValueError(f"--rate must be > 0, got {args.rate}")
    print(f"replay: {bag} {_isolate(args)}", flush=True)
    launcher = Launcher(_params_file(args), namespace=args.namespace, use_sim_time=True,
                        overrides=params.overrides(), log_dir=Path(args.log_dir) if args.log_dir else None)
    launcher.start()  # the nodes start up while this process loads rclpy and the player
    try:
        import rclpy  # noqa: PLC0415
        from rclpy.utilities import try_shutdown  # noqa: PLC0415

        from ladle_twin_ros.replay import replay  # noqa: PLC0415

        def poll() -> bool:
            events = launcher.poll()
            for event in events:
                print(f"launcher: {event}", file=sys.stderr)
            return bool(events)  # a node died: the player waits for it to rejoin

        def progress(t: float) -> None:
            print(f"replay: t = {t:.0f} s", flush=True)

        rclpy.init()
        try:
            result = replay(inputs, params, fast=args.fast, rate=args.rate,
                            record=Path(args.record) if args.record else None, namespace=args.namespace,
                            poll=poll, progress=progress)
        finally:
            try_shutdown()
    finally:
        launcher.stop()
    print(f"{bag}: replayed {result.sim_time:.1f} s of bag in {result.wall_time:.1f} s through the DDS graph "
          f"(mode {args.mode}{', fast' if args.fast else f', rate {args.rate:g}'})")
    if args.record:
        print(f"  recorded: {result.outputs}")
    cmp = result.last_comparison
    if cmp is None:
        print("error: the graph produced no weight comparison", file=sys.stderr)
        return EXIT_FAILED
    print(f"  error % over the pour: {cmp.mean_error_percent:.2f}  first 75 %: "
          f"{cmp.mean_error_percent_first75:.2f}  ({cmp.sample_count} load cell samples)")
    restarts = {n.name: len(n.exits) for n in launcher.nodes.values() if n.exits}
    if restarts:
        print(f"  restarted nodes: {restarts} (flow and comparator resume from their checkpoints)")
    if args.mode == "hoist" and "crane_model_node" in restarts:
        print("error: the crane model restarted mid-replay and lost its state (it starts over upright): "
              "this hoist-mode result is not valid", file=sys.stderr)
        return EXIT_FAILED
    late = {k: v for k, v in result.lateness.items() if v}
    if result.sync_timeouts or (args.mode == "hoist" and late):
        why = (f"did not answer within 30 s {result.sync_timeouts} times" if result.sync_timeouts else
               f"did not keep up with the clock ({', '.join(f'{k} {v}' for k, v in late.items())})")
        pace = "" if args.fast else f" at --rate {args.rate:g}; try a lower rate or --fast"
        print(f"error: the graph {why}{pace}: this result is not valid", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    import signal  # noqa: PLC0415
    import time  # noqa: PLC0415

    from ladle_twin_ros.launcher import Launcher  # noqa: PLC0415

    overrides = _check_graph_config(args).overrides()
    nodes: tuple[str, ...] = NODES
    if args.plc_config:
        from ladle_twin_ros.io.plc_tags import load_plc_config  # noqa: PLC0415

        load_plc_config(Path(args.plc_config))  # a bad config fails here, before any node starts
        nodes = (*nodes, "plc_bridge_node")
        overrides["plc_bridge_node"] = {"plc_config": str(Path(args.plc_config).resolve())}
    if args.hmi_config:
        from ladle_twin_ros.io.hmi_server import load_hmi_config  # noqa: PLC0415

        load_hmi_config(Path(args.hmi_config))
        nodes = (*nodes, "hmi_server_node")
        overrides["hmi_server_node"] = {"hmi_config": str(Path(args.hmi_config).resolve())}
    if args.foxglove is not None:
        nodes = (*nodes, "foxglove_node")
        overrides["foxglove_node"] = {"port": str(args.foxglove)}
    launcher = Launcher(_params_file(args), namespace=args.namespace, use_sim_time=args.use_sim_time,
                        overrides=overrides, nodes=nodes,
                        log_dir=Path(args.log_dir) if args.log_dir else None)
    stopping = False

    def stop(_sig: int, _frame: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    launcher.start()
    print(f"ladle-twin run: started {', '.join(launcher.nodes)} (Ctrl-C to stop)", flush=True)
    try:
        while not stopping and not launcher.failed:
            for event in launcher.poll():
                print(f"launcher: {event}", file=sys.stderr, flush=True)
            time.sleep(0.2)
    finally:
        launcher.stop()
    if launcher.failed:
        print(f"error: ladle-twin run: {'; '.join(launcher.failed.values())} (see the node's log)",
              file=sys.stderr, flush=True)
        return 1
    print("ladle-twin run: stopped", flush=True)
    return 0


def _cmd_plc_sim(args: argparse.Namespace) -> int:
    import asyncio  # noqa: PLC0415
    import time  # noqa: PLC0415

    from ladle_twin_ros.io.plc_sim import run_plc_sim, tag_events  # noqa: PLC0415
    from ladle_twin_ros.io.plc_tags import load_plc_config  # noqa: PLC0415
    from ladle_twin_ros.resources import config_path  # noqa: PLC0415

    config = load_plc_config(Path(args.plc_config) if args.plc_config
                             else config_path("plc_reference.yaml"))
    if args.rate <= 0 or not math.isfinite(args.rate):
        raise ValueError(f"--rate must be > 0, got {args.rate}")
    from ladle_twin_ros.io.charge import read_charge  # noqa: PLC0415

    security = None
    if args.security:
        from ladle_twin_ros.io.opcua_security import load_server_security  # noqa: PLC0415

        security = load_server_security(Path(args.security), "plc-sim security",
                                        "`ladle-twin plc-certs DIR` makes a self-signed set for trials")
    # the whole bag is read before the server starts: a bad bag fails here, in one line
    events = tag_events(read_charge(Path(args.bag), args.namespace), config)
    # the bag starts a moment from now, once the server is up
    epoch = args.epoch if args.epoch is not None else time.time() + 2.0
    policies = ", ".join(security.policies) if security else "None, anonymous"
    print(f"plc-sim: serving {args.bag} as OPC UA tags at {args.endpoint or config.endpoint} "
          f"({policies}; rate {args.rate:g}{', looping' if args.loop else ''}); bag start at Unix time "
          f"{epoch:.3f} (--epoch {epoch:.3f} resumes there after a restart)", flush=True)
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(run_plc_sim(events, config, args.endpoint, args.rate, args.loop, epoch=epoch,
                                security=security))
    print("plc-sim: done", flush=True)
    return 0


def _cmd_plc_certs(args: argparse.Namespace) -> int:
    import secrets  # noqa: PLC0415

    import yaml  # noqa: PLC0415

    from ladle_twin_ros.io.certs import PLC_BRIDGE_URI, PLC_SIM_URI, make_trial_certificates  # noqa: PLC0415
    from ladle_twin_ros.io.opcua_security import load_server_security  # noqa: PLC0415
    from ladle_twin_ros.io.plc_tags import load_plc_config  # noqa: PLC0415
    from ladle_twin_ros.resources import config_path  # noqa: PLC0415

    folder = Path(args.dir).resolve()
    certs = make_trial_certificates(folder, args.host, ("plc_sim", PLC_SIM_URI),
                                    ("plc_bridge", PLC_BRIDGE_URI))
    password = secrets.token_urlsafe(16)
    sim = folder / "plc_sim.yaml"
    sim.write_text("# made by `ladle-twin plc-certs`: security of `ladle-twin plc-sim --security` (trials)\n"
                   + yaml.safe_dump({"security": {
                       "policies": ["Basic256Sha256_Sign", "Basic256Sha256_SignAndEncrypt"],
                       "certificate": certs.server_certificate.name,
                       "private_key": certs.server_private_key.name,
                       "trusted_clients": certs.trusted_clients.name, "users": {"operator": password}}},
                       sort_keys=False), encoding="utf-8")
    tree = yaml.safe_load(config_path("plc_reference.yaml").read_text(encoding="utf-8"))
    tree["security"].update(policy="Basic256Sha256", mode="SignAndEncrypt", username="operator",
                            password=password, certificate=certs.client_certificate.name,
                            private_key=certs.client_private_key.name,
                            trusted_servers=certs.trusted_servers.name)
    bridge = folder / "plc.yaml"
    bridge.write_text("# made by `ladle-twin plc-certs` from config/plc_reference.yaml (self-signed, for "
                      "trials)\n" + yaml.safe_dump(tree, sort_keys=False), encoding="utf-8")
    for path in (sim, bridge):
        path.chmod(0o600)  # they hold the password
    load_server_security(sim, "plc-sim security")
    load_plc_config(bridge)
    print(f"plc-certs: plc-sim {certs.server_certificate.name} ({PLC_SIM_URI}), bridge "
          f"{certs.client_certificate.name} ({PLC_BRIDGE_URI}), each trusting the other; user operator")
    print(f"  plc-sim: ladle-twin plc-sim BAG --plc-config {bridge} --security {sim}")
    print(f"  bridge:  ladle-twin run --plc-config {bridge}")
    return 0


def _cmd_hmi_certs(args: argparse.Namespace) -> int:
    import yaml  # noqa: PLC0415

    from ladle_twin_ros.io.certs import CLIENT_URI, SERVER_URI, make_trial_certificates  # noqa: PLC0415
    from ladle_twin_ros.io.hmi_server import load_hmi_config  # noqa: PLC0415
    from ladle_twin_ros.resources import config_path  # noqa: PLC0415

    folder = Path(args.dir).resolve()
    certs = make_trial_certificates(folder, args.host)
    tree = yaml.safe_load(config_path("hmi_reference.yaml").read_text(encoding="utf-8"))
    tree["application_uri"] = SERVER_URI
    tree["security"].update(certificate=str(certs.server_certificate),
                            private_key=str(certs.server_private_key),
                            trusted_clients=str(certs.trusted_clients))
    config = folder / "hmi.yaml"
    config.write_text("# made by `ladle-twin hmi-certs` from config/hmi_reference.yaml (self-signed, "
                      "for trials)\n" + yaml.safe_dump(tree, sort_keys=False), encoding="utf-8")
    load_hmi_config(config)
    print(f"hmi-certs: server {certs.server_certificate.name} ({SERVER_URI}), trial client "
          f"{certs.client_certificate.name} ({CLIENT_URI}, trusted in {certs.trusted_clients})")
    print(f"  config: {config}\n  start: ladle-twin run --hmi-config {config}")
    print(f"  a client connects with Basic256Sha256/SignAndEncrypt, application URI {CLIENT_URI}, "
          f"certificate {certs.client_certificate} and key {certs.client_private_key} "
          "(also as its X509 identity)")
    return 0


def _angle_charges(bags: list[Path], namespace: str, plant: Plant, flow: FlowParams) -> list[ChargeRecord]:
    """Each bag's charge, checked for what the angle-driven (offline) model needs."""
    from ladle_twin_ros.io.charge import check_replayable, read_charge  # noqa: PLC0415
    from ladle_twin_ros.pipeline import check_charge  # noqa: PLC0415

    records = []
    for bag in bags:
        records.append(read_charge(bag, namespace))
        check_replayable(records[-1], "angle", bag, namespace)
        try:
            check_charge(records[-1], plant, flow)
        except ValueError as exc:
            raise ValueError(f"{bag}: {exc}") from exc
    return records


def _angle_flow(args: argparse.Namespace) -> FlowParams:
    """The flow's parameters for the angle-driven (offline) commands."""
    return dataclasses.replace(_twin_params(args).flow_node, mode="angle")


def _calibrate(bags: list[Path], plant: Plant, namespace: str, flow: FlowParams) -> dict[str, object]:
    from ladle_twin_ros.pipeline import calibrate_set  # noqa: PLC0415

    charges = _angle_charges(bags, namespace, plant, flow)
    result = calibrate_set({str(bag): rec for bag, rec in zip(bags, charges, strict=True)}, plant, flow)
    per_bag: dict[str, object] = {}
    for bag, cal in result.charges.items():
        at_mean = result.at_mean_c[bag]
        per_bag[bag] = {
            "best_c": cal.best_sweep.c,
            "error_percent": cal.best_sweep.error_percent,
            "error_percent_first75": cal.best_sweep.error_percent_first75,
            "optimum_c": cal.optimum.c,
            "optimum_error_percent": cal.optimum.error_percent,
            "optimum_error_percent_first75": cal.optimum.error_percent_first75,
            "sweep": {f"{e.c:.1f}": e.error_percent for e in cal.sweep},
            "error_percent_at_mean_c": at_mean.error_percent,
            "error_percent_first75_at_mean_c": at_mean.error_percent_first75,
        }
    return {"bags": per_bag, "mean_c": result.mean_c}


def _cmd_calibrate(args: argparse.Namespace) -> int:
    result = _calibrate([Path(b) for b in args.bags], _plant(args), args.namespace, _angle_flow(args))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print("charge: best c (sweep 1.0..0.2) / error %, continuous optimum, first-75 % error, error at mean c")
    for bag, r in result["bags"].items():  # type: ignore[attr-defined]
        print(f"  {bag}: c={r['best_c']:.1f} {r['error_percent']:.2f} %, optimum c={r['optimum_c']:.3f} "
              f"{r['optimum_error_percent']:.2f} %, first-75 % {r['error_percent_first75']:.2f} %, "
              f"at mean c {r['error_percent_at_mean_c']:.2f} %")
    print(f"mean c = {result['mean_c']:.3f}")
    return 0


def _charge_names(bags: list[Path]) -> list[str]:
    """A name per bag for the report: a bare .mcap file by its stem, a rosbag2 folder by its
    name; bags of the same name get their parent folders' names in front until they differ."""
    def name(bag: Path, depth: int) -> str:
        own = bag.stem if bag.is_file() else bag.name
        parents = [p.name for p in bag.resolve().parents][:depth]
        return "_".join([*reversed(parents), own])

    depth = 0
    while len({name(b, depth) for b in bags}) < len({b.resolve() for b in bags}) and depth < 32:
        depth += 1
    return [name(b, depth) for b in bags]


def _report(bags: list[Path], plant: Plant, out: Path, flow: FlowParams, namespace: str = "") -> list[Path]:
    from ladle_twin_ros.pipeline import calibrate_set  # noqa: PLC0415
    from ladle_twin_ros.report import ChargeReport, markdown_table, plot_charge  # noqa: PLC0415

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    records = dict(zip(_charge_names(bags), _angle_charges(bags, namespace, plant, flow), strict=True))
    out.mkdir(parents=True, exist_ok=True)
    result = calibrate_set(records, plant, flow)
    reports = []
    written = []
    for name, rec in records.items():
        at_mean = result.at_mean_c[name]
        reports.append(ChargeReport(name, result.charges[name], at_mean.error_percent,
                                    at_mean.error_percent_first75))
        written.append(plot_charge(name, rec, plant, out, flow))
    table = out / "report.md"
    table.write_text("# ladle_twin_ros validation report (angle-driven, offline)\n\n"
                     + markdown_table(reports, result.mean_c))
    written.append(table)
    return written


def _cmd_report(args: argparse.Namespace) -> int:
    for path in _report([Path(b) for b in args.bags], _plant(args), Path(args.out), _angle_flow(args),
                        args.namespace):
        print(f"wrote {path}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    import shutil  # noqa: PLC0415

    plant = _plant(args)
    bags = _sample_bags()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    first = bags[0]
    record = out / f"{first.name}_twin"
    shutil.rmtree(record, ignore_errors=True)
    print(f"ladle-twin demo 1/2: {first.name} through the live DDS graph (four node processes, "
          f"lockstep /clock), recording the twin's outputs to {record}", flush=True)
    # the replay command's own defaults (parsed, not copied), with the demo's plant
    live = build_parser().parse_args([*(["--plant", args.plant] if args.plant else []), "replay", str(first),
                                      "--fast", "--record", str(record),
                                      *(["--params", args.params] if args.params else [])])
    code = _cmd_replay(live)
    if code != 0:
        return code
    print("ladle-twin demo 2/2: offline calibration of c and the Fig. 14 / Tables 3-4 report "
          "on every sample charge", flush=True)
    from ladle_twin_ros.io.charge import read_charge  # noqa: PLC0415
    from ladle_twin_ros.pipeline import replay_angle  # noqa: PLC0415

    flow = _angle_flow(args)
    c = flow.coefficient(plant.flow_resistance_coefficient)
    for bag in bags:
        res = replay_angle(read_charge(bag), plant, c, flow)
        truth = json.loads((bag.parent / f"{bag.name}.truth.json").read_text())
        print(f"  {bag.name}: at c = {c:.2f} error {res.error.error_percent:.2f} % "
              f"(first 75 %: {res.error.error_percent_first75:.2f} %); true c of this synthetic "
              f"charge {truth['true_c']:.2f}")
    for path in _report(bags, plant, out, flow):
        print(f"  wrote {path}")
    print((out / "report.md").read_text())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ladle-twin", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", help="plant YAML (default: the shipped reference_plant.yaml)")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="the main job on the shipped sample bags: DDS replay, "
                                       "calibration, report")
    demo.add_argument("--out", default="out", help="folder for the report (default: out)")
    _params_arg(demo)
    demo.set_defaults(func=_cmd_demo)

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
    replay.add_argument("--bag-namespace", type=_namespace, default=None,
                        help="namespace of the inputs in the bag when it is not --namespace (e.g. '/' to "
                             "replay a bag's /crane/... as crane /crane2)")
    isolation = replay.add_mutually_exclusive_group()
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
    replay.set_defaults(func=_cmd_replay)

    run = sub.add_parser("run", help="start the twin's nodes for live shadowing (+ PLC, HMI, Foxglove)")
    run.add_argument("--mode", choices=("hoist", "angle"), default="angle")
    run.add_argument("--c", type=_c_value, default=None, help="flow resistance coefficient")
    run.add_argument("--use-sim-time", action="store_true")
    run.add_argument("--plc-config", help="also start plc_bridge_node with this PLC tag map "
                                          "(e.g. config/plc_reference.yaml)")
    run.add_argument("--hmi-config", help="also start hmi_server_node (OPC UA for HMI/SCADA) with this "
                                          "config (see `ladle-twin hmi-certs`)")
    run.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                     help="also serve the topics to Foxglove on ws://127.0.0.1:PORT (default 8765); "
                          "layout: config/foxglove_layout.json")
    _graph_args(run)
    run.set_defaults(func=_cmd_run)

    certs = sub.add_parser("hmi-certs", help="self-signed certificates and an HMI config for trials")
    certs.add_argument("dir", help="folder to write them to")
    certs.add_argument("--host", default="localhost", help="DNS name in the certificates (default localhost)")
    certs.set_defaults(func=_cmd_hmi_certs)

    plc_certs = sub.add_parser("plc-certs", help="self-signed certificates, a secure plc-sim and a bridge "
                                                 "config for trials")
    plc_certs.add_argument("dir", help="folder to write them to")
    plc_certs.add_argument("--host", default="localhost",
                           help="DNS name in the certificates (default localhost)")
    plc_certs.set_defaults(func=_cmd_plc_certs)

    sim = sub.add_parser("plc-sim", help="an OPC UA server playing a bag's inputs as crane PLC tags")
    sim.add_argument("bag")
    sim.add_argument("--plc-config", help="tag map YAML (default: config/plc_reference.yaml)")
    sim.add_argument("--endpoint", help="opc.tcp URL to listen on (default: the config's endpoint)")
    sim.add_argument("--rate", type=float, default=1.0, help="times real time (default 1)")
    sim.add_argument("--loop", action="store_true", help="start over at the end of the bag")
    _namespace_arg(sim)
    sim.add_argument("--security", help="YAML with a security: mapping for the server (policies, "
                                        "certificate, users; see `ladle-twin plc-certs`); default: open")
    sim.add_argument("--epoch", type=float, default=None,
                     help="Unix time of the bag's start (default: now); give the first run's epoch to "
                          "resume after a restart where the crane would be by now")
    sim.set_defaults(func=_cmd_plc_sim)

    cal = sub.add_parser("calibrate", help="fit c per charge and over the set (Tables 3-4)")
    cal.add_argument("bags", nargs="+")
    cal.add_argument("--json", action="store_true")
    _namespace_arg(cal)
    _params_arg(cal)
    cal.set_defaults(func=_cmd_calibrate)

    rep = sub.add_parser("report", help="Fig. 14 style PNGs and a markdown table")
    rep.add_argument("bags", nargs="+")
    rep.add_argument("--out", default="out")
    _namespace_arg(rep)
    _params_arg(rep)
    rep.set_defaults(func=_cmd_report)
    return parser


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
    import logging  # noqa: PLC0415

    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING)
    args = build_parser().parse_args(argv)
    try:
        result: int = args.func(args)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GraphError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:  # Ctrl-C is a normal way to stop; what was recorded is closed
        print(f"ladle-twin {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return result


if __name__ == "__main__":
    sys.exit(main())
