"""The nodes' /diagnostics as a player keeps them, and what shows another graph's player."""

from __future__ import annotations

from ladle_twin_ros.graph.reports import NodeReports
from ladle_twin_ros.topics import ANGLE_TOPIC, CELLS_TOPIC, CLOCK_TOPIC, HOIST_TOPIC, POUR_TOPIC

FLOW = "ladle_twin/flow_node"
CRANE = "ladle_twin/crane_model_node"
COMPARATOR = "ladle_twin/comparator_node"


def test_a_graph_of_its_own_shows_nothing_foreign() -> None:
    reports = NodeReports()
    reports.add(FLOW, "OK", "running", {f"received.{CELLS_TOPIC}": "10", f"writers.{CELLS_TOPIC}": "1",
                                        "clock_back": "0"}, stamp=5.0, wall=1.0)
    assert reports.foreign({CELLS_TOPIC: 10}) == []
    assert reports.status[FLOW] == "OK: running"
    assert reports.reported_since(FLOW, 5.0) and not reports.reported_since(FLOW, 6.0)


def test_more_samples_heard_than_sent_is_another_player() -> None:
    reports = NodeReports()
    reports.add(FLOW, "OK", "running", {f"received.{ANGLE_TOPIC}": "12"}, stamp=5.0, wall=1.0)
    assert reports.foreign({ANGLE_TOPIC: 10}) == [f"flow_node heard 12 on {ANGLE_TOPIC} (sent 10)"]


def test_a_second_writer_once_matched_stays_foreign() -> None:
    """Sticky: a player that came and went between two reports still shows in the most any
    report said, and a later report of one writer does not hide it."""
    reports = NodeReports()
    reports.add(CRANE, "OK", "running", {f"writers.{CELLS_TOPIC}": "2"}, stamp=5.0, wall=1.0)
    reports.add(CRANE, "OK", "running", {f"writers.{CELLS_TOPIC}": "1"}, stamp=6.0, wall=2.0)
    assert reports.foreign({}) == [f"crane_model_node matched 2 writers on {CELLS_TOPIC}"]


def test_another_graphs_node_of_the_same_name_does_not_hide_the_evidence() -> None:
    reports = NodeReports()
    reports.add(FLOW, "OK", "running", {"clock_back": "3", "rejected.late_command": "4"}, stamp=5.0, wall=1.0)
    reports.add(FLOW, "OK", "running", {"clock_back": "0", "rejected.late_command": "1"}, stamp=5.5, wall=1.5)
    assert reports.foreign({}) == ["the clock of flow_node went back 3 times"]
    assert reports.lateness == {f"{FLOW}:rejected.late_command": 4}


def test_a_second_writer_of_an_output_is_another_graphs_node_unless_one_restarted() -> None:
    reports = NodeReports()
    reports.add(COMPARATOR, "OK", "running", {f"writers.{POUR_TOPIC}": "2"}, stamp=5.0, wall=1.0)
    assert reports.foreign({}) == []  # a restarted flow's old endpoint lingers a while
    assert reports.foreign({}, outputs=True) == [f"comparator_node matched 2 writers on {POUR_TOPIC}"]


def test_a_node_takes_the_first_input_only_once_its_last_report_has_every_reader_matched() -> None:
    """The player's writers matching the node's readers is not enough: the node's own readers
    must have matched the player's writers (a volatile reader loses what came before)."""
    reports = NodeReports()
    assert not reports.inputs_matched(CRANE)  # not heard at all
    reports.add(CRANE, "OK", "running", {f"matched.{CELLS_TOPIC}": "1", f"matched.{HOIST_TOPIC}": "0",
                                         f"matched.{CLOCK_TOPIC}": "1"}, stamp=0.0, wall=1.0)
    assert not reports.inputs_matched(CRANE)
    reports.add(CRANE, "OK", "running", {f"matched.{CELLS_TOPIC}": "1", f"matched.{HOIST_TOPIC}": "1",
                                         f"matched.{CLOCK_TOPIC}": "1"}, stamp=0.0, wall=2.0)
    assert reports.inputs_matched(CRANE)
    assert not reports.inputs_matched(CRANE, since=2.5)  # a restarted node: a report from after it
    reports.add(FLOW, "OK", "running", {}, stamp=0.0, wall=3.0)  # no input readers: nothing to match
    assert reports.inputs_matched(FLOW)
