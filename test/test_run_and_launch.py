"""`ladle-twin run` starts the four nodes, they report on /diagnostics, SIGTERM stops them all;
the launch file for real Jazzy installs starts the same executables."""

from __future__ import annotations

import ast
import itertools
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import JointState

from ladle_twin_ros.graph.launcher import MAX_RESTARTS, NODES, Launcher
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import TWIN_QOS
from ladle_twin_ros.resources import config_path

TWIN_OUTPUTS = ("twin/joint_states", "twin/friction", "twin/pour", "twin/weight_comparison")

ROOT = Path(__file__).resolve().parents[1]


def test_run_reports_health_and_stops_on_sigterm() -> None:
    ns = f"/run_{uuid.uuid4().hex[:8]}"
    proc = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.cli", "run", "--namespace", ns],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    node = rclpy.create_node("run_test_listener")
    seen: dict[str, int] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            seen[status.name] = status.level[0]

    node.create_subscription(DiagnosticArray, f"{ns}/diagnostics", on_diag, 50)
    durability: dict[str, set[DurabilityPolicy]] = {}
    late: list[JointState] = []
    early: list[JointState] = []
    node.create_subscription(JointState, f"{ns}/twin/joint_states", early.append, 50)
    try:
        deadline = time.monotonic() + 90
        while len(seen) < 4 and time.monotonic() < deadline and proc.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
        # The twin's outputs are transient-local: a reader that joins late first gets what the
        # writer kept. The crane publishes on its wall-clock timer from its first tick, which on a
        # loaded machine can be just before its first diagnostics: join once it has published for 1 s.
        def published_for() -> float:
            return stamp_seconds(early[-1].header.stamp) - stamp_seconds(early[0].header.stamp) if early else 0.0

        while published_for() < 1.0 and time.monotonic() < deadline and proc.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
        joined = node.get_clock().now().nanoseconds * 1e-9
        node.create_subscription(JointState, f"{ns}/twin/joint_states", late.append, TWIN_QOS)
        while (len(durability) < len(TWIN_OUTPUTS) or not late) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            for topic in TWIN_OUTPUTS:
                infos = node.get_publishers_info_by_topic(f"{ns}/{topic}")
                if infos:
                    durability[topic] = {i.qos_profile.durability for i in infos}
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    assert set(seen) == {f"ladle_twin/{n}" for n in NODES}, (seen, stderr)
    # no PLC feed yet: the nodes waiting for input say so (STALE or WARN), not OK
    assert seen["ladle_twin/crane_model_node"] == 3
    assert durability == {t: {DurabilityPolicy.TRANSIENT_LOCAL} for t in TWIN_OUTPUTS}, durability
    assert late and stamp_seconds(late[0].header.stamp) < joined - 0.5, "no kept joint states for a late reader"
    assert proc.returncode == 0, stderr
    assert "ladle-twin run: stopped" in stdout
    left = subprocess.run(["pgrep", "-f", f"__ns:={ns}"], capture_output=True, text=True, check=False)
    assert not left.stdout.strip()


def test_nodes_stop_when_the_launcher_is_killed() -> None:
    """SIGKILL leaves the launcher no chance to stop its nodes: they must stop on their own, or
    they would answer the next replay in the same domain; so must the server they were forked
    from (its title carries the namespace, as their command lines do)."""
    ns = f"/orphan_{uuid.uuid4().hex[:8]}"
    proc = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.cli", "run", "--namespace", ns],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def running() -> list[str]:
        found = subprocess.run(["pgrep", "-f", f"__ns:={ns}"], capture_output=True, text=True, check=False)
        return found.stdout.split()

    try:
        assert proc.stdout is not None
        assert "started" in proc.stdout.readline()
        deadline = time.monotonic() + 60
        while len(running()) < len(NODES) + 1 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(running()) == len(NODES) + 1  # the nodes and their forkserver
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 30
        while running() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not running(), "node processes outlived their launcher"
    finally:
        for pid in running():
            os.kill(int(pid), signal.SIGKILL)


def test_launch_file_starts_the_console_scripts() -> None:
    tree = ast.parse((ROOT / "launch" / "twin.launch.py").read_text())
    nodes = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                 and any(isinstance(t, ast.Name) and t.id == "NODES" for t in n.targets))
    assert tuple(ast.literal_eval(nodes.value)) == NODES
    optional = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                    and any(isinstance(t, ast.Name) and t.id == "OPTIONAL" for t in n.targets))
    extra = tuple(ast.literal_eval(optional.value))
    assert extra == ("plc_bridge_node", "hmi_server_node", "foxglove_node")
    assert '"estimator_node"' in (ROOT / "launch" / "twin.launch.py").read_text()
    setup = (ROOT / "setup.py").read_text()
    for name in (*NODES, *extra, "estimator_node"):
        assert f'"{name} = ladle_twin_ros.nodes.{name}:main"' in setup
        assert (ROOT / "ladle_twin_ros" / "nodes" / f"{name}.py").exists()


def test_a_node_that_cannot_stay_up_is_given_up_with_back_off(tmp_path: Path) -> None:
    """Restarts wait longer each time in a row; after MAX_RESTARTS the launcher gives up and
    says why (``ladle-twin run`` then exits 1)."""
    launcher = Launcher(config_path("twin.yaml"), nodes=("no_such_node",), backoff_first=0.2)
    spawns: list[float] = []
    original = launcher._spawn

    def spawn(node: Any) -> None:
        spawns.append(time.monotonic())
        original(node)

    launcher._spawn = spawn  # type: ignore[method-assign]
    launcher.start()
    deadline = time.monotonic() + 60.0
    while not launcher.failed and time.monotonic() < deadline:
        launcher.poll()
        time.sleep(0.02)
    launcher.stop()
    assert list(launcher.failed) == ["no_such_node"], launcher.failed
    assert "exited (1) 6 times in a row" in launcher.failed["no_such_node"]
    assert len(spawns) == MAX_RESTARTS + 1 and launcher.restarts == MAX_RESTARTS
    gaps = [b - a for a, b in itertools.pairwise(spawns)]
    # each wait at least the back-off (0.2, 0.4, 0.8, 1.6, 3.2 s), doubling
    assert all(gap >= 0.2 * 2 ** k for k, gap in enumerate(gaps)), gaps


def test_a_killed_forkserver_is_replaced_and_its_node_restarted(tmp_path: Path) -> None:
    """The server the nodes are forked from dies: its node dies with it (SIGTERM), the launcher
    sees that as the node's exit, and restarts the node from a new server."""
    ns = f"/fork_{uuid.uuid4().hex[:8]}"
    launcher = Launcher(config_path("twin.yaml"), namespace=ns, nodes=("friction_node",), backoff_first=0.1,
                        log_dir=tmp_path)
    with launcher:
        node = launcher.nodes["friction_node"]
        assert launcher._server is not None and node.process is not None
        first_server, first_node = launcher._server.pid, node.process.pid
        os.kill(first_server, signal.SIGKILL)
        events: list[str] = []
        deadline = time.monotonic() + 60.0
        while launcher.restarts == 0 and time.monotonic() < deadline:
            events += launcher.poll()
            time.sleep(0.02)
        assert events[:1] == [f"friction_node exited with {-signal.SIGTERM}; restarting in 0.1 s (#1)"], events
        assert launcher._server.pid != first_server and node.process.pid != first_node
        assert node.process.poll() is None
    assert node.process.returncode == 0  # stopped by the launcher, cleanly
