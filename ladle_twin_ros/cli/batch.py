"""``ladle-twin batch``: a plant's archive replayed and calibrated on Dask, into the charge history
(:mod:`ladle_twin_ros.offline.batch`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ladle_twin_ros import __version__
from ladle_twin_ros.cli.common import EXIT_FAILED, history_of, plant_of, twin_params
from ladle_twin_ros.cli.progress import Progress
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.history.store import History
from ladle_twin_ros.offline.batch import (
    COSTS,
    BagOutcome,
    BatchJob,
    BatchTotals,
    dask_client,
    find_bags,
    run_batch,
)


def cmd_batch(args: argparse.Namespace) -> int:
    params = twin_params(args)
    url = history_of(args, params)
    if not url:
        raise InputError("batch stores every charge in a charge history: give --history URL (an SQLite "
                         "file's path, or postgresql://user@host/db), or history_node: history in --params")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    bags = find_bags([Path(b) for b in args.bags])
    job = BatchJob(plant_of(args), params, args.namespace, __version__)
    shown = Progress("batch", 0, "charges", args.progress, line="{done:.0f} of about {total:.0f} charges")

    def each(outcome: BagOutcome, totals: BatchTotals) -> None:
        if outcome.error:
            print(f"batch: {outcome.bag} failed: {outcome.error}", file=sys.stderr, flush=True)
        show_progress(shown, totals)

    with History(url) as history, dask_client(args.workers, args.scheduler) as client:
        try:
            totals = run_batch(bags, job, history, client, force=args.force, each=each)
        finally:
            shown.close()
    if args.json:
        print(json.dumps({"bags": totals.bags, "charges": totals.charges, "stored": totals.stored,
                          "skipped": totals.skipped,
                          "failed": [{"bag": bag, "error": error} for bag, error in totals.failed],
                          "cpu_s": totals.cpu_s}, indent=2))
    else:
        per_charge = ", ".join(f"{cost} {totals.cpu_s[cost] / max(totals.stored, 1):.3f}" for cost in COSTS)
        print(f"{totals.bags} bags, {totals.charges} charges: {totals.stored} stored in {history.shown_url}, "
              f"{totals.skipped} bags skipped (already replayed by this twin), {len(totals.failed)} failed")
        if totals.stored:
            print(f"  CPU s per charge stored: {per_charge}")
    return EXIT_FAILED if totals.failed else 0


def show_progress(shown: Progress, totals: BatchTotals) -> None:
    """Charges done of the bags' charges (those of the bags still to do estimated from the bags
    done: the time left follows), the bags and the rate."""
    per_bag = totals.charges / totals.done if totals.done else 0.0
    shown.total = totals.charges + per_bag * (totals.bags - totals.done)
    elapsed = shown.clock() - shown.start
    rate = totals.charges / elapsed if elapsed > 0 else 0.0
    note = f"bag {totals.done} of {totals.bags}, {rate:.1f} charges/s"
    if totals.failed:
        note += f", {len(totals.failed)} failed"
    shown.update(totals.charges, note)
