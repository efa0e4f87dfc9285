"""Validation report like the paper's Fig. 14 and Tables 3-4: per charge a Fig. 14 panel and a
figure of stacked panels on one time axis (tilt, flow, HM measured vs the twin at the c used and
at the charge's optimum, the error) with its c sweep; the tables, a table per shift; as
``report.md`` and as ``report.html`` (one self-contained page: the figures embedded). With a
charge history, a campaign page: each ladle's optimum c over its charges, judged for drift."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ladle_twin_ros.core.calibration import ChargeCalibration
from ladle_twin_ros.core.charges import INCOMPLETE
from ladle_twin_ros.core.drift import judge
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.io.charge import ChargeRecord
from ladle_twin_ros.io.stamps import stamp_date
from ladle_twin_ros.offline.pipeline import SetCalibration, calibrate_set, replay_angle
from ladle_twin_ros.params import DEFAULTS, FlowParams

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
    incomplete: bool = False  # the record ends mid-pour: its c fits part of a pour
    ladle: str = ""  # its ladle, by the plant's tracking ("": not known)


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


@dataclass(frozen=True)
class Table:
    title: str | None
    header: tuple[str, ...]
    rows: list[tuple[str, ...]] = field(default_factory=list)

    def markdown(self) -> str:
        lines = [f"## {self.title}", ""] if self.title else []
        lines += ["| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        return "\n".join(lines) + "\n"

    def html(self) -> str:
        head = f"<h2>{html.escape(self.title)}</h2>\n" if self.title else ""
        cells = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        body = "\n".join("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in row) + "</tr>"
                         for row in self.rows)
        return f"{head}<table>\n<thead><tr>{cells}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>\n"


def set_table(reports: list[ChargeReport], mean_c: float) -> Table:
    """Tables 3-4 over the set: each charge's best c of the sweep and continuous optimum, and the
    errors at the set's mean c."""
    table = Table(None, ("charge", "ladle", "best c (sweep)", "error %", "continuous optimum c", "error %",
                         "first-75 % error %", f"error % at mean c = {mean_c:.2f}", "first-75 % at mean c"))
    for r in reports:
        cal = r.calibration
        name = r.name + (f" ({INCOMPLETE})" if r.incomplete else "")
        table.rows.append((name, r.ladle, f"{cal.best_sweep.c:.1f}", f"{cal.best_sweep.error_percent:.2f}",
                           f"{cal.optimum.c:.3f}", f"{cal.optimum.error_percent:.2f}",
                           f"{cal.best_sweep.error_percent_first75:.2f}", f"{r.error_at_mean_c:.2f}",
                           f"{r.error_first75_at_mean_c:.2f}"))
    best = np.mean([r.calibration.best_sweep.error_percent for r in reports])
    at_mean = np.mean([r.error_at_mean_c for r in reports])
    table.rows.append(("average", "", f"{mean_c:.2f}", f"{best:.2f}", "", "", "", f"{at_mean:.2f}", ""))
    return table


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


def shift_tables(charges: list[ReportCharge], result: SetCalibration, plant: Plant,
                 flow: FlowParams) -> list[Table]:
    """Per shift bag: its charges in order, where each lies, its weighed HM, the error at the
    plant's c and the c that fits it best, and the shift's means."""
    c = flow.coefficient(plant.flow_resistance_coefficient)
    out = []
    for shift in dict.fromkeys(ch.shift for ch in charges if ch.shift is not None):
        own = [ch for ch in charges if ch.shift == shift]
        table = Table(f"{shift}: {len(own)} charges", (
            "charge", "ladle", "start s", "end s", "initial HM t", f"error % at c = {c:.2f}", "first-75 %",
            "optimum c", "incomplete"))
        errors = []
        for ch in own:
            res = replay_angle(ch.record, plant, c, flow)
            errors.append((res.error.error_percent, res.error.error_percent_first75))
            table.rows.append((ch.name, ch.record.ladle.ladle_id, f"{ch.start:.1f}", f"{ch.end:.1f}",
                               f"{res.initial_hm_mass / 1e3:.1f}", f"{res.error.error_percent:.2f}",
                               f"{res.error.error_percent_first75:.2f}",
                               f"{result.charges[ch.name].optimum.c:.3f}", "yes" if ch.incomplete else ""))
        means = np.mean(errors, axis=0)
        table.rows.append(("shift mean", "", "", "", "", f"{means[0]:.2f}", f"{means[1]:.2f}", "", ""))
        out.append(table)
    return out


def plot_charge_panels(name: str, record: ChargeRecord, plant: Plant, calibration: ChargeCalibration,
                       out: Path, flow: FlowParams = DEFAULTS.flow_node) -> Path:
    """One charge on one time axis: tilt (measured, and the twin's flow input), the twin's pouring
    flow, HM measured vs the twin at the plant's c and at the charge's optimum, the error of
    each (Table 3's |measured - simulated| / measured gross, per load cell sample); beside
    them the c sweep (mean error over the pour vs c) with the optimum."""
    import matplotlib  # noqa: PLC0415 - heavy, only for reports

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    c_used = flow.coefficient(plant.flow_resistance_coefficient)
    runs = [(f"c = {c_used:.2f} (plant)", replay_angle(record, plant, c_used, flow), "tab:blue"),
            (f"c = {calibration.optimum.c:.3f} (optimum)",
             replay_angle(record, plant, calibration.optimum.c, flow), "tab:red")]
    measured = record.measured_hm(plant)
    fig = plt.figure(figsize=(11, 9), dpi=100)
    grid = fig.add_gridspec(4, 2, width_ratios=(3, 1), hspace=0.12, wspace=0.25, top=0.95)
    tilt_ax = fig.add_subplot(grid[0, 0])
    axes = [tilt_ax, *(fig.add_subplot(grid[k, 0], sharex=tilt_ax) for k in (1, 2, 3))]
    tilt, flow_ax, hm, err = axes
    tilt.plot(record.angle_time, np.degrees(record.angle), "k.", ms=3, label="measured")
    tilt.plot(runs[0][1].curve.time, np.degrees(runs[0][1].curve.tilt), "-", color="0.5", lw=1,
              label="twin (flow input)")
    tilt.set_ylabel("tilt (deg)")
    hm.plot(record.cells_time, measured / 1e3, "k-", lw=1.2, label="measured (load cells)")
    for label, res, colour in runs:
        curve = res.curve
        flow_ax.plot(curve.time, curve.mass_flow_rate / 1e3, "-", color=colour, lw=1, label=label)
        hm.plot(curve.time, curve.hm_mass / 1e3, "--", color=colour, lw=1.3,
                label=f"{label}: {res.error.error_percent:.2f} %")
        inside = (record.cells_time >= curve.time[0]) & (record.cells_time <= curve.time[-1])
        simulated = np.interp(record.cells_time[inside], curve.time, curve.hm_mass)
        gross = measured[inside] + plant.ladle.empty_mass
        err.plot(record.cells_time[inside], np.abs(measured[inside] - simulated) / gross * 100.0, "-",
                 color=colour, lw=0.8, label=label)
    # a stray load cell sample (a jolt, a dropout) makes a spike in the error: the scales follow
    # the rest of the pour
    for ax in (flow_ax, err):
        top = max(float(np.percentile(np.asarray(line.get_ydata(), dtype=float), 99.0))
                  for line in ax.get_lines())
        ax.set_ylim(0.0, 1.3 * top if top > 0 else 1.0)
    flow_ax.set_ylabel("flow (t/s)")
    hm.set_ylabel("HM in ladle (t)")
    err.set_ylabel("error %")
    err.set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    sweep = fig.add_subplot(grid[:, 1])
    points = sorted(calibration.sweep, key=lambda e: e.c)
    sweep.plot([e.c for e in points], [e.error_percent for e in points], "o-", color="tab:blue", ms=4,
               label="sweep (Table 3)")
    if math.isfinite(calibration.optimum.error_percent):
        sweep.plot([calibration.optimum.c], [calibration.optimum.error_percent], "*", color="tab:red", ms=12,
                   label=f"optimum c = {calibration.optimum.c:.3f}")
    sweep.set_xlabel("c")
    sweep.set_ylabel("mean error over the pour %")
    sweep.grid(alpha=0.3)
    sweep.legend(fontsize=7)
    fig.suptitle(f"{name}: tilt, flow, HM and error on one time axis; c sweep", y=0.98)
    path = out / f"{name}_charge.png"
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def campaign(ladles: dict[str, list[tuple[float, float]]], path: Path) -> tuple[Table, Path]:
    """Each ladle's optimum c over its charges (end stamp s, c; in the order they ended): a table
    of the drift rule's verdict (core.drift) and a figure of c over time, drift marked where it
    was flagged; the figure written to ``path``."""
    import matplotlib  # noqa: PLC0415 - heavy, only for reports

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    table = Table("Campaign: c per ladle", ("ladle", "charges", "latest c", "trend / charge", "drift",
                                             "its next charge's c"))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    dates = all(stamp_date(end) is not None for charges in ladles.values() for end, _ in charges)
    for ladle, charges in sorted(ladles.items()):
        j = judge([c for _, c in charges])
        trend = f"{j.c_trend_per_charge:+.4f}" if j.c_trend_per_charge is not None else ""
        drift = f"from its charge {j.drift_detected_at_charge}" if j.drift else "no"
        table.rows.append((ladle, str(j.charges), f"{j.c_latest:.3f}", trend, drift, f"{j.c_next:.3f}"))
        x: list[Any] = [stamp_date(end) if dates else end for end, _ in charges]
        line, = ax.plot(x, [c for _, c in charges], "o-", label=ladle)
        if j.drift_detected_at_charge is not None:
            k = j.drift_detected_at_charge - 1
            ax.plot([x[k]], [charges[k][1]], "x", color=line.get_color(), markersize=12, mew=2)
    ax.set_xlabel("charge's end (UTC)" if dates else "charge's end (s of bag time)")
    ax.set_ylabel("optimum c")
    ax.set_title("optimum c per ladle (x: drift flagged)")
    ax.grid(True, alpha=0.3)
    if ladles:
        ax.legend(loc="best", fontsize="small")
    fig.autofmt_xdate()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return table, path


def write_html(path: Path, title: str, tables: list[Table], figures: list[tuple[str, Path, str]]) -> Path:
    """One page, readable from the disk without a server: the tables, then a figure per charge
    (its PNG embedded, and a caption)."""
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
             f"<title>{html.escape(title)}</title>\n<style>\n"
             "body { font-family: sans-serif; margin: 2em; max-width: 80em; }\n"
             "table { border-collapse: collapse; margin: 1em 0; }\n"
             "th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }\n"
             "th:first-child, td:first-child { text-align: left; }\n"
             "figure { margin: 2em 0; } img { max-width: 100%; }\n"
             "</style>\n</head>\n<body>\n", f"<h1>{html.escape(title)}</h1>\n"]
    parts += [t.html() for t in tables]
    parts.append("<h2>Charges</h2>\n")
    for name, png, caption in figures:
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        parts.append(f"<figure class=\"charge\" id=\"{html.escape(name)}\">\n"
                     f"<img src=\"data:image/png;base64,{data}\" alt=\"{html.escape(name)}: tilt, flow, HM, "
                     f"error and c sweep\">\n<figcaption>{html.escape(caption)}</figcaption>\n</figure>\n")
    parts.append("</body>\n</html>\n")
    path.write_text("".join(parts), encoding="utf-8")
    return path


def calibrate_report(charges: list[ReportCharge], plant: Plant, flow: FlowParams = DEFAULTS.flow_node,
                     each: Callable[[int, str], None] | None = None) -> SetCalibration:
    """The set's calibration (Tables 3-4) by the charges' names; ``each`` is told the charges done."""
    return calibrate_set({ch.name: ch.record for ch in charges}, plant, flow,
                         None if each is None else lambda k: each(k, "calibrating"))


def write_report(charges: list[ReportCharge], result: SetCalibration, plant: Plant, out: Path,
                 flow: FlowParams = DEFAULTS.flow_node, each: Callable[[int, str], None] | None = None,
                 ladles: dict[str, list[tuple[float, float]]] | None = None) -> list[Path]:
    """Draw each charge's Fig. 14 panel and its stacked panels and write ``out/report.md``
    (Tables 3-4 of ``result``, :func:`calibrate_report`, and a table per shift bag) and
    ``out/report.html``; the files written. ``each`` is told the steps done after the
    calibration's (a drawing per charge: twice the charges in all) and what it does. ``ladles``
    (a charge history's, ladle -> its charges' end stamps and optimum c): the campaign page too."""
    out.mkdir(parents=True, exist_ok=True)
    records = {ch.name: ch.record for ch in charges}
    incomplete = {ch.name: ch.incomplete for ch in charges}

    def told(done: int, doing: str) -> None:
        if each is not None:
            each(done, doing)
    reports = []
    written = []
    figures = []
    for name, rec in records.items():
        at_mean = result.at_mean_c[name]
        reports.append(ChargeReport(name, result.charges[name], at_mean.error_percent,
                                    at_mean.error_percent_first75, incomplete[name], rec.ladle.ladle_id))
        written.append(plot_charge(name, rec, plant, out, flow))
        optimum = result.charges[name].optimum
        caption = (f"{name}: mean error {at_mean.error_percent:.2f} % at the set's c = {result.mean_c:.2f}, "
                   f"{optimum.error_percent:.2f} % at its own optimum c = {optimum.c:.3f}"
                   + (f" ({INCOMPLETE}: its c fits part of a pour)" if incomplete[name] else ""))
        figures.append((name, plot_charge_panels(name, rec, plant, result.charges[name], out, flow), caption))
        written.append(figures[-1][1])
        told(len(records) + len(figures), "drawing")
    tables = [set_table(reports, result.mean_c), *shift_tables(charges, result, plant, flow)]
    if ladles is not None:
        table, png = campaign(ladles, out / "campaign.png")
        tables.append(table)
        figures.append(("campaign", png, "the campaign: each ladle's optimum c over its charges in the "
                                         "history"))
        written.append(png)
    title = "ladle_twin_ros validation report (angle-driven, offline)"
    report = out / "report.md"
    images = "".join(f"![{text}]({png.name})\n\n" for _, png, text in figures)
    body = "\n".join(t.markdown() for t in tables)
    report.write_text(f"# {title}\n\n{body}\n## Charges\n\n{images}")
    written.append(report)
    written.append(write_html(out / "report.html", title, tables, figures))
    return written
