"""Node state kept on disk across a restart: one small JSON file per node, replaced atomically."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


class Checkpoints:
    """``folder/<node>.json``; a folder of None keeps nothing (no checkpoints)."""

    def __init__(self, folder: Path | None, node: str) -> None:
        self.path = folder / f"{node}.json" if folder is not None else None

    def save(self, state: dict[str, Any]) -> None:
        if self.path is None:
            return
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(state), encoding="utf-8")
        os.replace(tmp, self.path)  # a reader sees the old file or the new one, never half of one

    def load(self) -> dict[str, Any] | None:
        """The state saved by this node's previous process in the same run, if any."""
        if self.path is None or not self.path.is_file():
            return None
        try:
            state = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None  # unreadable: start clean (and the node says so)
        return state if isinstance(state, dict) else None
