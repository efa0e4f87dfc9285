"""``pour-plan``: a pour planned from a target flow, tried on the twin."""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np

from ladle_twin_ros.cli.common import params_file, plant_of
from ladle_twin_ros.core.pour_plan import FlowTarget
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.offline.pour_trial import PourTrial, try_pour
from ladle_twin_ros.params import load_twin_params


def read_profile(path: Path) -> tuple[tuple[float, float], ...]:
    """A CSV of ``time_s, rate_kg_s`` rows (a header line may come first), from the pour's start."""
    try:
        rows = [r for r in csv.reader(path.read_text().splitlines()) if r and not r[0].startswith("#")]
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--profile {path}: {exc}") from None
    pairs = []
    for k, row in enumerate(rows):
        try:
            t, q = (float(v) for v in row[:2])
        except ValueError:
            if k == 0:
                continue  # the header
            raise InputError(f"--profile {path} line {k + 1}: expected time_s,rate_kg_s, "
                             f"got {row!r}") from None
        pairs.append((t, q))
    if len(pairs) < 2:
        raise InputError(f"--profile {path}: needs at least two rows of time_s,rate_kg_s")
    return tuple(pairs)


def cmd_pour_plan(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists():
        raise InputError(f"--out {out} exists: give a new path (a bag is never overwritten)")
    plant = plant_of(args)
    params = load_twin_params(params_file(args), "--params file")
    hm = args.charge if args.charge is not None else plant.hm_mass
    c = args.c if args.c is not None else plant.flow_resistance_coefficient
    for name, value in (("--charge", hm), ("--target-rate", args.target_rate), ("--ramp", args.ramp)):
        if not (math.isfinite(value) and value >= 0.0) or (name != "--ramp" and value == 0.0):
            raise InputError(f"{name} must be {'>= 0' if name == '--ramp' else '> 0'}, got {value}")
    profile = read_profile(Path(args.profile)) if args.profile else ()
    target = FlowTarget(args.target_rate, args.ramp, args.total, profile)
    trial = try_pour(plant, hm, c, target, out, args.plant_c, params)
    if args.plot:
        plot_trial(trial, Path(args.plot))
    report = {"c": c, "plant_c": args.plant_c if args.plant_c is not None else c, "charge_kg": hm,
              "target_rate_kg_s": args.target_rate, "target_total_kg": args.total, **trial.report()}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    rms = trial.rms_rate_error_percent
    what = f"{args.total / 1e3:.1f} t" if args.total else "the whole charge"
    print(f"pour-plan: {hm / 1e3:.1f} t at c = {c:.3f}, target {args.target_rate:.0f} kg/s, {what}; "
          f"commands in {trial.bag}")
    print(f"  the twin (hoist mode, c = {report['plant_c']:.3f}): steady rate off the target by {rms:.2f} % "
          f"RMS, max {trial.max_rate:.0f} kg/s, poured {trial.poured / 1e3:.2f} t in "
          f"{report['duration_s']:.0f} s")
    for reason in trial.plan.unmet:
        print(f"  unmet: {reason}")
    return 0


def plot_trial(trial: PourTrial, path: Path) -> Path:
    """Target and twin flow, planned and twin tilt, the hoist and trolley commands."""
    import matplotlib  # noqa: PLC0415 - heavy, only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    plan, curve = trial.plan, trial.twin.curve
    fig, (flow, tilt, drives) = plt.subplots(3, 1, sharex=True, figsize=(10, 8), dpi=100)
    flow.plot(plan.time, plan.target_rate, "k--", lw=1.2, label="target")
    flow.plot(curve.time, curve.mass_flow_rate, "tab:red", lw=1, label="twin (PyBullet crane, hoist mode)")
    flow.axvspan(*plan.steady, color="0.92", label="steady part (RMS)")
    flow.set_ylabel("flow (kg/s)")
    flow.set_ylim(0, 1.5 * max(float(np.max(plan.target_rate)), 1.0))
    tilt.plot(plan.time, np.degrees(plan.tilt), "k--", lw=1.2, label="planned")
    tilt.plot(curve.time, np.degrees(curve.tilt), "tab:blue", lw=1, label="twin")
    tilt.set_ylabel("tilt (deg)")
    cmd = plan.commands
    drives.step(cmd.time, cmd.aux_hoist_rpm, where="post", label="aux hoist (rpm)")
    drives.step(cmd.time, 100.0 * cmd.aux_trolley_speed, where="post", label="aux trolley (cm/s)")
    drives.set_ylabel("command")
    drives.set_xlabel("time (s)")
    for ax in (flow, tilt, drives):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"pour plan: steady rate off the target by {trial.rms_rate_error_percent:.2f} % RMS, "
                 f"{trial.poured / 1e3:.1f} t poured")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
