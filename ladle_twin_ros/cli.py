"""`ladle-twin`: replay, calibrate and report on recorded or synthetic charges.

Exit codes: 0 success, 1 failure of the job itself, 2 bad input (a bag that is
not a bag, bad arguments, bad config).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from ladle_twin_ros.core.plant import Plant, load_plant
from ladle_twin_ros.io.bag import BagError

EXIT_BAD_INPUT = 2


def _plant(args: argparse.Namespace) -> Plant:
    return load_plant(Path(args.plant) if args.plant else None)


def _sample_bags() -> list[Path]:
    from ladle_twin_ros.resources import share_dir  # noqa: PLC0415

    bags = sorted(p for p in (share_dir() / "bags").iterdir() if (p / "metadata.yaml").is_file())
    if not bags:
        raise FileNotFoundError("no sample bags in the package's bags/ folder")
    return bags


def _cmd_replay(args: argparse.Namespace) -> int:
    from ladle_twin_ros.io.charge import read_charge  # noqa: PLC0415
    from ladle_twin_ros.pipeline import replay_angle  # noqa: PLC0415

    if not args.offline:
        print("error: only --offline replay exists so far; the live DDS graph "
              "(crane model, friction, flow, comparator nodes) is not built yet", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.mode != "angle":
        print("error: --offline supports --mode angle only so far (hoist mode needs the crane model)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    plant = _plant(args)
    c = plant.flow_resistance_coefficient if args.c is None else args.c
    record = read_charge(Path(args.bag))
    res = replay_angle(record, plant, c, dt=args.dt)
    if args.record:
        from ladle_twin_ros.io.outputs import write_offline_outputs  # noqa: PLC0415

        write_offline_outputs(Path(args.record), record, res, plant)
    print(f"{args.bag}: c = {c:.3f}, initial HM {res.initial_hm_mass / 1e3:.1f} t (from the load cells)")
    print(f"  error % over the pour: {res.error.error_percent:.2f}  "
          f"first 75 %: {res.error.error_percent_first75:.2f}  ({res.error.samples} load cell samples)")
    dropped = {**record.rejected, **res.curve.rejected}
    if dropped:
        print(f"  dropped samples: {dropped}")
    return 0


def _calibrate(bags: list[Path], plant: Plant) -> dict[str, object]:
    from ladle_twin_ros.core.calibration import mean_c  # noqa: PLC0415
    from ladle_twin_ros.io.charge import read_charge  # noqa: PLC0415
    from ladle_twin_ros.pipeline import calibrate_record, replay_angle  # noqa: PLC0415

    records = {bag: read_charge(bag) for bag in bags}
    cals = {bag: calibrate_record(rec, plant) for bag, rec in records.items()}
    c_mean = mean_c(list(cals.values()))
    per_bag: dict[str, object] = {}
    for bag, cal in cals.items():
        at_mean = replay_angle(records[bag], plant, c_mean).error
        per_bag[str(bag)] = {
            "best_c": cal.best_sweep.c,
            "error_percent": cal.best_sweep.error_percent,
            "error_percent_first75": cal.best_sweep.error_percent_first75,
            "optimum_c": cal.optimum.c,
            "optimum_error_percent": cal.optimum.error_percent,
            "sweep": {f"{e.c:.1f}": e.error_percent for e in cal.sweep},
            "error_percent_at_mean_c": at_mean.error_percent,
            "error_percent_first75_at_mean_c": at_mean.error_percent_first75,
        }
    return {"bags": per_bag, "mean_c": c_mean}


def _cmd_calibrate(args: argparse.Namespace) -> int:
    result = _calibrate([Path(b) for b in args.bags], _plant(args))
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


def _report(bags: list[Path], plant: Plant, out: Path) -> list[Path]:
    from ladle_twin_ros.core.calibration import mean_c  # noqa: PLC0415
    from ladle_twin_ros.io.charge import read_charge  # noqa: PLC0415
    from ladle_twin_ros.pipeline import calibrate_record, replay_angle  # noqa: PLC0415
    from ladle_twin_ros.report import ChargeReport, markdown_table, plot_charge  # noqa: PLC0415

    out.mkdir(parents=True, exist_ok=True)
    records = {bag.name: read_charge(bag) for bag in bags}
    cals = {name: calibrate_record(rec, plant) for name, rec in records.items()}
    c_mean = mean_c(list(cals.values()))
    reports = []
    written = []
    for name, rec in records.items():
        at_mean = replay_angle(rec, plant, c_mean).error
        reports.append(ChargeReport(name, cals[name], at_mean.error_percent, at_mean.error_percent_first75))
        written.append(plot_charge(name, rec, plant, out))
    table = out / "report.md"
    table.write_text("# ladle_twin_ros validation report (angle-driven, offline)\n\n"
                     + markdown_table(reports, c_mean))
    written.append(table)
    return written


def _cmd_report(args: argparse.Namespace) -> int:
    for path in _report([Path(b) for b in args.bags], _plant(args), Path(args.out)):
        print(f"wrote {path}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    plant = _plant(args)
    bags = _sample_bags()
    out = Path(args.out)
    print("ladle-twin demo: offline angle-driven replay, calibration and report on the sample bags")
    print("  (the live DDS node graph and the PyBullet crane model are not built yet; see README)")
    from ladle_twin_ros.io.charge import read_charge  # noqa: PLC0415
    from ladle_twin_ros.pipeline import replay_angle  # noqa: PLC0415

    c = plant.flow_resistance_coefficient
    for bag in bags:
        res = replay_angle(read_charge(bag), plant, c)
        truth = json.loads((bag.parent / f"{bag.name}.truth.json").read_text())
        print(f"  {bag.name}: at c = {c:.2f} error {res.error.error_percent:.2f} % "
              f"(first 75 %: {res.error.error_percent_first75:.2f} %); true c of this synthetic "
              f"charge {truth['true_c']:.2f}")
    for path in _report(bags, plant, out):
        print(f"  wrote {path}")
    print((out / "report.md").read_text())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ladle-twin", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", help="plant YAML (default: the shipped reference_plant.yaml)")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="replay, calibrate and report on the shipped sample bags")
    demo.add_argument("--out", default="out", help="folder for the report (default: out)")
    demo.set_defaults(func=_cmd_demo)

    replay = sub.add_parser("replay", help="replay a charge bag through the twin")
    replay.add_argument("bag")
    replay.add_argument("--offline", action="store_true", help="in-process deterministic pipeline")
    replay.add_argument("--mode", choices=("hoist", "angle"), default="angle")
    replay.add_argument("--c", type=_c_value, default=None, help="flow resistance coefficient")
    replay.add_argument("--dt", type=float, default=0.01, help="flow integration step, s")
    replay.add_argument("--record", help="write the twin's outputs to this new bag")
    replay.set_defaults(func=_cmd_replay)

    cal = sub.add_parser("calibrate", help="fit c per charge and over the set (Tables 3-4)")
    cal.add_argument("bags", nargs="+")
    cal.add_argument("--json", action="store_true")
    cal.set_defaults(func=_cmd_calibrate)

    rep = sub.add_parser("report", help="Fig. 14 style PNGs and a markdown table")
    rep.add_argument("bags", nargs="+")
    rep.add_argument("--out", default="out")
    rep.set_defaults(func=_cmd_report)
    return parser


def _c_value(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"c must be in (0, 1], got {text}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        result: int = args.func(args)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return result


if __name__ == "__main__":
    sys.exit(main())
