"""Validation report like the paper's Fig. 14 and Tables 3-4: PNG plots and a markdown table."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ladle_twin_ros.core.calibration import ChargeCalibration
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.params import DEFAULTS, FlowParams
from ladle_twin_ros.pipeline import SetCalibration, calibrate_set, replay_angle

FIG14_C = (1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2)


@dataclass(frozen=True)
class ReportCharge:
    """A charge to report: its name (a panel's file), its samples, and for a charge of a shift
    bag that bag's name and where the charge lies in it."""

    name: str
    record: ChargeRecord
    shift: str | None = None
    start: float = 0.0  # s
    end: float = 0.0  # s
    incomplete: bool = False


@dataclass(frozen=True)
class ChargeReport:
    name: str
    calibration: ChargeCalibration
    error_at_mean_c: float
    error_first75_at_mean_c: float


def plot_charge(name: str, record: ChargeRecord, plant: Plant, out: Path,
                flow: FlowParams = DEFAULTS.flow_node,
                c_values: tuple[float, ...] = FIG14_C) -> Path:
    """Measured HM mass (solid) vs simulated for several c (dotted), as in Fig. 14."""
    import matplotlib  # noqa: PLC0415 - heavy, only for reports

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    ax.plot(record.cells_time, record.measured_hm(plant) / 1e3, "k-", lw=1.2, label="measured (load cells)")
    for c in c_values:
        res = replay_angle(record, plant, c, flow)
        ax.plot(res.curve.time[::50], res.curve.hm_mass[::50] / 1e3, ":", lw=1.5,
                label=f"c = {c:.1f} ({res.error.error_percent:.2f} %)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("HM in ladle (t)")
    ax.set_title(f"{name}: measured vs simulated HM mass")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / f"{name}_fig14.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def markdown_table(reports: list[ChargeReport], mean_c: float) -> str:
    lines = [
        "| charge | best c (sweep) | error % | continuous optimum c | error % | first-75 % error % "
        f"| error % at mean c = {mean_c:.2f} | first-75 % at mean c |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in reports:
        cal = r.calibration
        lines.append(
            f"| {r.name} | {cal.best_sweep.c:.1f} | {cal.best_sweep.error_percent:.2f} | "
            f"{cal.optimum.c:.3f} | {cal.optimum.error_percent:.2f} | "
            f"{cal.best_sweep.error_percent_first75:.2f} | {r.error_at_mean_c:.2f} | "
            f"{r.error_first75_at_mean_c:.2f} |"
        )
    best = np.mean([r.calibration.best_sweep.error_percent for r in reports])
    at_mean = np.mean([r.error_at_mean_c for r in reports])
    lines.append(f"| average | {mean_c:.2f} | {best:.2f} | | | | {at_mean:.2f} | |")
    return "\n".join(lines) + "\n"


def charge_names(bags: list[Path]) -> list[str]:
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


def shift_tables(charges: list[ReportCharge], result: SetCalibration, plant: Plant, flow: FlowParams) -> str:
    """Per shift bag: its charges in order, where each lies, its weighed HM, the error at the
    plant's c and the c that fits it best, and the shift's means."""
    c = flow.coefficient(plant.flow_resistance_coefficient)
    out = []
    for shift in dict.fromkeys(ch.shift for ch in charges if ch.shift is not None):
        own = [ch for ch in charges if ch.shift == shift]
        lines = [f"## {shift}: {len(own)} charges", "",
                 f"| charge | start s | end s | initial HM t | error % at c = {c:.2f} | first-75 % | "
                 "optimum c | incomplete |", "|---|---|---|---|---|---|---|---|"]
        errors = []
        for ch in own:
            res = replay_angle(ch.record, plant, c, flow)
            errors.append((res.error.error_percent, res.error.error_percent_first75))
            lines.append(f"| {ch.name} | {ch.start:.1f} | {ch.end:.1f} | {res.initial_hm_mass / 1e3:.1f} | "
                         f"{res.error.error_percent:.2f} | {res.error.error_percent_first75:.2f} | "
                         f"{result.charges[ch.name].optimum.c:.3f} | {'yes' if ch.incomplete else ''} |")
        means = np.mean(errors, axis=0)
        lines.append(f"| shift mean | | | | {means[0]:.2f} | {means[1]:.2f} | | |")
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def write_report(charges: list[ReportCharge], plant: Plant, out: Path,
                 flow: FlowParams = DEFAULTS.flow_node) -> list[Path]:
    """Calibrate the set, draw each charge's Fig. 14 panel and write ``out/report.md`` (Tables
    3-4, and a table per shift bag); the files written."""
    out.mkdir(parents=True, exist_ok=True)
    records = {ch.name: ch.record for ch in charges}
    result = calibrate_set(records, plant, flow)
    reports = []
    written = []
    for name, rec in records.items():
        at_mean = result.at_mean_c[name]
        reports.append(ChargeReport(name, result.charges[name], at_mean.error_percent,
                                    at_mean.error_percent_first75))
        written.append(plot_charge(name, rec, plant, out, flow))
    shifts = shift_tables(charges, result, plant, flow)
    table = out / "report.md"
    table.write_text("# ladle_twin_ros validation report (angle-driven, offline)\n\n"
                     + markdown_table(reports, result.mean_c) + (f"\n{shifts}" if shifts else ""))
    written.append(table)
    return written
