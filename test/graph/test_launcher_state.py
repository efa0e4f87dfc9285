"""The launcher's state dir: its nodes' checkpoints for one run, named by the launcher's PID, and
what a launcher killed without a chance to stop left behind, removed by the next one."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

from ladle_twin_ros.graph.launcher import STATE_ORPHAN_AGE, STATE_PREFIX, Launcher, remove_orphaned_state
from ladle_twin_ros.resources import config_path


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def _state_dir(temp: Path, pid: int, age: float, now: float) -> Path:
    folder = temp / f"{STATE_PREFIX}{pid}_x{age:.0f}"
    folder.mkdir()
    (folder / "flow_node.json").write_text("{}")
    os.utime(folder, (now - age, now - age))
    return folder


def test_only_a_dead_launchers_dir_left_alone_for_an_hour_is_removed(tmp_path: Path) -> None:
    now = time.time()
    dead = _dead_pid()
    orphan = _state_dir(tmp_path, dead, STATE_ORPHAN_AGE + 60.0, now)
    recent = _state_dir(tmp_path, dead, 60.0, now)  # a PID this process cannot see may be alive
    live = _state_dir(tmp_path, os.getpid(), STATE_ORPHAN_AGE + 60.0, now)
    unnamed = tmp_path / f"{STATE_PREFIX}q1_w2e3"  # no PID before the "_": not a launcher's of this kind
    unnamed.mkdir()
    os.utime(unnamed, (now - 2 * STATE_ORPHAN_AGE, now - 2 * STATE_ORPHAN_AGE))
    assert remove_orphaned_state(tmp_path, now) == [orphan]
    assert not orphan.exists() and recent.is_dir() and live.is_dir() and unnamed.is_dir()


def test_a_launchers_state_dir_names_it_and_goes_with_its_stop() -> None:
    launcher = Launcher(config_path("twin.yaml"))
    try:
        assert launcher.state_dir.name.startswith(f"{STATE_PREFIX}{os.getpid()}_")
        assert launcher.state_dir.is_dir()
    finally:
        launcher.stop()
    assert not launcher.state_dir.exists()
