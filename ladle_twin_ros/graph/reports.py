"""What the twin's nodes say on /diagnostics, as a player keeps it: each node's state, the input
samples it heard, the writers its input and /clock readers matched, its clock going back, its
lateness.

Pure (the player passes each status's fields): the guard against other graphs, the player's wait
for the graph to come up and the lockstep's wait for a restarted node read it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from ladle_twin_ros.topics import (
    CLOCK_BACK_KEY,
    INPUT_TOPICS,
    MATCHED_KEY,
    RECEIVED_KEY,
    REJECTED_KEY,
    WRITERS_KEY,
)

# the crane model's counts of commands it got after stepping past their stamp, and of clock
# jumps it skipped: a graph that did not keep up with the clock
# what the crane model reports when it could not keep up: commands applied late, the clock
# skipped, answers (hoist mode) it went on without
LATENESS = (REJECTED_KEY + "late_command", REJECTED_KEY + "clock_jump", REJECTED_KEY + "answer_late")


@dataclass
class NodeReports:
    """Every report heard, by status name (``ladle_twin/flow_node``). Counts keep the most any
    report of a name said: another graph's node of the same name reports too, and its reports
    must not hide this graph's evidence."""

    status: dict[str, str] = field(default_factory=dict)  # the last "LEVEL: message"
    # the input samples heard, by input topic, and the (sim) stamp of that report
    heard: dict[str, tuple[float, dict[str, int]]] = field(default_factory=dict)
    heard_most: dict[str, dict[str, int]] = field(default_factory=dict)
    writers_most: dict[str, dict[str, int]] = field(default_factory=dict)
    clock_back: dict[str, int] = field(default_factory=dict)
    # (wall time heard, writers each of its input and /clock readers matched) of the last report
    matched: dict[str, tuple[float, list[int]]] = field(default_factory=dict)
    lateness: dict[str, int] = field(default_factory=dict)  # "name:key" -> the most reported

    def add(self, name: str, level: str, message: str, values: Mapping[str, str], stamp: float,
            wall: float) -> None:
        """A node's status: its name, level name, message and key/values, stamped ``stamp``
        (the node's clock), heard at ``wall``."""
        self.status[name] = f"{level}: {message}"
        heard = _counts(values, RECEIVED_KEY)
        self.heard[name] = (stamp, heard)
        _keep_most(self.heard_most.setdefault(name, {}), heard)
        _keep_most(self.writers_most.setdefault(name, {}), _counts(values, WRITERS_KEY))
        self.clock_back[name] = max(self.clock_back.get(name, 0), int(values.get(CLOCK_BACK_KEY, 0)))
        self.matched[name] = (wall, [int(v) for k, v in values.items() if k.startswith(MATCHED_KEY)])
        for key in LATENESS:
            if key in values:
                self.lateness[f"{name}:{key}"] = max(self.lateness.get(f"{name}:{key}", 0), int(values[key]))

    def inputs_matched(self, name: str, since: float = -math.inf) -> bool:
        """The node's last report, heard after ``since`` (wall time), has each of its input and
        /clock readers matched to a writer. A player's writers can match a reader before that
        reader matches them, and a volatile reader loses what comes before (Fast DDS): only this
        says the node will get the first sample sent."""
        heard, counts = self.matched.get(name, (-math.inf, []))
        return heard > since and min(counts, default=1) >= 1

    def reported_since(self, name: str, stamp: float) -> bool:
        """The node reported at ``stamp`` or after (its clock)."""
        return self.heard.get(name, (-math.inf, {}))[0] >= stamp - 1e-6

    def foreign(self, sent: Mapping[str, int], outputs: bool = False) -> list[str]:
        """What only another graph's player explains, in words (empty: nothing): a node heard
        more input samples than this player ``sent``, an input reader matched a second writer,
        or a clock went back (this player's /clock never does); ``outputs``: a reader of another
        node's output matched a second writer too (another graph's node: only before any node
        restarted, whose old endpoint lingers until its lease runs out)."""
        out = [f"{_node(name)} heard {count} on {topic} (sent {sent.get(topic, 0)})"
               for name, heard in self.heard_most.items() for topic, count in heard.items()
               if topic in INPUT_TOPICS and count > sent.get(topic, 0)]
        out += [f"{_node(name)} matched {count} writers on {topic}"
                for name, writers in self.writers_most.items() for topic, count in writers.items()
                if (outputs or topic in INPUT_TOPICS) and count > 1]
        out += [f"the clock of {_node(name)} went back {n} times" for name, n in self.clock_back.items() if n]
        return out


def _counts(values: Mapping[str, str], prefix: str) -> dict[str, int]:
    return {k.removeprefix(prefix): int(v) for k, v in values.items() if k.startswith(prefix)}


def _keep_most(most: dict[str, int], counts: Mapping[str, int]) -> None:
    for key, count in counts.items():
        most[key] = max(most.get(key, 0), count)


def _node(status_name: str) -> str:
    return status_name.rpartition("/")[2]
