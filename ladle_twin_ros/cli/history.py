"""``--history URL`` of ``replay`` and ``calibrate``, and ``ladle-twin history``: the charges a
command computed, stored; the stored ones, listed."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from ladle_twin_ros import __version__
from ladle_twin_ros.core.drift import judge
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.history.store import (
    ChargeRow,
    History,
    bag_content_hash,
    charge_rows,
    charges,
    ladle_charges,
    row_float,
    row_text,
    shown_url,
)
from ladle_twin_ros.io.stamps import stamp_date

# the table's columns but its row id and the bag's hash (the key, not for reading)
LISTED = tuple(column.name for column in charges.columns if column.name not in ("id", "bag_hash"))


def replay_rows(rows: list[dict[str, object]], bag: Path, crane: str, source: str) -> list[ChargeRow]:
    """``replay --json``'s charge rows as the history keeps them."""
    return charge_rows(rows, str(bag), bag_content_hash(bag), crane, source, __version__)


def calibration_rows(result: Mapping[str, Any], crane: str) -> list[ChargeRow]:
    """``calibrate --json``'s charges: the weighing and the optimum c (its errors are at other c
    than the plant's: a replay's stored errors stay)."""
    out = []
    for bag, entry in result["bags"].items():
        digest = bag_content_hash(Path(bag))
        out += [ChargeRow(source="offline", bag=bag, bag_hash=digest, charge_index=int(r["charge_id"]),
                          start_s=float(r["start_s"]), end_s=float(r["end_s"]), crane=crane,
                          ladle_id=row_text(r, "ladle_id"), heat_id=row_text(r, "heat_id"),
                          initial_hm_kg=row_float(r, "initial_hm_kg"), optimum_c=row_float(r, "optimum_c"),
                          incomplete=bool(r["incomplete"]), twin_version=__version__)
                for r in entry["charges"]]
    return out


def store(url: str | None, rows: list[ChargeRow]) -> None:
    """Store the rows in the history at ``url`` (None: no history), said on stderr in one line."""
    if url is None:
        return
    with History(url) as history:
        stored = history.store(rows)
    print(f"history: {stored} charge{'s' if stored != 1 else ''} stored in {history.shown_url}",
          file=sys.stderr)


def write_parquet(rows: list[dict[str, Any]], path: Path) -> None:
    """The rows (the listed columns) as a Parquet file, each column typed as the table's (a
    column no row knows is still there, all null; ``stored_at`` a UTC timestamp)."""
    import pyarrow as pa  # noqa: PLC0415 (on demand: a large import)
    import pyarrow.parquet as pq  # noqa: PLC0415

    def arrow(column: sa.Column[Any]) -> pa.DataType:
        kind = column.type
        return (pa.timestamp("us", tz="UTC") if isinstance(kind, sa.DateTime) else pa.bool_()
                if isinstance(kind, sa.Boolean) else pa.int64() if isinstance(kind, sa.Integer)
                else pa.float64() if isinstance(kind, sa.Float) else pa.string())

    schema = pa.schema([(c.name, arrow(c)) for c in charges.columns if c.name in LISTED])
    pq.write_table(pa.Table.from_pylist([{k: row[k] for k in LISTED} for row in rows], schema=schema), path)


def _shown(c: object) -> str:
    return f"{c:.4f}" if isinstance(c, float) else "n/a"


def _instant(text: str | None, option: str) -> datetime.datetime | None:
    if text is None:
        return None
    try:
        when = datetime.datetime.fromisoformat(text)
    except ValueError as exc:
        raise InputError(f"{option} must be an ISO 8601 time (e.g. 2026-12-01 or 2026-12-01T06:00+01:00), "
                         f"got {text!r}") from exc
    return when if when.tzinfo is not None else when.replace(tzinfo=datetime.UTC)


def cmd_history(args: argparse.Namespace) -> int:
    since, until = _instant(args.since, "--since"), _instant(args.until, "--until")
    with History(args.history) as history:
        rows = history.charges(args.ladle, since, until)
    listed = [{k: (v.isoformat() if isinstance(v, datetime.datetime) else v)
               for k, v in row.items() if k in LISTED} for row in rows]
    for row in listed:  # the charge's hook as a date of the plant's clock (None: its bag is not dated)
        start = stamp_date(float(row["start_s"]))
        row["start"] = start.isoformat() if start is not None else None
    if args.csv:
        with Path(args.csv).open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=[*LISTED, "start"])
            writer.writeheader()
            writer.writerows(listed)
    if args.parquet:
        write_parquet(rows, Path(args.parquet))
    if args.plot:
        from ladle_twin_ros.offline.report import campaign  # noqa: PLC0415 (matplotlib on demand)

        campaign(ladle_charges(rows), Path(args.plot))
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        print(json.dumps({"charges": listed, "ladles": _ladles(rows)}, indent=2))
        return 0
    print(f"{len(listed)} charges stored in {shown_url(args.history)}")
    for row in listed:
        error = row["mean_error_percent"]
        print(f"  {row['source']:7} {row['bag']} charge {row['charge_index']}"
              f"{' ladle ' + str(row['ladle_id']) if row['ladle_id'] else ''}: "
              f"{float(row['initial_hm_kg'] or 0.0) / 1e3:.1f} t, c {_shown(row['c'])}, "
              f"optimum c {_shown(row['optimum_c'])}, "
              f"error {'n/a' if error is None else f'{error:.2f} %'}"
              + (" [incomplete]" if row["incomplete"] else "")
              + (" [joined mid-charge]" if row["joined_mid_charge"] else ""))
    return 0


def ladle_lines(url: str) -> list[str]:
    """One line per known ladle in the history at ``url``: its charges, c, trend and drift."""
    with History(url) as history:
        judged = _ladles(history.charges())
    lines = []
    for ladle, j in sorted(judged.items()):
        trend = j["c_trend_per_charge"]
        said = f"trend {trend:+.4f} a charge" if isinstance(trend, float) else "no trend yet"
        drift = f"DRIFT since its charge {j['drift_detected_at_charge']}" if j["drift"] else "no drift"
        lines.append(f"ladle {ladle}: {j['charges']} charges, latest c {j['c_latest']:.3f}, {said}, {drift}; "
                     f"its next charge's c {j['c_next']:.3f}")
    return lines


def _ladles(rows: list[dict[str, Any]]) -> dict[str, dict[str, object]]:
    """Per known ladle, its optimum c over its charges in the order they ended, judged for drift
    (core.drift)."""
    return {ladle: dataclasses.asdict(judge([c for _, c in charges]))
            for ladle, charges in ladle_charges(rows).items()}
