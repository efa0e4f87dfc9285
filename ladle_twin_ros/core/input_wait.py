"""How long a rule waits for an input it holds something back for (the load cells).

The flow holds its newest tilt, the crane model its next step, until the load cells reach their
stamp (a new ladle shows there first), and go on without them when none has come for ``limit``
s of wall time (a PLC outage, a reader restarted, a bag's end). A node busy for that long
(answering the states of a weighing window at once, on a loaded machine) has the load cells it
waits for unread in its own queue: it gives up only once it has held for a check period too, in
which it reads them. The nodes check that often.
"""

from __future__ import annotations

CHECKS_PER_WAIT = 4  # a node checks whether what it holds is late this often per ``limit``


class InputWait:
    """:meth:`heard` at each sample of the input; :meth:`late` whenever something is held back
    for it (the first call since it was heard starts the hold)."""

    def __init__(self, limit: float) -> None:
        self.limit = limit  # s of wall time
        self.heard_at: float | None = None  # wall time
        self.holding_since: float | None = None  # wall time

    @property
    def check_period(self) -> float:
        """s of wall time between a node's checks, and the least a hold lasts before it is late."""
        return self.limit / CHECKS_PER_WAIT

    def heard(self, wall: float) -> None:
        """The input came at ``wall``: what waited for it goes on; the next hold counts afresh."""
        self.heard_at = wall
        self.holding_since = None

    def expect(self, wall: float) -> None:
        """What comes with the input came at ``wall`` (the PLC's commands come with its load
        cells): an input never heard is waited for from now, as if heard then."""
        if self.heard_at is None:
            self.heard(wall)

    def late(self, wall: float) -> bool:
        """Held back at ``wall`` (s): True if the input has not come for ``limit`` and the hold
        has lasted a check period, or if it was never heard (nothing waits for an input that has
        not begun to come)."""
        if self.heard_at is None:
            return True
        if self.holding_since is None:
            self.holding_since = wall
        return wall - self.heard_at > self.limit and wall - self.holding_since >= self.check_period
