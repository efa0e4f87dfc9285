"""What the commands share: the plant, the nodes' parameters with the command line's changes,
the sample bags, the exit codes."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from ladle_twin_ros.core.plant import Plant, load_plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.params import TwinParams, load_twin_params
from ladle_twin_ros.resources import config_path, share_dir
from ladle_twin_ros.topics import (
    CRANE_MODEL_NODE,
    ESTIMATOR_NODE,
    FLOW_NODE,
    POUR_CONTROLLER_NODE,
    TWIN_NODES,
)

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # as a shell reports a process stopped by SIGINT
EXIT_TERMINATED = 143  # ... by SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM (systemd, docker, ``timeout``): a stop like Ctrl-C's, unwinding the command so that
    what it recorded is closed and the nodes it started are stopped."""


def stop_signal(signum: int) -> KeyboardInterrupt:
    """The exception a stop signal raises in a command."""
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def plant_of(args: argparse.Namespace) -> Plant:
    return load_plant(Path(args.plant) if args.plant else None)


def sample_bags() -> list[Path]:
    bags = sorted(p for p in (share_dir() / "bags").iterdir() if (p / "metadata.yaml").is_file())
    if not bags:
        raise FileNotFoundError("no sample bags in the package's bags/ folder")
    return bags


def twin_params(args: argparse.Namespace) -> TwinParams:
    """The nodes' parameters, for the nodes, the offline pipeline and the player alike: the
    ``--params`` file (default config/twin.yaml) with the command line's changes, all checked."""
    params = load_twin_params(params_file(args), "--params file")
    changes = [(CRANE_MODEL_NODE, "--time-step", "time_step", getattr(args, "time_step", None)),
               (CRANE_MODEL_NODE, "--runway-position", "runway_position",
                getattr(args, "runway_position", None)),
               (FLOW_NODE, "--mode", "mode", getattr(args, "mode", None)),
               (FLOW_NODE, "--c", "flow_resistance_coefficient", getattr(args, "c", None)),
               (FLOW_NODE, "--dt", "integration_step", getattr(args, "dt", None)),
               (FLOW_NODE, "--adapt-c", "adapt_c", True if getattr(args, "adapt_c", False) else None)]
    if args.plant:
        plant_file = str(Path(args.plant).resolve())
        changes += [(node, "--plant", "plant_file", plant_file)
                    for node in (*TWIN_NODES, ESTIMATOR_NODE, POUR_CONTROLLER_NODE)]
    for node, option, name, value in changes:
        if value is None:
            continue
        try:
            params = params.with_values(node, **{name: value})
        except ValueError as exc:
            raise InputError(f"{option}: {exc}") from None
    return params


def history_of(args: argparse.Namespace, params: TwinParams | None = None) -> str | None:
    """The charge history a command keeps its charges in: ``--history``, else the params file's
    ``history_node: history`` (None: none)."""
    return args.history or (params or twin_params(args)).history_node.history or None


def check_graph_config(args: argparse.Namespace) -> TwinParams:
    """What the nodes will load, checked before any of them starts (a node that cannot start
    would only print a traceback into its log and be restarted in vain)."""
    plant_of(args)
    return twin_params(args)


def params_file(args: argparse.Namespace) -> Path:
    return Path(args.params) if args.params else config_path("twin.yaml")
