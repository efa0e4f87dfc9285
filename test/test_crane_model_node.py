"""The crane model node fed one sample at a time, in orders the DDS graph can deliver them: the
streams are separate topics, so a load cell sample and a command of about the same stamp reach the
node either way round."""

from __future__ import annotations

import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from ladle_twin_msgs.msg import HoistCommand, LoadCells
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import STREAM_QOS, TWIN_QOS, to_stamp
from ladle_twin_ros.topics import CELLS_TOPIC, HOIST_TOPIC, JOINT_STATES_TOPIC, MATCHED_KEY

PLANT = load_plant()
HOOKS = PLANT.crane.main_hook_mass, PLANT.crane.aux_hook_mass
LADLE = PLANT.ladle.empty_mass + 300e3
FULL = HOOKS[0] + LADLE, HOOKS[1]  # upright: the aux hook carries none of it (Eq. 8 at 0 deg)


# s of wall time the node waits for late load cells (default 1): long here, so that the order
# each test sends is what the node sees however slow the machine is, and a wait for cells (which
# the tests say must not happen) stands out from the pace of the machine
CELLS_WAIT = 5.0


class CraneFeed:
    """A crane_model_node under sim time, and the test's publishers of its inputs: each sample is
    sent once the node reported the one before (its ``received.*`` counts on /diagnostics)."""

    def __init__(self) -> None:
        ns = f"/crane_{uuid.uuid4().hex[:8]}"
        self.proc = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.crane_model_node", "--ros-args",
                                      "-p", "use_sim_time:=true", "-p", "diagnostics_period:=0.2",
                                      "-p", f"cells_wait:={CELLS_WAIT}",
                                      "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"])
        rclpy.init()
        self.node = rclpy.create_node("crane_feed_test", namespace=ns)
        self.clock_pub = self.node.create_publisher(Clock, "clock", 10)
        self.cells_pub = self.node.create_publisher(LoadCells, CELLS_TOPIC, STREAM_QOS)
        self.cmd_pub = self.node.create_publisher(HoistCommand, HOIST_TOPIC, STREAM_QOS)
        self.report: dict[str, str] = {}
        self.joints: list[tuple[float, list[float]]] = []  # stamp, positions
        self.node.create_subscription(DiagnosticArray, "diagnostics", self._on_diag, 10)
        self.node.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joints, TWIN_QOS)
        self.cells_sent = self.commands_sent = 0
        # the node's readers matched these writers too, by its own report: a writer can match a
        # reader before the reader matches it, and a first tick sent then is lost (the model
        # would start at the next one)
        readers = [f"{MATCHED_KEY}{ns}/{topic}" for topic in ("clock", CELLS_TOPIC, HOIST_TOPIC)]
        self.spin_until(lambda: all(p.get_subscription_count() for p in (self.clock_pub, self.cells_pub, self.cmd_pub))
                        and all(self.report.get(key, "0") != "0" for key in readers), 60, "the crane model node")

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.report = {kv.key: kv.value for kv in msg.status[0].values}

    def _on_joints(self, msg: JointState) -> None:
        self.joints.append((stamp_seconds(msg.header.stamp), list(msg.position)))

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown()
        self.proc.terminate()
        self.proc.wait(timeout=10)

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < end, f"no {what} within {timeout} s; last report {self.report}"
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def clock(self, t: float) -> None:
        msg = Clock()
        to_stamp(t, msg.clock)
        self.clock_pub.publish(msg)

    def cells(self, t: float, kg: tuple[float, float]) -> None:
        msg = LoadCells(main_hoist_kg=kg[0], aux_hoist_kg=kg[1])
        to_stamp(t, msg.header.stamp)
        self.cells_pub.publish(msg)
        self.cells_sent += 1
        self.spin_until(lambda: self.report.get(f"received.{CELLS_TOPIC}") == str(self.cells_sent), 10,
                        f"load cell sample {self.cells_sent}")

    def command(self, t: float, main_hoist_rpm: float = 0.0) -> None:
        msg = HoistCommand(main_hoist_rpm=main_hoist_rpm)
        to_stamp(t, msg.header.stamp)
        self.cmd_pub.publish(msg)
        self.commands_sent += 1
        self.spin_until(lambda: self.report.get(f"received.{HOIST_TOPIC}") == str(self.commands_sent), 10,
                        f"command {self.commands_sent}")

    def joints_until(self, t: float) -> None:
        self.spin_until(lambda: bool(self.joints) and self.joints[-1][0] >= t, 10, f"joint states to {t} s")


@pytest.fixture
def feed() -> Iterator[CraneFeed]:
    crane = CraneFeed()
    try:
        yield crane
    finally:
        crane.close()


def test_a_new_ladle_hooked_ahead_of_the_clock_leaves_earlier_commands_on_time(feed: CraneFeed) -> None:
    """The hook's sample comes before a command stamped 0.1 s earlier: the fresh crane is built
    when the model steps to the hook, so the command still acts at its stamp (not "late")."""
    feed.clock(10.0)
    feed.cells(10.0, HOOKS)  # empty hooks
    feed.command(10.0)
    feed.clock(12.0)
    feed.joints_until(11.7)
    feed.cells(12.0, FULL)  # a ladle, 0.2 s ahead of the model
    feed.command(11.9)
    feed.clock(13.0)
    feed.joints_until(12.7)
    assert "rejected.late_command" not in feed.report, feed.report
    assert [t for t, _ in feed.joints] == sorted(t for t, _ in feed.joints)


def test_a_command_past_the_hook_that_comes_first_does_not_take_the_old_crane_past_it(feed: CraneFeed) -> None:
    """A command stamped after the next ladle's hook arrives before the hook's load cells: the
    model waits for them (a command more than 0.9 of the cells' period past the newest), so the
    old crane (its main hoist running) stops at the hook and the new ladle's crane starts there,
    as built. Stepped past the hook at once, the old crane's joints would stand for the new
    ladle's until the cells came."""
    feed.clock(10.0)
    feed.cells(10.0, HOOKS)
    feed.command(10.0, main_hoist_rpm=100.0)  # the old crane runs its main hoist
    for t in (11.9, 12.0, 12.1, 12.2):  # the PLC's cycle: a load cell sample every 0.1 s
        feed.cells(t, HOOKS)
    feed.clock(12.0)
    feed.joints_until(11.7)
    feed.command(12.5)  # stamped after the next hook, here first
    feed.cells(12.3, FULL)  # the new ladle, hooked at 12.3 s
    feed.cells(13.0, FULL)
    feed.clock(13.0)
    feed.joints_until(12.7)
    stamps = [t for t, _ in feed.joints]
    assert stamps == sorted(stamps)
    as_built = feed.joints[0][1]  # one step from the start
    old = [p for t, p in feed.joints if 12.0 < t <= 12.3]
    new = next(p for t, p in feed.joints if t > 12.3)
    hoist = 1  # main_hoist rope, m: 100 rpm moves it about 0.8 m/s
    assert old and abs(old[-1][hoist] - as_built[hoist]) > 1.0, (old[-1], as_built)  # the old crane ran
    assert new[hoist] == pytest.approx(as_built[hoist], abs=0.03), (new, as_built)  # the new one is as built
    assert "rejected.late_command" not in feed.report, feed.report


def test_load_cells_sparser_than_the_commands_hold_none_of_them(feed: CraneFeed) -> None:
    """Load cells once a second, commands at 10 Hz: a new ladle can only show in the next sample,
    a second on, so a command between two samples is applied as it comes, not after CELLS_WAIT
    (a --fast replay would wait that long at every slice)."""
    feed.clock(10.0)
    for t in (10.0, 11.0, 12.0):
        feed.cells(t, FULL)
    feed.clock(12.0)
    feed.joints_until(11.7)
    feed.command(12.5)
    came = time.monotonic()
    feed.joints_until(12.4)
    assert time.monotonic() - came < 0.8 * CELLS_WAIT
