"""`ladle-twin batch` on Dask distributed: a LocalCluster, and a real `dask scheduler` with two
`dask worker` processes on loopback, one of them killed mid-batch; a stopped batch resumed; bad
bags listed with their reasons while the others are stored; SQLite and PostgreSQL histories."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from helpers.corrupt import write_damaged, write_modified
from helpers.foreign_bag import write_foreign_copy, write_foreign_shift
from helpers.ports import free_port

from ladle_twin_ros import __version__
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.history.store import History
from ladle_twin_ros.offline.batch import BatchJob, find_bags, replay_bag
from ladle_twin_ros.offline.synthetic import ChargeSpec, ladle_campaign, write_charge
from ladle_twin_ros.params import DEFAULTS

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
BIN = Path(sys.executable).parent
DEADLINE = 240.0  # s for a batch of the archive below on this 2-core machine (it takes ~15)


@dataclass(frozen=True)
class Archive:
    root: Path
    truth: dict[str, float]  # a campaign bag's true c
    good_bags: int
    charges: int  # in the good bags
    bad: set[str]  # the bad bags' names


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Archive:
    """A plant's archive made several ways, in nested folders: a ladle's campaign as the mcap
    writer writes it (stamps of the plant's clock), three shifts of three charges spliced by it,
    a rosbag2 folder of this project's writer, a damaged copy (a gap, NaN tilts, inf cells,
    stamps going back); and two bad bags: not a bag at all, and tilts in degrees."""
    plant, root = load_plant(), tmp_path_factory.mktemp("archive")
    own = root / "own"  # this project's writer, the sources of the copies (not in the archive)
    campaign = ladle_campaign("L21", 0.33, 0.29, 4, seed=21)
    truth = {}
    for spec in campaign:
        bag = write_foreign_copy(write_charge(spec, plant, own), root / "plant" / "campaign" / f"{spec.name}.mcap",
                                 seed=spec.seed)
        truth[str(bag.resolve())] = spec.c
    short = [write_charge(ChargeSpec(f"short_{k}", 40 + k, 0.28 + 0.02 * k, 327000.0, (0, 5, 15, 40 + 5 * k),
                                     (0, 0, 30, 88), ladle_id=f"L3{k}"), plant, own) for k in range(3)]
    for k in range(3):
        write_foreign_shift([short[k], short[(k + 1) % 3], short[(k + 2) % 3]], root / "plant" / "shifts" /
                            f"shift_{k}.mcap", seed=k)
    folder_bag = write_charge(ChargeSpec("folder", 50, 0.31, 329000.0, (0, 10, 40, 200), (0, 0, 19, 88),
                                         ladle_id="L40"), plant, root / "plant" / "rosbag2")
    write_damaged(folder_bag, root / "plant" / "damaged.mcap", gap_s=(60.0, 64.0), nan_angle_every=37,
                  inf_cell_every=53, backwards_every=97, backwards_s=3)
    (root / "plant" / "bad").mkdir()
    (root / "plant" / "bad" / "not_a_bag.mcap").write_bytes(b"this is no MCAP file\n" * 10)

    def in_degrees(topic: str, msg: object) -> None:
        if topic.endswith("crane/ladle_angle"):
            msg.angle = math.degrees(msg.angle)  # type: ignore[attr-defined]

    write_modified(folder_bag, root / "plant" / "bad" / "degrees.mcap", in_degrees)
    return Archive(root / "plant", truth, good_bags=4 + 3 + 2, charges=4 + 9 + 2,
                   bad={"not_a_bag.mcap", "degrees.mcap"})


def _batch(*args: str, timeout: float = DEADLINE) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, "batch", *args, "--json", "--progress", "off"], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _stored(url: str) -> list[dict[str, object]]:
    with History(url) as history:
        return history.charges()


def _check_each_charge_once(url: str, archive: Archive) -> list[dict[str, object]]:
    rows = _stored(url)
    keys = [(r["bag_hash"], r["charge_index"]) for r in rows]
    assert len(keys) == len(set(keys)) == archive.charges
    assert {r["source"] for r in rows} == {"offline"} and all(r["twin_version"] == __version__ for r in rows)
    assert all(r["optimum_c"] is not None and r["mean_error_percent"] is not None for r in rows)
    return rows


@pytest.mark.parametrize("database", ["sqlite", "postgresql"])
def test_a_local_cluster_stores_every_charge_once_and_a_rerun_nothing(
        archive: Archive, database: str, tmp_path: Path, request: pytest.FixtureRequest) -> None:
    url = str(tmp_path / "history.sqlite") if database == "sqlite" else \
        request.getfixturevalue("postgres").create_database(f"b_{uuid.uuid4().hex[:8]}")
    first = _batch(str(archive.root), "--history", url, "--workers", "2")
    assert first.returncode == 1, first.stderr  # two bad bags: exit 1, the others stored
    result = json.loads(first.stdout)
    assert (result["bags"], result["charges"], result["stored"], result["skipped"]) == \
        (archive.good_bags + 2, archive.charges, archive.charges, 0)
    failed = {Path(f["bag"]).name: f["error"] for f in result["failed"]}
    assert set(failed) == archive.bad
    assert "degrees" in failed["degrees.mcap"] and "\n" not in "".join(failed.values())
    for name, error in failed.items():
        assert f"{name} failed: {error}" in first.stderr
    rows = _check_each_charge_once(url, archive)
    # the campaign's charges: their true c recovered, and the same rows `replay --offline` gives
    for bag, c in archive.truth.items():
        (row,) = [r for r in rows if r["bag"] == bag]
        assert abs(float(str(row["optimum_c"])) - c) < 0.01, (bag, row["optimum_c"], c)
        assert row["ladle_id"] == "L21" and row["c_source"] == "plant"
    shift = next(iter(sorted(archive.root.glob("shifts/*.mcap"))))
    replay = subprocess.run([*CLI, "replay", str(shift), "--offline", "--json"], capture_output=True, text=True,
                            timeout=120, check=False)
    assert replay.returncode == 0, replay.stderr
    mine = sorted((r for r in rows if r["bag"] == str(shift.resolve())), key=lambda r: int(str(r["charge_index"])))
    for row, charge in zip(mine, json.loads(replay.stdout)["charges"], strict=True):
        assert row["optimum_c"] == pytest.approx(charge["optimum_c"], rel=1e-12)
        assert row["mean_error_percent"] == pytest.approx(charge["error_percent"], rel=1e-12)
        assert row["ladle_id"] == charge["ladle_id"] and row["end_reason"] == charge["end_reason"]

    again = _batch(str(archive.root), "--history", url, "--workers", "1")
    assert again.returncode == 1, again.stderr
    result = json.loads(again.stdout)
    assert (result["stored"], result["skipped"], result["charges"]) == (0, archive.good_bags, archive.charges)
    assert {Path(f["bag"]).name for f in result["failed"]} == archive.bad
    assert [r["stored_at"] for r in _stored(url)] == [r["stored_at"] for r in rows]  # nothing written again


class DaskCluster:
    """A `dask scheduler` and `dask worker` processes on loopback, each a process of its own."""

    def __init__(self, tmp_path: Path, workers: int) -> None:
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.logs = tmp_path / "dask"
        self.logs.mkdir()
        self.scheduler = self._start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port",
                                                   self.address.rsplit(":", 1)[1], "--no-dashboard"])
        self.workers = [self._start(f"worker_{k}", ["worker", self.address, "--nthreads", "1", "--no-nanny",
                                                    "--no-dashboard", "--name", f"w{k}"]) for k in range(workers)]
        from distributed import Client

        self.client = Client(self.address, timeout=30)
        self.client.wait_for_workers(workers, timeout=60)

    def _start(self, name: str, args: list[str]) -> subprocess.Popen[bytes]:
        with (self.logs / f"{name}.log").open("wb") as log:
            return subprocess.Popen([str(BIN / "dask"), *args], stdout=log, stderr=subprocess.STDOUT)

    def close(self) -> None:
        self.client.close()
        for proc in [*self.workers, self.scheduler]:
            if proc.poll() is None:
                proc.terminate()
        for proc in [*self.workers, self.scheduler]:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[DaskCluster]:
    started = DaskCluster(tmp_path, 2)
    try:
        yield started
    finally:
        started.close()


def test_a_worker_killed_mid_batch_loses_no_charge_and_stores_none_twice(
        archive: Archive, cluster: DaskCluster, tmp_path: Path) -> None:
    """Two workers of a scheduler started apart; once the batch has stored a bag, the worker then
    running a bag's task is killed (SIGKILL): the scheduler runs its task again on the other, and
    the history holds every charge exactly once."""
    url = str(tmp_path / "history.sqlite")
    batch = subprocess.Popen([*CLI, "batch", str(archive.root), "--history", url, "--scheduler",
                              cluster.address, "--json", "--progress", "off"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + DEADLINE
    killed = None
    while killed is None and time.monotonic() < deadline and batch.poll() is None:
        busy = {addr: tasks for addr, tasks in cluster.client.processing().items() if tasks}
        stored = os.path.exists(url) and len(_stored(url)) > 0
        if stored and busy:
            names = {addr: info["name"] for addr, info in cluster.client.scheduler_info()["workers"].items()}
            addr, tasks = next(iter(busy.items()))
            killed = cluster.workers[int(str(names[addr]).removeprefix("w"))]
            killed.send_signal(signal.SIGKILL)
        else:
            time.sleep(0.05)
    assert killed is not None, "no worker was running a task once a bag was stored"
    assert tasks, "the killed worker was running none"
    out, err = batch.communicate(timeout=max(deadline - time.monotonic(), 1.0))
    assert batch.returncode == 1, err  # the two bad bags
    result = json.loads(out)
    assert (result["stored"], result["charges"]) == (archive.charges, archive.charges)
    assert {Path(f["bag"]).name for f in result["failed"]} == archive.bad
    _check_each_charge_once(url, archive)
    assert killed.wait(timeout=10) == -signal.SIGKILL


def test_a_stopped_batch_resumes_where_it_stopped(archive: Archive, tmp_path: Path) -> None:
    """SIGTERM once some bags are stored: exit 143, whole bags stored; the next run stores the
    rest and skips what the first stored."""
    url = str(tmp_path / "history.sqlite")
    batch = subprocess.Popen([*CLI, "batch", str(archive.root), "--history", url, "--workers", "1",
                              "--progress", "lines"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert batch.stderr is not None
    deadline = time.monotonic() + DEADLINE
    for line in batch.stderr:  # a line per charge done: "batch: 1 of about N charges"
        if (line.startswith("batch: ") and " of about " in line) or time.monotonic() > deadline:
            break
    batch.send_signal(signal.SIGTERM)
    batch.communicate(timeout=60)
    assert batch.returncode == 143
    first = _stored(url)
    bags = {r["bag_hash"] for r in first}
    assert first and len(bags) < archive.good_bags
    for digest in bags:  # whole bags: a shift's three charges, or none
        assert len([r for r in first if r["bag_hash"] == digest]) in (1, 3)
    rest = _batch(str(archive.root), "--history", url, "--workers", "2")
    result = json.loads(rest.stdout)
    assert result["skipped"] == len(bags) and result["stored"] == archive.charges - len(first)
    _check_each_charge_once(url, archive)


def test_bad_arguments_and_a_missing_scheduler_are_one_line(archive: Archive, tmp_path: Path) -> None:
    url = str(tmp_path / "h.sqlite")
    empty = tmp_path / "empty"
    empty.mkdir()
    notes = tmp_path / "notes.txt"
    notes.write_text("not a bag\n")
    for args, code, said in (
            ([str(archive.root), "--history", url, "--workers", "0"], 2, "--workers must be at least 1"),
            ([str(archive.root), "--history", url, "--workers", "2", "--scheduler", "tcp://x:1"], 2,
             "not allowed with argument"),
            ([str(tmp_path / "nowhere"), "--history", url], 2, "no such file or folder"),
            ([str(empty), "--history", url], 2, "no bags in"),
            ([str(notes), "--history", url], 2, "not a bag"),
            ([str(archive.root)], 2, "give --history URL"),
            ([str(archive.root), "--history", url, "--scheduler", f"tcp://127.0.0.1:{free_port()}"], 1,
             "no Dask scheduler answers at")):
        proc = _batch(*args, timeout=60)
        assert proc.returncode == code, (args, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert said in lines[-1] and proc.stdout == "", (args, proc.stderr)
        assert len(lines) == 1 or lines[0].startswith("usage:"), proc.stderr  # argparse: its usage first


def test_a_bags_task_in_process(archive: Archive) -> None:
    """replay_bag is the whole task: a bag already replayed is skipped unread, a bad one fails
    with its reason, the folders are searched for bags."""
    bags = find_bags([archive.root])
    assert len(bags) == archive.good_bags + 2 and all(b.is_absolute() for b in bags)
    assert find_bags([bags[0], bags[0]]) == [bags[0]]
    job = BatchJob(load_plant(), DEFAULTS, "", __version__)
    (shift,) = [b for b in bags if b.name == "shift_0.mcap"]
    outcome = replay_bag(str(shift), job, {}, {})
    assert not outcome.error and outcome.charges == 3 and {"read", "replay", "fit"} <= set(outcome.cpu_s)
    skipped = replay_bag(str(shift), job, {}, {outcome.rows[0].bag_hash: 3})
    assert skipped.skipped and skipped.charges == 3 and not skipped.rows
    (bad,) = [b for b in bags if b.name == "not_a_bag.mcap"]
    failed = replay_bag(str(bad), job, {}, {})
    assert failed.error and not failed.rows and "\n" not in failed.error
