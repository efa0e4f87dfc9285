"""The plant-side trial tools: ``plc-sim``, ``plc-certs``, ``hmi-certs`` (OPC UA)."""

from __future__ import annotations

import argparse
import asyncio
import math
import secrets
import signal
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

import yaml

from ladle_twin_ros.cli.common import stop_signal
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.opcua.certs import (
    CLIENT_URI,
    PLC_BRIDGE_URI,
    PLC_SIM_URI,
    SERVER_URI,
    make_trial_certificates,
)
from ladle_twin_ros.opcua.hmi_server import load_hmi_config
from ladle_twin_ros.opcua.plc_sim import run_plc_sim, tag_events
from ladle_twin_ros.opcua.plc_tags import load_plc_config
from ladle_twin_ros.opcua.security import load_server_security
from ladle_twin_ros.resources import config_path

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def cmd_plc_sim(args: argparse.Namespace) -> int:
    config = load_plc_config(Path(args.plc_config) if args.plc_config
                             else config_path("plc_reference.yaml"))
    if args.rate <= 0 or not math.isfinite(args.rate):
        raise InputError(f"--rate must be > 0, got {args.rate}")
    if not 0.0 <= args.tag_skew_ms <= 1000.0:
        raise InputError(f"--tag-skew-ms must be in [0, 1000], got {args.tag_skew_ms}")

    security = None
    if args.security:

        security = load_server_security(Path(args.security), "plc-sim security",
                                        "`ladle-twin plc-certs DIR` makes a self-signed set for trials")
    # the whole bag is read before the server starts: a bad bag fails here, in one line
    events = tag_events(read_charge(Path(args.bag), args.namespace), config, args.tag_skew_ms / 1000.0)
    policies = ", ".join(security.policies) if security else "None, anonymous"

    def announce(epoch: float) -> None:  # once the server is up: the bag starts --start-in s later
        print(f"plc-sim: serving {args.bag} as OPC UA tags at {args.endpoint or config.endpoint} "
              f"({policies}; rate {args.rate:g}{', looping' if args.loop else ''}); bag start at Unix time "
              f"{epoch:.3f} (--epoch {epoch:.3f} resumes there after a restart)", flush=True)

    stopped_by = asyncio.run(_until_stopped(run_plc_sim(
        events, config, args.endpoint, args.rate, args.loop, epoch=args.epoch, security=security,
        start_in=args.start_in, announce=announce)))
    if stopped_by is not None:
        raise stop_signal(stopped_by)  # the server is closed: said as every command says a stop
    print("plc-sim: done", flush=True)
    return 0


async def _until_stopped(server: Coroutine[Any, Any, None]) -> int | None:
    """Run ``server`` until it ends or SIGINT/SIGTERM cancels it, at one of its awaits: a stop
    raised wherever Python is could cut asyncua off inside a call (a client's write being
    dispatched) and leave its shutdown waiting on that for ever. The signal, or None."""
    loop = asyncio.get_running_loop()
    task = asyncio.ensure_future(server)
    stopped_by: list[int] = []

    def stop(signum: int) -> None:
        stopped_by.append(signum)
        task.cancel()

    for signum in STOP_SIGNALS:
        loop.add_signal_handler(signum, stop, signum)
    try:
        await task
    except asyncio.CancelledError:
        if not stopped_by:
            raise
    finally:
        for signum in STOP_SIGNALS:
            loop.remove_signal_handler(signum)
    return stopped_by[0] if stopped_by else None


def cmd_plc_certs(args: argparse.Namespace) -> int:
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


def cmd_hmi_certs(args: argparse.Namespace) -> int:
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
