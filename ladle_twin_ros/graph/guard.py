"""The guard of a live replay: its result is its own graph's, or it is refused.

Another graph on the replay's topics (a second replay, ``ros2 bag play``, a live twin) would mix
its messages into the result. The guard looks for it three ways: writers and readers on the
topics beyond this graph's own (polled), the nodes' reports of more input samples than this
player sent, of an input reader that ever matched a second writer, or of a clock going back
(sticky: a player that came and went between two polls still shows). It also holds the clock
while a node the launcher restarted rejoins.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ladle_twin_ros.graph import GraphError
from ladle_twin_ros.graph.player import SYNC_TOPICS, BagPlayer
from ladle_twin_ros.topics import CLOCK_TOPIC, INPUT_TOPICS, TWIN_NODES, diagnostics_name

Poll = Callable[[], bool]  # the launcher's check: True when a node died (the player waits for it)
ALONE_CHECK_PERIOD = 0.1  # s of wall time between checks that no other graph shares the topics
DIAGNOSTICS_WAIT = 2.0  # s of wall time for the nodes' last /diagnostics (sent once a second)
REMEDY = "Stop it, or replay in a domain of its own (the default; --domain-id N)"


class GraphGuard:
    """The replayed graph as the player sees it: the launcher's ``poll`` (True when a node died:
    the launcher restarts it after a back-off), a wait for a restarted node to rejoin before the
    clock goes on (a node still starting would miss ticks and inputs), and the checks that no
    other graph shares the replay's topics. ``readers``: this graph's readers of each input."""

    def __init__(self, node: BagPlayer, poll: Poll | None, timeout: float, readers: dict[str, int]) -> None:
        self.node, self._poll, self.timeout = node, poll, timeout
        self._known: set[tuple[str, str, bytes]] | None = None  # _readers_now() when a node died
        self.died = False
        # what this replay's own graph has: one writer of /clock and each input (the player),
        # ``readers`` readers of each input, one writer of each twin output
        self._player_topics = [CLOCK_TOPIC, *(node.resolve_topic_name(t) for t in INPUT_TOPICS)]
        self._readers = {node.resolve_topic_name(t): n for t, n in readers.items()}
        self._outputs = [node.resolve_topic_name(t) for t in SYNC_TOPICS]
        self._next_check = 0.0

    def check_alone(self, strict: bool = False, now: bool = False) -> None:
        """Raise GraphError when another graph publishes on the replay's topics, or the nodes'
        reports show one did. Strict (before the first slice) also counts readers of the inputs
        and writers of the outputs; once a node has restarted, its old endpoints linger until
        their lease runs out."""
        wall = time.monotonic()
        if not (strict or now) and wall < self._next_check:
            return
        self._next_check = wall + ALONE_CHECK_PERIOD
        counts = {t: self.node.count_publishers(t) for t in self._player_topics}
        if strict or not self.died:
            counts.update({t: self.node.count_publishers(t) for t in self._outputs})
        foreign = [f"{n} writers on {t}" for t, n in counts.items() if n > 1]
        if strict:
            readers = {t: self.node.count_subscribers(t) for t in self._readers}
            foreign += [f"{readers[t]} readers on {t} (this graph has {n})"
                        for t, n in self._readers.items() if readers[t] > n]
        if foreign:
            raise GraphError(f"another graph shares this replay's topics in ROS domain {self._domain} "
                             f"({'; '.join(foreign)}): its messages would mix into the result. {REMEDY}")
        self.refuse_mixed()

    def refuse_mixed(self) -> None:
        """Raise GraphError when the nodes' reports show what only another graph's player
        explains (:meth:`NodeReports.foreign`), so the result would mix the two."""
        foreign = self.node.reports.foreign(self.node.sent, outputs=not self.died)
        if foreign:
            raise GraphError(f"another graph shares this replay's topics in ROS domain {self._domain}: this "
                             f"replay's nodes heard a graph that is not this one ({'; '.join(foreign)}), so "
                             f"the result would mix the two. {REMEDY}")

    def check_inputs_own(self, end: float) -> None:
        """:meth:`refuse_mixed` once every node reported at the replay's ``end`` (another graph's
        player may have fed this graph's nodes while they started, then quit)."""
        names = [diagnostics_name(n) for n in TWIN_NODES]
        self.node.spin_until(lambda: all(self.node.reports.reported_since(n, end) for n in names),
                             2 * DIAGNOSTICS_WAIT)
        self.refuse_mixed()

    @property
    def _domain(self) -> int:
        return int(self.node.context.get_domain_id())

    def _readers_now(self) -> set[tuple[str, str, bytes]]:
        """(topic, node name, endpoint id) of the readers of /clock and the inputs: by endpoint
        id, since a killed node's readers stay in the graph until their lease runs out."""
        return {(topic, info.node_name, bytes(info.endpoint_gid)) for topic in self._player_topics
                for info in self.node.get_subscriptions_info_by_topic(topic)}

    def _rejoined(self, known: set[tuple[str, str, bytes]], since: float) -> bool:
        """A restarted node (a new /clock reader) reads again every input its old process read,
        and says so (its /diagnostics, sent after ``since``, has each input and /clock reader
        matched to a writer): the inputs are volatile, so one sent before its reader matched
        would be lost, and this player's writers can see a new reader before that reader sees
        them."""
        new = self._readers_now() - known
        names = {name for topic, name, _ in new if topic == CLOCK_TOPIC}
        readers = bool(names) and all(any(t == topic and n == name for t, n, _ in new)
                                      for topic, name, _ in known if name in names)
        reports = self.node.reports
        return readers and all(reports.inputs_matched(diagnostics_name(name), since) for name in names)

    def poll(self) -> None:
        if self._poll is not None and self._poll():
            self.died = True
            if self._known is None:
                self._known = self._readers_now()
        self.check_alone()

    @property
    def node_down(self) -> bool:
        """A node died and has not rejoined yet: nothing it would answer is worth waiting for."""
        return self._known is not None

    def rejoin(self) -> bool:
        """Wait for a restarted node to rejoin; True if one had died."""
        known = self._known
        if known is None:
            return False
        self._known = None
        since = time.monotonic()

        def back() -> bool:
            if self._poll is not None:
                self._poll()  # spawns the pending restart
            return self._rejoined(known, since)

        if not self.node.spin_until(back, self.timeout):
            self.node.get_logger().warning(f"a restarted node did not rejoin within {self.timeout:.0f} s")
        return True
