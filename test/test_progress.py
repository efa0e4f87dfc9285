"""Progress of the long commands: a line rewritten in place on a terminal (done of total, the
time left), nothing in a pipe, plain lines when asked; and a real command under a pty."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from ladle_twin_ros.cli.batch import show_progress
from ladle_twin_ros.cli.progress import Progress, eta_text
from ladle_twin_ros.offline.batch import BagOutcome, BatchTotals
from ladle_twin_ros.resources import bag_path

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_on_a_terminal_one_line_with_the_time_left() -> None:
    term, clock = _Terminal(), _Clock()
    shown = Progress("replay", 300.0, "s of bag", terminal=term, clock=clock)
    clock.now += 10.0
    shown.update(100.0, "charge 1 of 2")
    clock.now += 5.0
    shown.update(150.0)
    shown.close()
    text = term.getvalue()
    assert "\rreplay: 100 of 300 s of bag (33 %), charge 1 of 2, 20 s left" in text
    assert "\rreplay: 150 of 300 s of bag (50 %), 15 s left" in text
    assert text.endswith("\r") and "\n" not in text  # cleared: the command's output starts clean


def test_nothing_in_a_pipe_plain_lines_when_asked() -> None:
    pipe = io.StringIO()
    quiet = Progress("report", 4, "steps", terminal=pipe)
    for k in range(1, 5):
        quiet.update(k)
    quiet.close()
    assert pipe.getvalue() == ""
    lines = io.StringIO()
    told = Progress("replay", 45.0, "s of bag", "lines", line="t = {done:.0f} s", line_every=10.0,
                    terminal=_Terminal(), lines_to=lines)
    for t in (1.0, 9.0, 10.0, 25.0, 44.0):  # 25 s jumps over 20 s: each step still told once
        told.update(t)
    assert lines.getvalue().splitlines() == ["replay: t = 10 s", "replay: t = 20 s", "replay: t = 30 s",
                                             "replay: t = 40 s"]
    term = _Terminal()
    off = Progress("replay", 45.0, "s", "off", terminal=term)
    off.update(20.0)
    assert term.getvalue() == ""


def test_eta_text() -> None:
    assert [eta_text(s) for s in (42.4, 125.0, 7260.0)] == ["42 s", "2 min 05 s", "2 h 01 min"]


def test_report_under_a_terminal_shows_progress_and_in_a_pipe_none(tmp_path: Path) -> None:
    args = [*CLI, "report", str(bag_path("charge_1")), "--out"]
    primary, secondary = os.openpty()
    try:
        proc = subprocess.run([*args, str(tmp_path / "tty")], stderr=secondary, stdout=subprocess.PIPE,
                              timeout=300, check=False)
        os.close(secondary)
        seen = b""
        while True:
            try:
                chunk = os.read(primary, 65536)
            except OSError:  # the pty's other end is closed and drained
                break
            if not chunk:
                break
            seen += chunk
    finally:
        os.close(primary)
    assert proc.returncode == 0
    text = seen.decode(errors="replace")
    assert "\rreport: 1 of 2 steps (50 %), calibrating" in text, text[-500:]
    assert "\rreport: 2 of 2 steps (100 %), drawing" in text, text[-500:]
    piped = subprocess.run([*args, str(tmp_path / "pipe")], capture_output=True, text=True, timeout=300,
                           check=False)
    assert piped.returncode == 0 and "report:" not in piped.stderr, piped.stderr[-500:]


def test_a_batch_shows_its_charges_of_an_estimated_total_the_rate_and_the_time_left() -> None:
    """Before every bag is read, the charges still to come are estimated from the bags done."""
    term, clock = _Terminal(), _Clock()
    shown = Progress("batch", 0, "charges", terminal=term, clock=clock)
    totals = BatchTotals(bags=4)
    for k in range(2):
        clock.now += 3.0
        totals.add(BagOutcome(f"bag_{k}", charges=3), 3, 0.0)
        show_progress(shown, totals)
    text = term.getvalue()
    assert "\rbatch: 6 of 12 charges (50 %), bag 2 of 4, 1.0 charges/s, 6 s left" in text
    clock.now += 1.0
    totals.add(BagOutcome("bag_2", error="not a bag"), 0, 0.0)
    show_progress(shown, totals)
    assert "of 8 charges (75 %), bag 3 of 4, 0.9 charges/s, 1 failed" in term.getvalue()
