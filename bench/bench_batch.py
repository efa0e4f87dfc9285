"""`ladle-twin batch` on Dask: charges per second at 1 and 2 workers against a serial loop in one
process, the per-charge CPU cost split (read, replay, fit, store), and a plant's year projected.

Makes ``--charges`` synthetic charges (each its own bag, about 200-240 s of crane time: a ladle's
campaign with its own mass, tilt profile and noise), then in this run:
  - serial: :func:`ladle_twin_ros.offline.batch.replay_bag` and the history's store for each bag,
    one after the other in this process (no Dask)
  - the same bags through :func:`run_batch` on a LocalCluster of 1 and of 2 worker processes (a
    new history each; the cluster's start-up timed apart)
and prints each one's charges per second, 2 workers against 1 (target >= 1.7 on this 2-core
machine), the CPU seconds per charge of each step (target <= 0.25 for replay + fit), and what a
year of one plant (3 cranes x 100 charges a day) takes here and on a 32-core cluster.

    python bench/bench_batch.py [--charges N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from ladle_twin_ros import __version__
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.history.store import History
from ladle_twin_ros.offline.batch import (
    COSTS,
    BatchJob,
    BatchTotals,
    dask_client,
    find_bags,
    replay_bag,
    run_batch,
    warm_up,
)
from ladle_twin_ros.offline.synthetic import ladle_campaign, write_charge
from ladle_twin_ros.params import DEFAULTS

YEAR_CHARGES = 3 * 100 * 365  # a plant: 3 cranes, 100 charges a day each
CLUSTER_CORES = 32


def make_bags(folder: Path, charges: int) -> list[Path]:
    plant = load_plant()
    for k, spec in enumerate(ladle_campaign("B01", 0.34, 0.26, charges, seed=5)):
        write_charge(spec, plant, folder / f"crane_{k % 3}")
    return find_bags([folder])


def serial(bags: list[Path], job: BatchJob, url: str) -> tuple[float, BatchTotals]:
    """Every bag's task in this process, one after the other, stored as the batch stores it."""
    totals = BatchTotals(len(bags))
    with History(url) as history:
        warm_up(job.plant)
        start = time.perf_counter()
        for bag in bags:
            outcome = replay_bag(str(bag), job, {}, {})
            cpu = time.process_time()
            stored = history.store(outcome.rows)
            totals.add(outcome, stored, time.process_time() - cpu)
        return time.perf_counter() - start, totals


def on_dask(bags: list[Path], job: BatchJob, url: str, workers: int) -> tuple[float, float, BatchTotals]:
    """(cluster start-up s, batch s, totals) on a LocalCluster of ``workers`` processes."""
    start = time.perf_counter()
    with History(url) as history, dask_client(workers) as client:
        client.run(warm_up, job.plant)
        up, cpu = time.perf_counter(), time.process_time()
        totals = run_batch(bags, job, history, client)
        took = time.perf_counter() - up
        print(f"  (the client and the scheduler: {(time.process_time() - cpu) / totals.stored:.3f} CPU s a charge)")
        return up - start, took, totals


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--charges", type=int, default=90)
    parser.add_argument("--keep", help="make the bags and histories in DIR (kept)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        root.mkdir(parents=True, exist_ok=True)
        bags = make_bags(root / "bags", args.charges)
        job = BatchJob(load_plant(), DEFAULTS, "", __version__)
        size = sum(p.stat().st_size for b in bags for p in b.rglob("*")) / 1e6
        print(f"{len(bags)} bags of one charge each, {size:.1f} MB, this machine: {os.cpu_count()} cores")
        serial_s, totals = serial(bags, job, str(root / "serial.sqlite"))
        rates = {"serial": totals.stored / serial_s}
        split = {cost: totals.cpu_s[cost] / max(totals.stored, 1) for cost in COSTS}
        print(f"serial, one process:  {serial_s:6.1f} s, {rates['serial']:.2f} charges/s; CPU s a charge: "
              + ", ".join(f"{cost} {split[cost]:.3f}" for cost in COSTS))
        for workers in (1, 2):
            up, took, got = on_dask(bags, job, str(root / f"dask_{workers}.sqlite"), workers)
            assert got.stored == totals.stored and not got.failed, got.failed
            rates[f"{workers}w"] = got.stored / took
            print(f"Dask, {workers} worker{'s' if workers > 1 else ' '}:      {took:6.1f} s "
                  f"(+ {up:.1f} s start-up: the cluster, each worker warmed up), "
                  f"{rates[f'{workers}w']:.2f} charges/s")
            if workers == 2:
                split = {cost: got.cpu_s[cost] / got.stored for cost in COSTS}
    scaling = rates["2w"] / rates["1w"]
    print(f"2 workers / 1 worker: {scaling:.2f}x (target >= 1.7); 1 worker / serial: "
          f"{rates['1w'] / rates['serial']:.2f}x")
    print("CPU s per charge (2 workers): " + ", ".join(f"{cost} {split[cost]:.3f}" for cost in COSTS)
          + f"; replay + fit {split['replay'] + split['fit']:.3f} (target <= 0.25)")
    per_charge = sum(split.values())
    here_h = YEAR_CHARGES / rates["2w"] / 3600.0
    # a cluster: each core a worker at this machine's rate per worker, scaled as measured 1 -> 2
    cluster_rate = rates["1w"] * CLUSTER_CORES * min(scaling / 2.0, 1.0)
    print(f"a year of one plant ({YEAR_CHARGES} charges): {YEAR_CHARGES * per_charge / 3600.0:.1f} CPU hours; "
          f"{here_h:.1f} h on this machine (2 workers), {YEAR_CHARGES / cluster_rate / 60.0:.0f} min on a "
          f"{CLUSTER_CORES}-core cluster at this machine's speed per core")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
