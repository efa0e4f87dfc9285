"""The charge history: every finished charge the twin replayed, calibrated or followed, in a
database. SQLite (a file: embedded, nothing to install) by default; PostgreSQL for a plant
(``postgresql://user@host/db``), the same schema through SQLAlchemy Core on both.

A charge is one row, keyed by where it came from (``source``: ``offline`` for ``replay
--offline`` and ``calibrate``, which compute the same charge; ``dds`` for a replay through the
graph; ``live`` for a crane's own feed), the crane (namespace), the bag's content hash and the
charge's index in it. Storing it again updates that row: a value the new result does not
know (None: ``calibrate`` has no error at the plant's c) keeps the one stored. The upsert is one
statement (``INSERT ... ON CONFLICT DO UPDATE``), so writers at once (batch workers, two cranes'
twins) never lose or duplicate a row.

The schema is versioned (:data:`SCHEMA_VERSION`, in ``history_schema``): a database of an older
version is upgraded in place by the steps in :data:`UPGRADES`, one of a newer twin is refused.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError

from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.history import HistoryError
from ladle_twin_ros.io.stamps import WALL_CLOCK_FROM

SCHEMA_VERSION = 2
SOURCES = ("offline", "dds", "live")
_KEY = ("source", "crane", "bag_hash", "charge_index")


@dataclass(frozen=True)
class ChargeRow:
    """One finished charge as the history keeps it (SI units; None: not known)."""

    source: str
    bag: str  # the bag's path as given ("" for a live charge)
    bag_hash: str  # sha256 of the bag's data files (a live charge: its crane and start)
    charge_index: int  # 1, 2, ... in the bag
    start_s: float  # s, the charge's hook (bag time)
    end_s: float  # s
    crane: str = ""  # the crane's namespace
    # None: not known to the result stored (a row stored again keeps the value it has)
    ladle_id: str | None = None
    heat_id: str | None = None
    initial_hm_kg: float | None = None
    poured_hm_kg: float | None = None
    mean_error_percent: float | None = None
    mean_error_percent_first75: float | None = None
    c: float | None = None  # the c the twin poured with
    c_source: str | None = None  # where that c came from: "ladle" (its own), "plant", "given" (schema 2)
    optimum_c: float | None = None
    incomplete: bool | None = None
    joined_mid_charge: bool | None = None
    node_restarted: bool | None = None
    inputs_missing: bool | None = None
    end_reason: str | None = None
    twin_version: str = ""

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise InputError(f"history source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                object.__setattr__(self, f.name, None)  # NaN/inf: not known


_metadata = sa.MetaData()
charges = sa.Table(
    "charges", _metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("source", sa.String(16), nullable=False),
    sa.Column("crane", sa.String(200), nullable=False),
    sa.Column("bag", sa.Text, nullable=False),
    sa.Column("bag_hash", sa.String(200), nullable=False),
    sa.Column("charge_index", sa.Integer, nullable=False),
    sa.Column("start_s", sa.Float, nullable=False),
    sa.Column("end_s", sa.Float, nullable=False),
    sa.Column("ladle_id", sa.String(200)),
    sa.Column("heat_id", sa.String(200)),
    sa.Column("initial_hm_kg", sa.Float),
    sa.Column("poured_hm_kg", sa.Float),
    sa.Column("mean_error_percent", sa.Float),
    sa.Column("mean_error_percent_first75", sa.Float),
    sa.Column("c", sa.Float),
    sa.Column("c_source", sa.String(16)),
    sa.Column("optimum_c", sa.Float),
    sa.Column("incomplete", sa.Boolean),
    sa.Column("joined_mid_charge", sa.Boolean),
    sa.Column("node_restarted", sa.Boolean),
    sa.Column("inputs_missing", sa.Boolean),
    sa.Column("end_reason", sa.Text),
    sa.Column("twin_version", sa.String(64), nullable=False),
    sa.Column("stored_at", sa.DateTime(timezone=True), nullable=False),
    sa.UniqueConstraint(*_KEY, name="one_row_per_charge"),
)
# one row (id 1): two twins opening a new database at once cannot both write it
schema = sa.Table("history_schema", _metadata,
                  sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
                  sa.Column("version", sa.Integer, nullable=False))
SQLITE_BUSY_WAIT = 60.0  # s a writer waits for another's lock on an SQLite file
CONNECT_TIMEOUT = 10  # s to reach a PostgreSQL server (libpq waits for ever by default)
# version -> the statements that take a database of the version before to it (1 is the first)
UPGRADES: dict[int, Sequence[str]] = {
    2: ["ALTER TABLE charges ADD COLUMN c_source VARCHAR(16)"],  # where the c poured with came from
}
_FIELDS = [f.name for f in dataclasses.fields(ChargeRow)]


def history_url(text: str) -> str:
    """The SQLAlchemy URL of ``--history``: a URL as given (``postgresql://`` through psycopg 3),
    anything else a path of an SQLite file."""
    if text.startswith(("postgresql://", "postgres://")):
        return "postgresql+psycopg://" + text.split("://", 1)[1]
    if "://" in text:
        return text
    return f"sqlite:///{Path(text).expanduser().resolve()}"


def shown_url(url: str) -> str:
    """``url`` as logs and terminals may show it: without its password."""
    try:
        return sa.make_url(history_url(url)).render_as_string(hide_password=True)
    except sa.exc.ArgumentError:
        return repr(url)


def bag_content_hash(bag: Path) -> str:
    """sha256 of a bag's data (its MCAP or sqlite3 files, by name; not metadata.yaml, which a
    reindex rewrites): the same recording under another path is the same bag."""
    files = sorted(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")) if bag.is_dir() else [bag]
    digest = hashlib.sha256()
    for path in files:
        with path.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


class History:
    """A charge history database (:func:`history_url`); created, or upgraded, on first use."""

    def __init__(self, url: str) -> None:
        self.url = history_url(url)
        try:
            wait = ({"timeout": SQLITE_BUSY_WAIT} if self.url.startswith("sqlite")
                    else {"connect_timeout": CONNECT_TIMEOUT} if self.url.startswith("postgresql") else {})
            self.engine = sa.create_engine(self.url, connect_args=wait)
            self._prepare()
        except DBAPIError as exc:
            raise HistoryError(f"history database {self.shown_url}: {_first_line(exc)}") from exc
        except ModuleNotFoundError as exc:
            raise HistoryError(f"history database {self.shown_url}: its driver is not installed "
                               f"({exc.name})") from exc

    @property
    def shown_url(self) -> str:
        return shown_url(self.url)

    def _prepare(self) -> None:
        with self.engine.connect():  # a server that is not there fails here, once, not per attempt below
            pass
        for attempt in range(3):  # writers creating the tables at once: all but one lose the race
            try:
                _metadata.create_all(self.engine)
                with self.engine.begin() as conn:
                    version = conn.execute(sa.select(schema.c.version)).scalar()
                    if version is None:
                        conn.execute(schema.insert().values(id=1, version=SCHEMA_VERSION))
                        return
                    self._upgrade(conn, version)
                return
            except (IntegrityError, OperationalError, sa.exc.ProgrammingError):
                if attempt == 2:
                    raise

    def _upgrade(self, conn: sa.Connection, version: int) -> None:
        """A database of an older schema to this twin's, in place; one of a newer one refused."""
        if version > SCHEMA_VERSION:
            raise HistoryError(f"history database {self.shown_url} has schema version {version}, "
                               f"newer than this twin's {SCHEMA_VERSION}: use the twin that wrote it, "
                               "or a newer one")
        for step in range(version + 1, SCHEMA_VERSION + 1):
            for statement in UPGRADES[step]:
                conn.execute(sa.text(statement))
            conn.execute(schema.update().values(version=step))

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> History:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def schema_version(self) -> int:
        with self.engine.connect() as conn:
            return int(conn.execute(sa.select(schema.c.version)).scalar_one())

    def store(self, rows: Iterable[ChargeRow]) -> int:
        """Store each charge (one row per key, updated when it is there); the number stored."""
        values = [{**dataclasses.asdict(r), "stored_at": datetime.datetime.now(datetime.UTC)} for r in rows]
        if not values:
            return 0
        insert: Any = (postgresql.insert(charges) if self.engine.dialect.name == "postgresql"
                       else sqlite.insert(charges))
        # a value the new result does not know (None) keeps the stored one
        keep = {name: sa.func.coalesce(insert.excluded[name], charges.c[name]) for name in _FIELDS
                if name not in _KEY}
        statement = insert.on_conflict_do_update(index_elements=list(_KEY),
                                                 set_={**keep, "stored_at": insert.excluded.stored_at})
        try:
            with self.engine.begin() as conn:
                conn.execute(statement, values)
        except DBAPIError as exc:
            raise HistoryError(f"history database {self.shown_url}: {_first_line(exc)}") from exc
        return len(values)

    def replayed_bags(self, crane: str, twin_version: str) -> dict[str, int]:
        """The content hashes of the bags whose every stored charge this twin version replayed
        offline and calibrated for ``crane`` (its error and optimum c both known), each with its
        number of charges: what ``batch`` skips."""
        col = charges.c
        query = (sa.select(col.bag_hash, sa.func.count())
                 .where(col.source == "offline", col.crane == crane, col.twin_version == twin_version)
                 .group_by(col.bag_hash)
                 .having(sa.func.count() == sa.func.count(col.optimum_c))
                 .having(sa.func.count() == sa.func.count(col.mean_error_percent)))
        try:
            with self.engine.connect() as conn:
                return {str(digest): int(count) for digest, count in conn.execute(query)}
        except DBAPIError as exc:
            raise HistoryError(f"history database {self.shown_url}: {_first_line(exc)}") from exc

    def ladle_charges(self) -> dict[str, list[tuple[float, float]]]:
        """Every known ladle's charges that tell its c (:func:`ladle_charges`)."""
        return ladle_charges(self.charges())

    def charges(self, ladle_id: str | None = None, since: datetime.datetime | None = None,
                until: datetime.datetime | None = None) -> list[dict[str, Any]]:
        """The stored charges whose start lies in ``[since, until)``, in the order stored: the
        charge's hook by the plant's clock, or for a charge of a bag stamped from 0 (no date,
        io.stamps.WALL_CLOCK_FROM) when it was stored."""
        query = sa.select(charges).order_by(charges.c.stored_at, charges.c.id)
        if ladle_id is not None:
            query = query.where(charges.c.ladle_id == ladle_id)
        dated = charges.c.start_s >= WALL_CLOCK_FROM
        if since is not None:
            query = query.where(sa.or_(sa.and_(dated, charges.c.start_s >= since.timestamp()),
                                       sa.and_(~dated, charges.c.stored_at >= since)))
        if until is not None:
            query = query.where(sa.or_(sa.and_(dated, charges.c.start_s < until.timestamp()),
                                       sa.and_(~dated, charges.c.stored_at < until)))
        try:
            with self.engine.connect() as conn:
                return [dict(row._mapping) for row in conn.execute(query)]
        except DBAPIError as exc:
            raise HistoryError(f"history database {self.shown_url}: {_first_line(exc)}") from exc


def row_float(row: Mapping[str, object], key: str) -> float | None:
    value = row.get(key)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def row_text(row: Mapping[str, object], key: str) -> str | None:
    """A row's id, None when it has none (a row stored again keeps the one it has)."""
    value = row.get(key)
    return str(value) if value else None


def charge_rows(rows: Iterable[Mapping[str, object]], bag: str, bag_hash: str, crane: str, source: str,
                twin_version: str) -> list[ChargeRow]:
    """``replay --json``'s charge rows (offline.rows.charge_row) as the history keeps them."""
    return [ChargeRow(source=source, bag=bag, bag_hash=bag_hash, charge_index=int(str(r["charge_id"])),
                      start_s=float(str(r["start_s"])), end_s=float(str(r["end_s"])), crane=crane,
                      ladle_id=row_text(r, "ladle_id"), heat_id=row_text(r, "heat_id"),
                      initial_hm_kg=row_float(r, "initial_hm_kg"), poured_hm_kg=row_float(r, "poured_hm_kg"),
                      mean_error_percent=row_float(r, "error_percent"),
                      mean_error_percent_first75=row_float(r, "error_percent_first75"), c=row_float(r, "c"),
                      c_source=row_text(r, "c_source"),
                      optimum_c=row_float(r, "optimum_c"), incomplete=bool(r.get("incomplete")),
                      joined_mid_charge=bool(r.get("joined_mid_charge")),
                      node_restarted=bool(r.get("node_restarted")),
                      inputs_missing=bool(r.get("inputs_missing")),
                      end_reason=str(r.get("end_reason", "")), twin_version=twin_version)
            for r in rows]


def ladle_charges(rows: Iterable[dict[str, Any]]) -> dict[str, list[tuple[float, float]]]:
    """Per known ladle among ``rows`` (:meth:`History.charges`), the charges that tell its c, in
    the order they ended: complete (an incomplete charge, or one joined mid-pour, fits the c of
    part of a pour), with an optimum c, each charge once whatever computed it (offline, DDS,
    live: the first row stored of it)."""
    out: dict[str, dict[tuple[object, object, object], tuple[float, float]]] = {}
    for row in rows:
        if row["ladle_id"] and row["optimum_c"] is not None and not row["incomplete"] \
                and not row["joined_mid_charge"]:
            key = (row["crane"], row["bag_hash"], row["charge_index"])
            charge = (float(row["end_s"]), float(row["optimum_c"]))
            out.setdefault(str(row["ladle_id"]), {}).setdefault(key, charge)
    return {ladle: sorted(charges.values()) for ladle, charges in out.items()}


def _first_line(exc: BaseException) -> str:
    inner = getattr(exc, "orig", None) or exc
    return str(inner).strip().splitlines()[0] if str(inner).strip() else type(inner).__name__
