"""Charges not stored yet: a live twin keeps them on disk while its history database is away,
and writes them once it is back (the store's upsert makes a row written twice one row)."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from ladle_twin_ros.history import HistoryError
from ladle_twin_ros.history.store import ChargeRow, History


class PendingCharges:
    """A JSON-lines file of the charges still to store (it outlives the process that wrote it)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.last_error = ""

    def add(self, row: ChargeRow) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(dataclasses.asdict(row)) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def rows(self) -> list[ChargeRow]:
        if not self.path.exists():
            return []
        lines = self.path.read_text(encoding="utf-8").splitlines()
        return [ChargeRow(**json.loads(line)) for line in lines if line.strip()]

    def flush(self, url: str) -> int:
        """Store what is pending in the history at ``url``; the number stored (0: nothing was
        pending, or the database is away: :attr:`last_error` says why, the rows stay)."""
        rows = self.rows()
        if not rows:
            return 0
        try:
            with History(url) as history:
                history.store(rows)
        except HistoryError as exc:
            self.last_error = str(exc)
            return 0
        self.last_error = ""
        self.path.unlink()
        return len(rows)
