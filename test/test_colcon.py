"""The `colcon build` path of a real Jazzy install, exercised with colcon from PyPI and the
venv's ROS 2 Jazzy wheels standing in for /opt/ros/jazzy."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from helpers.hmi_client import connect_trusted
from helpers.ports import free_port
from helpers.vendor import NO_VENDOR

from ladle_twin_ros.opcua.certs import make_trial_certificates
from ladle_twin_ros.resources import config_path

ROOT = Path(__file__).resolve().parents[1]
NODES = ("crane_model_node", "friction_node", "flow_node", "comparator_node")


def venv_ros() -> dict[str, str]:
    """The environment with the venv's ROS 2 Jazzy wheels standing in for /opt/ros/jazzy (what
    `source /opt/ros/jazzy/setup.sh` sets), in the test process's own ROS domain (conftest)."""
    return {**os.environ, "AMENT_PREFIX_PATH": sys.prefix, "CMAKE_PREFIX_PATH": sys.prefix}
CHECK = """
import ladle_twin_msgs, rclpy
from ament_index_python.packages import get_package_share_directory
from ladle_twin_msgs.msg import PourState
rclpy.init()
node = rclpy.create_node("colcon_check")
node.create_publisher(PourState, "colcon_check/pour", 10).publish(PourState())
print("msgs:", ladle_twin_msgs.__file__)
print("share:", get_package_share_directory("ladle_twin_ros"))
"""


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The repository's files (as git knows them) in a workspace's src/, built by colcon."""
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "ladle_twin_ros"
    src.parent.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True)
    files = [f for f in archive.stdout.decode().split("\0") if f]
    for rel in files:
        dest = src / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes((ROOT / rel).read_bytes())
    colcon = Path(sys.executable).parent / "colcon"
    build = subprocess.run(
        [str(colcon), "build", "--base-paths", "src/ladle_twin_ros", "src/ladle_twin_ros/msg_defs",
         "--cmake-args", "-DLADLE_TWIN_FIX_WHEEL_INCLUDES=ON", "-DBUILD_TESTING=OFF",
         f"-DPython3_EXECUTABLE={sys.executable}"],
        cwd=ws, env=venv_ros(), capture_output=True, text=True, timeout=600, check=False)
    assert build.returncode == 0, build.stdout + build.stderr
    assert "2 packages finished" in build.stdout
    return ws


def test_colcon_builds_both_packages_and_the_install_works(workspace: Path) -> None:
    install = workspace / "install"
    for name in ("crane_model_node", "friction_node", "flow_node", "comparator_node", "ladle-twin"):
        assert (install / "ladle_twin_ros" / "lib" / "ladle_twin_ros" / name).is_file(), name
    share = install / "ladle_twin_ros" / "share" / "ladle_twin_ros"
    for rel in ("config/twin.yaml", "config/reference_plant.yaml", "launch/twin.launch.py",
                "urdf/ladle_crane.urdf", "bags/charge_1/metadata.yaml", "package.xml"):
        assert (share / rel).is_file(), rel
    script = f'. "{install}/setup.sh" && "{sys.executable}" -c \'{CHECK}\''
    run = subprocess.run(["sh", "-c", script], cwd=workspace, env=venv_ros(), capture_output=True, text=True,
                         timeout=120, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"msgs: {install}" in run.stdout  # the colcon-built messages, not the venv's
    assert f"share: {share}" in run.stdout


def _sourced(workspace: Path) -> dict[str, str]:
    """The environment after `. install/setup.sh`, as a user's shell has it."""
    dump = subprocess.run(["sh", "-c", f'. "{workspace}/install/setup.sh" && env -0'], env=venv_ros(),
                          capture_output=True, check=True, timeout=60)
    return dict(item.split("=", 1) for item in dump.stdout.decode().split("\0") if "=" in item)


class Launched:
    """The launch file run by the real launch system (helpers/launch_twin.py: `ros2 launch`
    without ros2cli), its output followed line by line."""

    def __init__(self, env: dict[str, str], args: list[str], log: Path) -> None:
        self.lines: list[str] = []
        self.log = log
        # a session of its own: a launch that does not stop is killed with every process it started
        self.proc = subprocess.Popen([sys.executable, str(ROOT / "test" / "helpers" / "launch_twin.py"), *args],
                                     env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    def started(self) -> dict[str, list[int]]:
        """Each node process launch started, its pids in order (a respawn adds one)."""
        out: dict[str, list[int]] = {}
        for line in list(self.lines):
            found = re.match(r"\[INFO\] \[(\w+)-\d+\]: process started with pid \[(\d+)\]", line)
            if found:
                out.setdefault(found.group(1), []).append(int(found.group(2)))
        return out

    def wait_for(self, what: str, ready: Callable[[], bool], timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not ready():
            assert self.proc.poll() is None, f"launch ended ({self.proc.returncode}) waiting for {what}:\n" + \
                "".join(self.lines)
            assert time.monotonic() < deadline, f"no {what} within {timeout:g} s:\n" + "".join(self.lines)
            time.sleep(0.1)

    def stop(self) -> None:
        """SIGINT, as Ctrl-C stops `ros2 launch`; every process it started ends."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)  # no node left to answer the next test
            raise
        finally:
            self.log.write_text("".join(self.lines), encoding="utf-8")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


class Graph:
    """The test's own node: who is in the graph, and the nodes' parameters read back over ROS."""

    def __init__(self) -> None:
        import rclpy

        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node(f"launch_check_{uuid.uuid4().hex[:6]}")

    def nodes(self) -> set[str]:
        return {(ns.rstrip("/") + "/" + name) for name, ns in self.node.get_node_names_and_namespaces()}

    def parameter(self, node: str, name: str, timeout: float = 30.0) -> object:
        """The node's parameter, None when it does not answer within ``timeout`` s."""
        from rcl_interfaces.srv import GetParameters

        client = self.node.create_client(GetParameters, f"{node}/get_parameters")
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return None
            future = client.call_async(GetParameters.Request(names=[name]))
            self.rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
            result = future.result()
            if result is None:
                return None
            value = result.values[0]
            return {1: value.bool_value, 2: value.integer_value, 3: value.double_value,
                    4: value.string_value}.get(value.type)
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.shutdown()


@pytest.fixture
def launch_env(workspace: Path) -> dict[str, str]:
    pytest.importorskip("launch_ros.actions", reason="the launch system is not in this venv: " + NO_VENDOR)
    return _sourced(workspace)


def test_the_launch_file_starts_a_twin_that_replays_as_offline_respawns_and_stops(
        workspace: Path, launch_env: dict[str, str], tmp_path: Path) -> None:
    """Default arguments (use_sim_time for the replay): the four nodes run with config/twin.yaml,
    `ladle-twin replay --attach` of the installed package's sample bag gives the offline result,
    a killed node is respawned, and SIGINT stops every process with no orphan."""
    launched = Launched(launch_env, ["use_sim_time:=true"], tmp_path / "launch.log")
    graph = Graph()
    twin = {"/" + n for n in NODES}
    try:
        launched.wait_for("the four nodes in the graph", lambda: twin <= graph.nodes())
        assert graph.parameter("/flow_node", "mode") == "angle"
        assert graph.parameter("/crane_model_node", "use_sim_time") is True
        bag = workspace / "install" / "ladle_twin_ros" / "share" / "ladle_twin_ros" / "bags" / "charge_1"
        cli = workspace / "install" / "ladle_twin_ros" / "lib" / "ladle_twin_ros" / "ladle-twin"
        attached = subprocess.run([str(cli), "replay", str(bag), "--attach", "--fast", "--json", "--progress",
                                   "off"], env=launch_env, capture_output=True, text=True, timeout=300, check=False)
        assert attached.returncode == 0, attached.stderr
        offline = subprocess.run([str(cli), "replay", str(bag), "--offline", "--json"], env=launch_env,
                                 capture_output=True, text=True, timeout=120, check=False)
        assert offline.returncode == 0, offline.stderr
        (live,) = json.loads(attached.stdout)["charges"]
        (alone,) = json.loads(offline.stdout)["charges"]
        assert live["error_percent"] == pytest.approx(alone["error_percent"], abs=1e-3)
        assert live["poured_hm_kg"] == pytest.approx(alone["poured_hm_kg"], rel=1e-6)
        # a node killed is started again by launch (respawn)
        (first,) = launched.started()["flow_node"]
        os.kill(first, signal.SIGKILL)
        launched.wait_for("flow_node respawned", lambda: len(launched.started().get("flow_node", [])) == 2)
        # the new process answers (a call may first reach the dead one's service, still in the graph)
        launched.wait_for("the respawned flow_node to answer",
                          lambda: graph.parameter("/flow_node", "mode", timeout=2.0) == "angle")
    finally:
        graph.close()
        launched.stop()
    assert launched.proc.returncode == 0, "".join(launched.lines)
    pids = [pid for started in launched.started().values() for pid in started]
    assert len(pids) == 5 and not [pid for pid in pids if _alive(pid)]


def test_the_launch_files_arguments_reach_the_nodes(launch_env: dict[str, str], tmp_path: Path) -> None:
    """mode:=hoist, namespace:=/crane2, twin_nodes:=crane_model_node,friction_node and
    estimate_c:=true: those nodes (and only those) in /crane2, following the flow's mode."""
    ns = f"/crane2_{uuid.uuid4().hex[:6]}"
    launched = Launched(launch_env, ["mode:=hoist", f"namespace:={ns}", "estimate_c:=true",
                                     "twin_nodes:=crane_model_node,friction_node"], tmp_path / "launch.log")
    graph = Graph()
    wanted = {f"{ns}/crane_model_node", f"{ns}/friction_node", f"{ns}/estimator_node"}
    try:
        launched.wait_for("the three nodes in the graph", lambda: wanted <= graph.nodes())
        assert graph.parameter(f"{ns}/crane_model_node", "mode") == "hoist"
        assert graph.parameter(f"{ns}/friction_node", "mode") == "hoist"
        assert set(launched.started()) == {"crane_model_node", "friction_node", "estimator_node"}
        assert not {f"{ns}/flow_node", f"{ns}/comparator_node"} & graph.nodes()
    finally:
        graph.close()
        launched.stop()
    assert launched.proc.returncode == 0, "".join(launched.lines)


def test_the_launch_files_hmi_config_starts_the_hmi_server(launch_env: dict[str, str], tmp_path: Path) -> None:
    """hmi_config:=FILE starts hmi_server_node with it: a trusted OPC UA client reads the crane's
    variables from the endpoint the file names."""
    certs = make_trial_certificates(tmp_path / "certs")
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/ladle_twin/hmi"
    tree = yaml.safe_load(config_path("hmi_reference.yaml").read_text())
    tree.update(endpoint=endpoint, crane="Crane1")
    tree["security"].update(certificate=str(certs.server_certificate), private_key=str(certs.server_private_key),
                            trusted_clients=str(certs.trusted_clients))
    config = tmp_path / "hmi.yaml"
    config.write_text(yaml.safe_dump(tree))
    ns = f"/hmi_{uuid.uuid4().hex[:6]}"
    launched = Launched(launch_env, [f"hmi_config:={config}", f"namespace:={ns}", "twin_nodes:=flow_node"],
                        tmp_path / "launch.log")
    graph = Graph()

    async def crane_count() -> object:
        client = await connect_trusted(endpoint, certs, time.time() + 60.0)
        async with client:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            return await client.get_node(f"ns={idx};s=Crane1.ChargeCount").read_value()

    try:
        launched.wait_for("hmi_server_node in the graph", lambda: f"{ns}/hmi_server_node" in graph.nodes())
        assert graph.parameter(f"{ns}/hmi_server_node", "hmi_config") == str(config)
        assert asyncio.run(crane_count()) == 0
        assert set(launched.started()) == {"flow_node", "hmi_server_node"}
    finally:
        graph.close()
        launched.stop()
    assert launched.proc.returncode == 0, "".join(launched.lines)
