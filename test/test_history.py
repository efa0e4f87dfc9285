"""The charge history (history.store) on SQLite and on a real PostgreSQL server started on
loopback, and `replay --history`, `calibrate --history` and `history` end to end."""

from __future__ import annotations

import csv
import datetime
import json
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import sqlalchemy as sa
from helpers.foreign_bag import write_foreign_copy, write_foreign_shift
from helpers.ports import free_port
from helpers.postgres import PostgresServer

from ladle_twin_ros.cli.history import LISTED
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.history import HistoryError
from ladle_twin_ros.history.store import SCHEMA_VERSION, ChargeRow, History, history_url
from ladle_twin_ros.history.store import charges as charges_table
from ladle_twin_ros.history.store import schema as history_schema
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.pipeline import replay_angle, split_charges
from ladle_twin_ros.offline.synthetic import ChargeSpec, ladle_campaign, write_charge

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]


@pytest.fixture(params=["sqlite", "postgresql"])
def url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A new, empty history: an SQLite file, or a database of its own on the real server."""
    if request.param == "sqlite":
        return str(tmp_path / "history.sqlite")
    server: PostgresServer = request.getfixturevalue("postgres")
    return server.create_database(f"h_{uuid.uuid4().hex[:8]}")


def _row(index: int, **values: object) -> ChargeRow:
    fields: dict[str, object] = {"source": "offline", "bag": "bags/x", "bag_hash": "ab12", "charge_index": index,
                                 "start_s": 10.0 * index, "end_s": 10.0 * index + 5.0, "initial_hm_kg": 330e3}
    return ChargeRow(**{**fields, **values})  # type: ignore[arg-type]


def test_a_charge_stored_again_is_one_row_updated(url: str) -> None:
    """The same charge of the same bag stored twice is one row; what the second result does not
    know (calibrate: no error at the plant's c) keeps the first's; another source is another row."""
    with History(url) as history:
        assert history.store([_row(1, c=0.32, mean_error_percent=0.42), _row(2, c=0.32)]) == 2
        history.store([_row(1, optimum_c=0.331, mean_error_percent=float("nan"))])
        rows = {r["charge_index"]: r for r in history.charges()}
        assert sorted(rows) == [1, 2]
        assert (rows[1]["c"], rows[1]["mean_error_percent"], rows[1]["optimum_c"]) == \
            pytest.approx((0.32, 0.42, 0.331))
        history.store([_row(1, source="dds", c=0.32)])
        assert sorted((r["source"], r["charge_index"]) for r in history.charges()) == \
            [("dds", 1), ("offline", 1), ("offline", 2)]
        assert history.schema_version == SCHEMA_VERSION


WRITER = """
import sys
from ladle_twin_ros.history.store import ChargeRow, History
url, me = sys.argv[1], int(sys.argv[2])
shared = [ChargeRow("offline", "bags/x", "ab12", k, 1.0 * k, 1.0 * k + 1, c=0.3 + 0.01 * me) for k in range(1, 21)]
own = [ChargeRow("offline", f"bags/w{me}", f"w{me}", k, 0.0, 1.0) for k in range(1, 6)]
with History(url) as history:
    for k in range(5):  # interleaved with the others: the shared rows over and over
        history.store(shared[4 * k:4 * k + 4] + own[k:k + 1])
"""


def test_since_and_until_are_the_charges_own_time(url: str) -> None:
    """Charges of a bag dated by the plant's clock are chosen by their hook (stored today, an
    archive of last month is last month's); a bag's stamps from 0 say no date: by when stored."""
    day = 86400.0
    dated = [_row(k, bag_hash=f"d{k}", start_s=1.7e9 + k * day, end_s=1.7e9 + k * day + 300.0) for k in range(1, 5)]
    with History(url) as history:
        history.store([*dated, _row(9, bag_hash="undated")])
        since = datetime.datetime.fromtimestamp(1.7e9 + 2 * day, datetime.UTC)
        until = datetime.datetime.fromtimestamp(1.7e9 + 4 * day, datetime.UTC)
        assert [r["charge_index"] for r in history.charges(since=since, until=until)] == [2, 3]
        now = datetime.datetime.now(datetime.UTC)
        assert [r["charge_index"] for r in history.charges(since=now - datetime.timedelta(hours=1))] == [9]
    listed = json.loads(subprocess.run([*CLI, "history", "--history", url, "--json", "--since", since.isoformat()],
                                       capture_output=True, text=True, timeout=60, check=True).stdout)["charges"]
    assert [(r["charge_index"], r["start"]) for r in listed] == [
        *((k, datetime.datetime.fromtimestamp(1.7e9 + k * day, datetime.UTC).isoformat()) for k in (2, 3, 4)),
        (9, None)]  # stored after it: its bag says no date


def test_writers_at_once_never_lose_or_duplicate_a_row(url: str) -> None:
    """Four processes store the same 20 charges and 5 of their own each, all at once (batch
    workers, two cranes' twins): every charge once."""
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, url, str(k)], stderr=subprocess.PIPE, text=True)
             for k in range(4)]
    for proc in procs:
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    with History(url) as history:
        rows = history.charges()
    keys = [(r["bag_hash"], r["charge_index"]) for r in rows]
    assert len(keys) == len(set(keys)) == 20 + 4 * 5


def test_a_newer_schema_is_refused(url: str) -> None:
    with History(url) as history:
        history.store([_row(1)])
    engine = sa.create_engine(history_url(url))
    with engine.begin() as conn:
        conn.execute(sa.text("UPDATE history_schema SET version = 99"))
    engine.dispose()
    with pytest.raises(HistoryError, match=f"schema version 99, newer than this twin's {SCHEMA_VERSION}"):
        History(url)


def test_a_database_of_schema_1_is_upgraded_in_place(url: str) -> None:
    """A history a twin of schema 1 wrote (no c_source): opened, it is upgraded (ALTER TABLE),
    its rows kept, and takes the new column; opened again, nothing more is done."""
    def columns(table: sa.Table, leave: str = "") -> list[sa.Column[object]]:
        return [sa.Column(c.name, c.type, primary_key=c.primary_key, nullable=c.nullable,
                          autoincrement=c.autoincrement) for c in table.columns if c.name != leave]

    v1 = sa.MetaData()
    sa.Table("charges", v1, *columns(charges_table, "c_source"),
             sa.UniqueConstraint("source", "crane", "bag_hash", "charge_index", name="one_row_per_charge"))
    sa.Table("history_schema", v1, *columns(history_schema))
    engine = sa.create_engine(history_url(url))
    v1.create_all(engine)
    with engine.begin() as conn:
        conn.execute(sa.text("INSERT INTO history_schema (id, version) VALUES (1, 1)"))
        conn.execute(v1.tables["charges"].insert().values(
            source="offline", crane="", bag="bags/old", bag_hash="old", charge_index=1, start_s=0.0, end_s=5.0,
            optimum_c=0.31, twin_version="0.1", stored_at=datetime.datetime.now(datetime.UTC)))
    engine.dispose()
    for _ in range(2):
        with History(url) as history:
            history.store([_row(2, c=0.32, c_source="ladle")])
            rows = {r["charge_index"]: r for r in history.charges()}
    assert (rows[1]["optimum_c"], rows[1]["c_source"]) == (0.31, None) and rows[2]["c_source"] == "ladle"
    engine = sa.create_engine(history_url(url))
    with engine.connect() as conn:
        assert conn.execute(sa.text("SELECT version FROM history_schema")).scalar() == SCHEMA_VERSION == 2
    engine.dispose()


def test_an_unreachable_database_is_one_line(tmp_path: Path) -> None:
    """No server at the URL: the command says so in one line, exit 1 (the result is not lost to a
    traceback), and hides the password it was given."""
    url = f"postgresql://twin:secret@127.0.0.1:{free_port()}/history"
    with pytest.raises(HistoryError, match="history database postgresql\\+psycopg://twin:\\*\\*\\*@127.0.0.1"):
        History(url)
    proc = subprocess.run([*CLI, "history", "--history", url], capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr and "secret" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A short charge of ladle L11 (named every 30 s), and it and one of ladle L12 (named once,
    no heat) back to back as an independent MCAP writer writes a shift."""
    folder = tmp_path_factory.mktemp("bags")
    single = write_charge(ChargeSpec("short", 31, 0.30, 328000.0, (0, 5, 15, 40), (0, 0, 30, 88), ladle_id="L11",
                                     heat_id="H1"), load_plant(), folder)
    other = write_charge(ChargeSpec("other", 32, 0.32, 326000.0, (0, 5, 15, 40), (0, 0, 30, 88), ladle_id="L12",
                                    ladle_id_every_s=0.0), load_plant(), folder)
    shift, _ = write_foreign_shift([single, other], folder / "two.mcap")
    return single, shift


def test_replay_and_calibrate_store_each_charge_once(url: str, bags: tuple[Path, Path], tmp_path: Path) -> None:
    """`replay --offline --history` of a shift stores its charges, with the c used and its errors;
    `calibrate --history` of a bag twice stores its charge once, the optimum c of calibrate's own
    result, keeping the replay's errors; `history --json` and `--csv` list them."""
    single, shift = bags
    replayed: dict[str, list[dict[str, object]]] = {}
    for bag in (shift, single):
        proc = subprocess.run([*CLI, "replay", str(bag), "--offline", "--json", "--history", url],
                              capture_output=True, text=True, timeout=300, check=False)
        assert proc.returncode == 0, proc.stderr
        assert "history: " in proc.stderr and "stored in" in proc.stderr
        replayed[str(bag)] = json.loads(proc.stdout)["charges"]
    assert len(replayed[str(shift)]) == 2
    for _ in range(2):
        cal = subprocess.run([*CLI, "calibrate", str(single), "--json", "--history", url], capture_output=True,
                             text=True, timeout=300, check=False)
        assert cal.returncode == 0, cal.stderr
    optimum = json.loads(cal.stdout)["bags"][str(single)]["optimum_c"]
    listed = subprocess.run([*CLI, "history", "--history", url, "--json", "--csv", str(tmp_path / "h.csv"),
                             "--parquet", str(tmp_path / "h.parquet")], capture_output=True, text=True, timeout=60,
                            check=False)
    assert listed.returncode == 0, listed.stderr
    rows = json.loads(listed.stdout)["charges"]
    assert len(rows) == 3 and {r["source"] for r in rows} == {"offline"}
    for name, charges in replayed.items():
        mine = sorted((r for r in rows if r["bag"] == name), key=lambda r: r["charge_index"])
        assert [r["charge_index"] for r in mine] == [c["charge_id"] for c in charges]
        for row, charge in zip(mine, charges, strict=True):
            assert row["mean_error_percent"] == pytest.approx(charge["error_percent"], rel=1e-12)
            assert row["initial_hm_kg"] == pytest.approx(charge["initial_hm_kg"], rel=1e-12)
            assert row["c"] == charge["c"] and row["end_reason"] == charge["end_reason"]
            assert row["incomplete"] is charge["incomplete"] and row["twin_version"]
            assert (row["ladle_id"], row["heat_id"] or "") == (charge["ladle_id"], charge["heat_id"])
    assert [(r["ladle_id"], r["heat_id"]) for r in rows if r["bag"] == str(shift)] == [("L11", "H1"), ("L12", None)]
    (calibrated,) = [r for r in rows if r["bag"] == str(single)]
    assert calibrated["optimum_c"] == pytest.approx(optimum, rel=1e-12)
    with (tmp_path / "h.csv").open(encoding="utf-8") as f:
        assert len(list(csv.DictReader(f))) == 3
    # the same rows, typed, as a data team reads them (heat_id of a bag without one: null)
    table = pq.read_table(tmp_path / "h.parquet")
    assert table.num_rows == 3 and table.column_names == list(LISTED)
    assert str(table.schema.field("stored_at").type) == "timestamp[us, tz=UTC]"
    assert table.column("mean_error_percent").to_pylist() == pytest.approx([r["mean_error_percent"] for r in rows])
    assert table.column("ladle_id").to_pylist() == [r["ladle_id"] for r in rows]


def test_history_judges_each_ladle_for_drift(tmp_path: Path) -> None:
    """A campaign stored with its ladles (as a plant's ladle tracking will give them): L04's c
    falls 0.015 a charge, L01's only scatters; `history --json` flags L04 by its fifth charge, not
    L01, and gives each ladle's c for its next charge."""
    url = str(tmp_path / "campaign.sqlite")
    rng = np.random.default_rng(4)
    rows = []
    for k in range(8):
        for ladle, fall in (("L01", 0.0), ("L04", 0.015)):
            c = 0.34 - fall * k + float(rng.uniform(-0.005, 0.005))
            rows.append(_row(k + 1, bag=f"bags/{ladle}_{k}", bag_hash=f"{ladle}{k}", ladle_id=ladle, optimum_c=c,
                             incomplete=False))
    with History(url) as history:
        history.store(rows)
    listed = subprocess.run([*CLI, "history", "--history", url, "--json", "--ladle", "L04", "--plot",
                             str(tmp_path / "c.png")], capture_output=True, text=True, timeout=60, check=False)
    assert listed.returncode == 0, listed.stderr
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / "c.png").stat().st_size > 10_000
    out = json.loads(listed.stdout)
    assert len(out["charges"]) == 8 and set(out["ladles"]) == {"L04"}
    l04 = out["ladles"]["L04"]
    assert l04["drift"] and l04["drift_detected_at_charge"] <= 5
    assert l04["c_trend_per_charge"] == pytest.approx(-0.015, abs=0.002) and l04["c_next"] < l04["c_latest"]
    everyone = json.loads(subprocess.run([*CLI, "history", "--history", url, "--json"], capture_output=True,
                                         text=True, timeout=60, check=True).stdout)["ladles"]
    assert not everyone["L01"]["drift"] and everyone["L01"]["c_next"] == pytest.approx(0.34, abs=0.005)


def test_a_drifting_ladles_own_c_keeps_its_later_charges_under_one_percent(tmp_path: Path) -> None:
    """An independent campaign (the mcap writer, stamps of the plant's clock 4 h apart): ladle
    L04's c falls from 0.34 to 0.24 over 9 charges. Its first 6 are calibrated into the history;
    each later one is replayed with the history (its ladle's own c from the charges that ended
    before it, then stored) and without (the plant's c, 0.32)."""
    url = str(tmp_path / "campaign.sqlite")
    bags = [write_foreign_copy(write_charge(spec, load_plant(), tmp_path / "own"), tmp_path / f"{spec.name}.mcap",
                               seed=spec.seed) for spec in ladle_campaign("L04", 0.34, 0.24, 9, seed=4)]
    cal = subprocess.run([*CLI, "calibrate", *map(str, bags[:6]), "--history", url], capture_output=True,
                         text=True, timeout=300, check=False)
    assert cal.returncode == 0, cal.stderr
    own = []
    for bag in bags[6:]:
        proc = subprocess.run([*CLI, "replay", str(bag), "--offline", "--json", "--history", url],
                              capture_output=True, text=True, timeout=300, check=False)
        assert proc.returncode == 0, proc.stderr
        own += json.loads(proc.stdout)["charges"]
    # the same charges at the plant's c, in this process (as the replay splits them)
    plant = [replay_angle(split_charges(read_charge(bag), load_plant())[0][1], load_plant(), 0.32).error.error_percent
             for bag in bags[6:]]
    assert [r["c_source"] for r in own] == ["ladle"] * 3 and all(r["ladle_id"] == "L04" for r in own)
    assert [r["c"] for r in own] == pytest.approx([0.265, 0.2525, 0.24], abs=0.006)  # the trend, not its lag
    assert all(error > 1.0 for error in plant), plant
    assert all(r["error_percent"] < 1.0 for r in own), [(r["c"], r["error_percent"]) for r in own]
    stored = json.loads(subprocess.run([*CLI, "history", "--history", url, "--json"], capture_output=True, text=True,
                                       timeout=60, check=True).stdout)
    assert len(stored["charges"]) == 9 and stored["ladles"]["L04"]["drift"]


def test_the_dds_graph_pours_a_known_ladle_at_its_own_c_as_offline(tmp_path: Path) -> None:
    """flow_node reads the ladles' charges from the history at its start and takes the ladle the
    tracking named by the weighing: the DDS replay pours at the ladle's c, as offline, equal
    result; the charge's row says where its c came from."""
    url = str(tmp_path / "campaign.sqlite")
    specs = ladle_campaign("L09", 0.30, 0.27, 4, seed=9)
    bags = [write_foreign_copy(write_charge(spec, load_plant(), tmp_path / "own"), tmp_path / f"{spec.name}.mcap",
                               seed=spec.seed) for spec in specs]
    subprocess.run([*CLI, "calibrate", *map(str, bags[:3]), "--history", url], capture_output=True, text=True,
                   timeout=300, check=True)
    rows = {}
    for how in ("--offline", "--fast"):
        step = ["--time-step", "0.005"] if how == "--fast" else []  # angle mode: the crane's step changes nothing here
        proc = subprocess.run([*CLI, "replay", str(bags[3]), how, *step, "--json", "--history", url], capture_output=True,
                              text=True, timeout=300, check=False)
        assert proc.returncode == 0, proc.stderr
        (rows[how],) = json.loads(proc.stdout)["charges"]
    offline, dds = rows["--offline"], rows["--fast"]
    assert offline["c_source"] == dds["c_source"] == "ladle" and dds["ladle_id"] == "L09"
    # the mean of its 3 charges before (0.30, 0.29, 0.28: too few to follow a trend)
    assert dds["c"] == pytest.approx(offline["c"], rel=1e-12) and abs(offline["c"] - 0.29) < 0.005
    assert dds["error_percent"] == pytest.approx(offline["error_percent"], abs=0.05)


def test_run_history_keeps_its_pending_charges_where_they_outlive_the_run(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from ladle_twin_ros.cli.live import _history_overrides

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.chdir(tmp_path)
    local = _history_overrides("h.sqlite", "/crane2")
    assert local == {"history": str(tmp_path / "h.sqlite"),
                     "pending_file": str(tmp_path / "state" / "ladle_twin" / "history_pending_crane2.jsonl")}
    plant = _history_overrides("postgresql://twin@db.plant/history", "")
    assert plant["history"] == "postgresql://twin@db.plant/history" and plant["pending_file"].endswith("_crane.jsonl")


def test_the_params_files_history_is_the_default(bags: tuple[Path, Path], tmp_path: Path) -> None:
    """`history:` under history_node in a --params file: calibrate stores there without --history."""
    import yaml

    from ladle_twin_ros.resources import config_path

    tree = yaml.safe_load(config_path("twin.yaml").read_text())
    url = str(tmp_path / "from_params.sqlite")
    tree["history_node"]["ros__parameters"]["history"] = url
    (tmp_path / "twin.yaml").write_text(yaml.safe_dump(tree))
    single, _ = bags
    cal = subprocess.run([*CLI, "calibrate", str(single), "--params", str(tmp_path / "twin.yaml")],
                         capture_output=True, text=True, timeout=300, check=False)
    assert cal.returncode == 0, cal.stderr
    with History(url) as history:
        assert [r["bag"] for r in history.charges()] == [str(single)]
