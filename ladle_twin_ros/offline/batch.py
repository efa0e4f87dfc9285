"""A plant's archive replayed on Dask distributed (``ladle-twin batch``): every charge of every
bag replayed offline and calibrated, into the charge history.

Each bag is one task, :func:`replay_bag`: on a worker it hashes the bag (one this twin version
already replayed into the history is skipped), reads it, replays each charge offline at the c
the twin would choose (its ladle's own from the history as it stood when the batch began, else
the plant's) and calibrates it, and returns the charges' rows. Nothing on a worker writes the
history: the client stores each bag's rows in one transaction as its task finishes, so a run
stopped at any moment leaves whole bags stored, and the next run skips them. A worker lost
mid-task (killed, out of memory) has its task run again on another by the scheduler; a bag's rows
are stored once, whichever worker computed them (and stored again they would update the same
rows: the history's upsert). A bad bag is a failed outcome with its one-line reason; the others
go on.
"""

from __future__ import annotations

import contextlib
import logging
import os
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from time import process_time
from typing import TYPE_CHECKING

from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.history.store import ChargeRow, History, bag_content_hash, charge_rows
from ladle_twin_ros.io.bag import BagError
from ladle_twin_ros.io.charge import charge_record, check_replayable, read_inputs
from ladle_twin_ros.offline import BatchError
from ladle_twin_ros.offline.pipeline import checked_charges
from ladle_twin_ros.offline.rows import KnownLadles, charge_cs, offline_rows, replay_offline
from ladle_twin_ros.params import TwinParams

if TYPE_CHECKING:  # Dask is loaded by the client and the workers only
    from distributed import Client

CONNECT_TIMEOUT = 10.0  # s to reach a cluster's scheduler
COSTS = ("read", "replay", "fit", "store")  # where a charge's CPU time goes
# A LocalCluster's workers without what slows a replay there (measured, docs/batch.md): the
# statistical profiler (stacks sampled every 10 ms) and the nanny's MALLOC_TRIM_THRESHOLD_=65536
# (every array over 64 KiB handed back to the system when freed, and faulted in again)
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


@dataclass(frozen=True)
class BatchJob:
    """What every bag's task needs (sent to the workers once per task, pickled)."""

    plant: Plant
    params: TwinParams  # flow_node.mode: angle or hoist
    namespace: str  # the crane's: its inputs are <namespace>/crane/... in the bags
    twin_version: str


@dataclass(frozen=True)
class BagOutcome:
    """One bag's task: its charges' rows, or skipped (already replayed), or failed (why)."""

    bag: str
    rows: tuple[ChargeRow, ...] = ()
    skipped: bool = False
    error: str = ""  # one line; "": it did not fail
    charges: int = 0  # in the bag (a skipped bag: as stored)
    cpu_s: Mapping[str, float] = field(default_factory=dict)  # read, replay, fit


def replay_bag(bag: str, job: BatchJob, known: KnownLadles, done: Mapping[str, int]) -> BagOutcome:
    """A bag's task: every charge replayed offline and calibrated (as ``replay --offline
    --history`` does it), its rows returned; skipped when its content hash is in ``done``
    (hash -> charges stored). ``known``: the history's ladles, for each charge's c."""
    start = process_time()
    path = Path(bag)
    try:
        digest = bag_content_hash(path)
        if digest in done:
            return BagOutcome(bag, skipped=True, charges=done[digest], cpu_s={"read": process_time() - start})
        ns, params = job.namespace, job.params
        record = charge_record(read_inputs(path, ns), path, ns)
        check_replayable(record, params.flow_node.mode, path, ns)
        charges = checked_charges(record, path, job.plant, params.flow_node)
        cpu = {"read": process_time() - start}
        # known is empty in hoist mode (run_batch): every charge then pours at the plant's c
        cs = charge_cs(charges, params.flow_node.coefficient(job.plant.flow_resistance_coefficient), known)
        replayed = replay_offline(record, charges, job.plant, params, cs, cpu=cpu)
    except (BagError, InputError, OSError) as exc:
        return BagOutcome(bag, error=_one_line(exc), cpu_s={"read": process_time() - start})
    rows = charge_rows(offline_rows(charges, replayed, cs, job.plant), bag, digest, ns, "offline",
                       job.twin_version)
    return BagOutcome(bag, tuple(rows), charges=len(rows), cpu_s=cpu)


def warm_up(plant: Plant) -> None:
    """What a worker's first task would otherwise pay for, paid at start-up: the imports, the
    compiled pour loop loaded (compiled, the first time on a machine), the plant's ladle tables
    and their rows of depths that a pour to the crane's last tilt needs."""
    import numpy as np  # noqa: PLC0415

    from ladle_twin_ros.core.ladle_geometry import tables_for  # noqa: PLC0415
    from ladle_twin_ros.core.pour import AngleSamples, simulate_angle_pour  # noqa: PLC0415

    tables = tables_for(plant)
    tilt = np.linspace(plant.crane.min_tilt, plant.crane.max_tilt, 2)
    simulate_angle_pour(tables, AngleSamples(np.array([0.0, 600.0]), tilt), 0.3, plant.hm_mass,
                        plant.hm_density, plant.ladle.lip_radius, plant.gravity, dt=0.05)


def find_bags(paths: Sequence[Path]) -> list[Path]:
    """The bags among ``paths``: a rosbag2 folder (its metadata.yaml), a bare .mcap or .db3 file;
    any other folder is searched for them (sorted, one bag once). Raises InputError for a path
    that is not there, or when there is no bag."""
    found: list[Path] = []
    for path in paths:
        if not path.exists():
            raise InputError(f"{path}: no such file or folder")
        if _is_bag(path):
            found.append(path)
        elif path.is_dir():
            found += _bags_under(path)
        else:
            raise InputError(f"{path}: not a bag (a rosbag2 folder, a .mcap or a .db3 file)")
    unique = list(dict.fromkeys(p.resolve() for p in found))
    if not unique:
        raise InputError(f"no bags in {', '.join(str(p) for p in paths)} (rosbag2 folders, .mcap or .db3 "
                         "files)")
    return unique


def _is_bag(path: Path) -> bool:
    return (path / "metadata.yaml").is_file() if path.is_dir() else path.suffix in (".mcap", ".db3")


def _bags_under(folder: Path) -> list[Path]:
    out: list[Path] = []
    for entry in sorted(folder.iterdir()):
        if _is_bag(entry):
            out.append(entry)
        elif entry.is_dir():
            out += _bags_under(entry)
    return out


@dataclass
class BatchTotals:
    """A batch so far: bags done of ``bags``, charges in them, stored, skipped, failed, CPU."""

    bags: int
    done: int = 0
    charges: int = 0
    stored: int = 0
    skipped: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)  # (bag, why)
    cpu_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(COSTS, 0.0))

    def add(self, outcome: BagOutcome, stored: int, store_cpu: float) -> None:
        self.done += 1
        self.charges += outcome.charges
        self.stored += stored
        self.skipped += outcome.skipped
        if outcome.error:
            self.failed.append((outcome.bag, outcome.error))
        for cost, seconds in (*outcome.cpu_s.items(), ("store", store_cpu)):
            self.cpu_s[cost] += seconds


def run_batch(bags: Sequence[Path], job: BatchJob, history: History, client: Client, *, force: bool = False,
              each: Callable[[BagOutcome, BatchTotals], None] | None = None) -> BatchTotals:
    """Every bag's task on ``client``'s cluster, each bag's rows stored in ``history`` as its task
    finishes (``each`` is told); ``force``: bags already replayed too."""
    from distributed import as_completed  # noqa: PLC0415 (Dask on demand)
    from distributed.scheduler import KilledWorker  # noqa: PLC0415

    client.run(warm_up, job.plant)
    done = {} if force else history.replayed_bags(job.namespace, job.twin_version)
    known = history.ladle_charges() if job.params.flow_node.mode == "angle" else {}
    known_f, done_f = client.scatter([known, done], broadcast=True, hash=False)
    run = uuid.uuid4().hex[:8]
    tasks = {client.submit(replay_bag, str(bag), job, known_f, done_f, key=f"replay-bag-{run}-{k}",
                           pure=False): str(bag) for k, bag in enumerate(bags)}
    totals = BatchTotals(len(bags))
    for future in as_completed(tasks):
        bag = tasks[future]
        try:
            outcome: BagOutcome = future.result()
        except KilledWorker as exc:  # the scheduler gave up on it: it killed every worker it ran on
            outcome = BagOutcome(bag, error=f"its task killed the workers it ran on ({_one_line(exc)}): "
                                            "out of memory?")
        except Exception as exc:  # a bug on a worker fails its bag, not the batch
            outcome = BagOutcome(bag, error=f"internal error (a bug; please report it): "
                                            f"{type(exc).__name__}: {_one_line(exc)}")
        future.release()
        start = process_time()
        stored = history.store(outcome.rows)
        totals.add(outcome, stored, process_time() - start)
        if each is not None:
            each(outcome, totals)
    return totals


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler`` (``tcp://host:8786``), else of a LocalCluster of
    ``workers`` processes (default: one per core) of one thread each, closed on leaving."""
    import dask  # noqa: PLC0415 (Dask on demand)
    from distributed import Client, LocalCluster  # noqa: PLC0415

    # the scheduler's and workers' news (each start, connection, close) is not the command's
    logging.getLogger("distributed").setLevel(logging.ERROR)

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"no Dask scheduler answers at {scheduler} within {CONNECT_TIMEOUT:g} s "
                             f"({_one_line(exc)}): start one (`dask scheduler`) or give its address"
                             ) from None
        with client:
            yield client
        return
    try:
        with dask.config.set(WORKER_CONFIG):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=":0", scheduler_port=0,
                                   silence_logs=logging.ERROR)
    except (OSError, RuntimeError) as exc:
        raise BatchError(f"the local Dask cluster did not start: {_one_line(exc)}") from exc
    with cluster, Client(cluster) as client:
        yield client


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
