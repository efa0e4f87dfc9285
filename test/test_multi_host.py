"""The twin's graph split over three "hosts": network namespaces this test creates, each with a
veth into a switch (a Linux bridge in a fourth namespace) on a subnet of its own; nothing leaves
the machine. Fast DDS on UDP only (its shared memory would cross namespaces on one host and
hide the network), discovery by multicast across the switch, or with multicast blocked by
static peers (ROS_STATIC_PEERS). The crane model and the friction node run on host A; the flow
and the comparator on host B; the player (the PLC's stand-in: a bag replayed with --attach) on
host C. The flow and the comparison equal the single-host run's (angle mode; hoist mode is
deterministic too, but its round trips across hosts would make this the slowest test), and the
crane model on A answered every tick across the network."""

from __future__ import annotations

import json
import random
import shutil
import subprocess
import sys
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.bag import bag_topics, read_messages
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
SPEC = ChargeSpec("host_charge", 17, 0.33, 329000.0, (0, 5, 15, 60), (0, 0, 24, 88))
STEP = ("--time-step", "0.005")
HOSTS = ("a", "b", "c")


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


def _why_not() -> str | None:
    """Why this machine cannot run the test (None: it can)."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    probe = f"ltprobe{uuid.uuid4().hex[:6]}"
    made = _ip("netns", "add", probe)
    if made.returncode != 0:
        return f"cannot create network namespaces here ({made.stderr.strip()}): needs root or CAP_SYS_ADMIN"
    _ip("netns", "del", probe)
    return None


@dataclass
class Network:
    discovery: str  # "multicast" or "static peers"
    namespaces: dict[str, str]  # host -> netns name
    addresses: dict[str, str]  # host -> its address on the switch
    veths: dict[str, str]  # host -> its interface

    def run(self, host: str, argv: list[str], env: dict[str, str], out: Path) -> subprocess.Popen[bytes]:
        with out.open("wb") as log:
            return subprocess.Popen(["ip", "netns", "exec", self.namespaces[host], "env",
                                     *(f"{k}={v}" for k, v in env.items()), *argv],
                                    stdout=log, stderr=subprocess.STDOUT)

    def bytes_sent(self, host: str) -> int:
        """Bytes the host sent on its interface so far (the kernel's counter)."""
        stats = json.loads(_ip("-n", self.namespaces[host], "-s", "-j", "link", "show", self.veths[host]).stdout)
        return int(stats[0]["stats64"]["tx"]["bytes"])

    def multicast_reaches(self, source: str, target: str) -> bool:
        """Does a UDP multicast datagram from ``source`` reach ``target`` (within 2 s)?"""
        group, port = "239.255.77.77", 17777
        listen = subprocess.Popen(
            ["ip", "netns", "exec", self.namespaces[target], sys.executable, "-c", MULTICAST_LISTENER,
             group, str(port), self.addresses[target]], stdout=subprocess.PIPE, text=True)
        assert listen.stdout is not None and listen.stdout.readline().strip() == "listening"
        subprocess.run(["ip", "netns", "exec", self.namespaces[source], sys.executable, "-c", MULTICAST_SENDER,
                        group, str(port), self.addresses[source]], check=True, timeout=30)
        return listen.communicate(timeout=30)[0].strip() == "heard"


MULTICAST_LISTENER = """
import socket, struct, sys
group, port, address = sys.argv[1], int(sys.argv[2]), sys.argv[3]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind((group, port))
s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + socket.inet_aton(address))
s.settimeout(2.0)
print("listening", flush=True)
try:
    s.recv(100)
    print("heard")
except TimeoutError:
    print("nothing")
"""
MULTICAST_SENDER = """
import socket, sys, time
group, port, address = sys.argv[1], int(sys.argv[2]), sys.argv[3]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(address))
for _ in range(10):
    s.sendto(b"probe", (group, port))
    time.sleep(0.05)
"""


def _make(check: bool, *args: str) -> None:
    done = _ip(*args)
    assert not check or done.returncode == 0, f"ip {' '.join(args)}: {done.stderr}"


@pytest.fixture(params=["multicast", "static peers"])
def network(request: pytest.FixtureRequest) -> Iterator[Network]:
    """Three hosts on a switch; "static peers": the switch forwards no multicast (as plant networks
    that block it), so discovery has to go by unicast to the peers given."""
    why = _why_not()
    if why:
        pytest.skip(why)
    tag = uuid.uuid4().hex[:5]
    subnet = f"10.{random.randint(128, 250)}.{random.randint(0, 255)}"
    switch = f"lt{tag}sw"
    net = Network(request.param, {h: f"lt{tag}{h}" for h in HOSTS},
                  {h: f"{subnet}.{k + 1}" for k, h in enumerate(HOSTS)}, {h: f"lt{tag}{h}" for h in HOSTS})
    made = [switch, *net.namespaces.values()]
    try:
        for ns in made:
            _make(True, "netns", "add", ns)
            _make(True, "-n", ns, "link", "set", "lo", "up")
        _make(True, "-n", switch, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
        _make(True, "-n", switch, "link", "set", "br0", "up")
        for host, ns in net.namespaces.items():
            dev, port = net.veths[host], f"lt{tag}{host}p"
            _make(True, "link", "add", dev, "netns", ns, "type", "veth", "peer", "name", port, "netns", switch)
            _make(True, "-n", switch, "link", "set", port, "master", "br0", "up")
            if net.discovery == "static peers":
                _make(True, "-n", switch, "link", "set", port, "type", "bridge_slave", "mcast_flood", "off")
            _make(True, "-n", ns, "addr", "add", f"{net.addresses[host]}/24", "dev", dev)
            _make(True, "-n", ns, "link", "set", dev, "up")
            # DDS discovery sends to 239.255.0.1: a route for it (the switch may drop it)
            _make(True, "-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield net
    finally:
        for ns in made:  # kill what still runs in them, then remove them (their veths go along)
            pids = _ip("netns", "pids", ns).stdout.split()
            for pid in pids:
                subprocess.run(["kill", "-9", pid], check=False, capture_output=True)
            _ip("netns", "del", ns)
        left = [ns for ns in made if ns in _ip("netns", "list").stdout]
        assert not left, f"network namespaces left behind: {left}"


def _dds_env(net: Network, domain: int) -> dict[str, str]:
    """UDP only, discovery on the subnet; with multicast blocked, every host named as a peer."""
    env = {"ROS_DOMAIN_ID": str(domain), "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    if net.discovery == "static peers":
        env["ROS_STATIC_PEERS"] = ";".join(net.addresses.values())
    return env


def _recorded(recorded: Path, topic: str) -> list[Any]:
    (name,) = [t for t in bag_topics(recorded) if t.endswith("/" + topic)]
    return [m.message for m in read_messages(recorded, {name})]


def _poured(recorded: Path) -> tuple[np.ndarray, np.ndarray, float]:
    pours = _recorded(recorded, "twin/pour")
    last = _recorded(recorded, "twin/weight_comparison")[-1]
    t = np.array([p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in pours])
    return t, np.array([p.poured_mass for p in pours]), float(last.mean_error_percent)


def _split_replay(net: Network, bag: Path, tmp_path: Path, env: dict[str, str], name: str) -> Path:
    """crane model + friction on A, flow + comparator on B, the player on C; the recording."""
    ns = f"/mh_{uuid.uuid4().hex[:6]}"
    graph = [*CLI, "run", "--use-sim-time", "--namespace", ns, "--log-dir", str(tmp_path / name)]
    nodes = {"a": "crane_model_node,friction_node", "b": "flow_node,comparator_node"}
    # the run command passes its --time-step to the crane model as the replay would
    runs = [net.run(h, [*graph, "--nodes", n, *STEP], env, tmp_path / f"{name}_{h}.out") for h, n in nodes.items()]
    out = tmp_path / f"{name}_rec"
    try:
        player = net.run("c", [*CLI, "replay", str(bag), "--fast", "--attach",
                               "--namespace", ns, "--bag-namespace", "/", "--record", str(out)], env,
                         tmp_path / f"{name}_player.out")
        player.wait(timeout=300)
        said = (tmp_path / f"{name}_player.out").read_text()
        assert player.returncode == 0, said + "".join(
            (tmp_path / name / f"{n}.log").read_text() for h in nodes for n in nodes[h].split(",")
            if (tmp_path / name / f"{n}.log").exists())
        assert "into the running graph" in said
    finally:
        for proc in runs:
            proc.terminate()
        for proc in runs:
            proc.wait(timeout=30)
    return out


@pytest.fixture(scope="module")
def single_host(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The charge's bag, and its replay on this host alone (the graph's usual way)."""
    folder = tmp_path_factory.mktemp("single")
    bag = write_charge(SPEC, load_plant(), folder)
    single = folder / "single"
    done = subprocess.run([*CLI, "replay", str(bag), "--fast", *STEP, "--record", str(single)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    return bag, single


def test_a_graph_split_over_three_hosts_equals_the_single_host_run(network: Network, single_host: tuple[Path, Path],
                                                                    tmp_path: Path) -> None:
    bag, single = single_host
    discovery = network.discovery
    # the network is what it claims: multicast crosses the switch, or it does not
    assert network.multicast_reaches("a", "b") == (network.discovery == "multicast")
    before = {h: network.bytes_sent(h) for h in HOSTS}
    split = _split_replay(network, bag, tmp_path, _dds_env(network, random.randint(1, 100)),
                          discovery.replace(" ", "_"))
    sent = {h: network.bytes_sent(h) - before[h] for h in HOSTS}
    t1, poured1, error1 = _poured(single)
    t2, poured2, error2 = _poured(split)
    m0 = float(poured1.max())
    worst = float(np.max(np.abs(np.interp(t1, t2, poured2) - poured1)))
    print(f"{discovery}: bytes sent over the veths {sent}; poured mass off the single-host run by at most "
          f"{worst:.3f} kg ({100 * worst / m0:.5f} % of the charge); mean error {error2:.4f} % "
          f"(single host {error1:.4f} %)")
    # the joint states went A -> B, the inputs C -> A and B, the outputs back to C (measured: 0.6-0.9 MB
    # each host for this 60 s charge)
    assert all(n > 200_000 for n in sent.values()), sent
    assert t2.size == t1.size and worst <= 1e-6 * m0
    assert error2 == pytest.approx(error1, abs=1e-6)
    # the crane model on host A stepped to every tick of the player on host C
    joints1, joints2 = (_recorded(r, "twin/joint_states") for r in (single, split))
    assert len(joints2) == len(joints1) > 500
