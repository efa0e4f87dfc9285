"""A long command's progress: on a terminal, one line on stderr rewritten in place (what is done
of how much, a note such as the charge, the time left); nothing where stderr is no terminal (a
log, a pipe, CI), unless asked for plain lines (``--progress lines``: one every ``line_every``,
for logs and for scripts that wait on them)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Literal, TextIO

Mode = Literal["auto", "lines", "off"]
MODES: tuple[Mode, ...] = ("auto", "lines", "off")


def eta_text(seconds: float) -> str:
    if seconds < 60.0:
        return f"{seconds:.0f} s"
    minutes, secs = divmod(round(seconds), 60)
    return f"{minutes} min {secs:02d} s" if minutes < 60 else f"{minutes // 60} h {minutes % 60:02d} min"


class Progress:
    """``update(done)`` as the work goes on (``done`` of ``total``, in ``unit``); ``close()`` at the
    end. ``line`` formats a plain line from ``done``, ``total`` and ``unit``."""

    def __init__(self, what: str, total: float, unit: str, mode: Mode = "auto", *,
                 line: str = "{done:.0f} of {total:.0f} {unit}", line_every: float = 1.0,
                 lines_to: TextIO | None = None, terminal: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.what, self.total, self.unit, self.line = what, total, unit, line
        self.line_every = line_every
        self.terminal = terminal if terminal is not None else sys.stderr
        self.lines_to = lines_to if lines_to is not None else self.terminal
        self.live = mode == "auto" and self.terminal.isatty()
        self.lines = mode == "lines"
        self.clock = clock
        self.start = clock()
        self._next_line = line_every
        self._shown = 0  # characters of the line on the terminal

    def update(self, done: float, note: str = "") -> None:
        if self.lines:
            while done >= self._next_line - 1e-9:
                told = self._next_line
                self._next_line += self.line_every
                print(f"{self.what}: " + self.line.format(done=told, total=self.total, unit=self.unit),
                      file=self.lines_to, flush=True)
        if not self.live:
            return
        elapsed = self.clock() - self.start
        text = f"{self.what}: {done:.0f} of {self.total:.0f} {self.unit}"
        if self.total > 0:
            text += f" ({min(done / self.total, 1.0) * 100:.0f} %)"
        if note:
            text += f", {note}"
        if 0 < done < self.total and elapsed > 0:
            text += f", {eta_text(elapsed / done * (self.total - done))} left"
        self.terminal.write("\r" + text.ljust(self._shown))
        self.terminal.flush()
        self._shown = len(text)

    def close(self) -> None:
        """Clear the line (the command's own output follows on a clean line)."""
        if self.live and self._shown:
            self.terminal.write("\r" + " " * self._shown + "\r")
            self.terminal.flush()
            self._shown = 0
