"""Two cranes in one graph, as a melt shop runs them: `ladle-twin run --namespace` per crane, each
fed by its own PLC (a plc-sim per crane, playing different charges), and one `ladle-twin serve`
with one HMI OPC UA server (an object per crane) and one Foxglove server for both. Each crane's
HMI values follow its own charge's offline replay; nothing of one crane reaches the other."""

from __future__ import annotations

import asyncio
import json
import math
import signal
import struct
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import websockets
import yaml
from helpers.foxglove_ws import SUBPROTOCOL, decode
from helpers.hmi_client import connect_trusted
from helpers.ports import free_port
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from ladle_twin_ros.core.plant import Plant, load_plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.charge import ChargeRecord, read_charge
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import STREAM_QOS
from ladle_twin_ros.offline.pipeline import initial_hm_from_cells, replay_angle
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.opcua.certs import make_trial_certificates
from ladle_twin_ros.opcua.hmi_server import HEALTH_NODES, hmi_config_from_dict
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import CELLS_TOPIC, DIAGNOSTICS_TOPIC, MATCHED_KEY, TWIN_NODES, diagnostics_name

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
C = 0.32  # both twins' c; the charges were poured at other c, each its own
RATE = 4.0
# s from the PLCs' start until they play (the bridges, up and retrying every 1 s at most, connect
# meanwhile); they start once the HMI has heard every node of both twins
START_DELAY = 5.0
# different masses, c and timing: a value of one crane on the other's object would show
CHARGES = {"Crane1": ChargeSpec("mc_charge_1", 41, 0.29, 331500.0, (0, 5, 15, 50), (0, 0, 30, 88)),
           "Crane2": ChargeSpec("mc_charge_2", 42, 0.37, 318000.0, (0, 8, 20, 56), (0, 0, 26, 88))}
MESSAGE_DATA = 0x01


class _Recorder:
    """asyncua subscription handler: (SourceTimestamp, value) per (crane, variable)."""

    def __init__(self) -> None:
        self.samples: dict[tuple[str, str], list[tuple[float, Any]]] = {}

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        crane, _, name = str(node.nodeid.Identifier).partition(".")
        stamp = data.monitored_item.Value.SourceTimestamp
        self.samples.setdefault((crane, name), []).append((stamp.timestamp(), val))


async def _foxglove_pours(url: str, namespaces: dict[str, str], deadline: float,
                          subscribed: asyncio.Event) -> dict[str, list[bytes]]:
    """Each crane's twin/pour and /tf from the one Foxglove server, until 5 of each came;
    ``subscribed`` is set once every one of them is subscribed."""
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL])
            break
        except OSError:
            assert time.time() < deadline, "the Foxglove server did not come up"
            await asyncio.sleep(0.3)
    wanted = [f"{ns}/{topic}" for ns in namespaces.values() for topic in ("twin/pour", "tf")]
    got: dict[str, list[bytes]] = {t: [] for t in wanted}
    by_id: dict[int, str] = {}
    async with ws:
        while not all(len(v) >= 5 for v in got.values()):
            try:  # at the deadline, say which channels starved
                frame = await asyncio.wait_for(ws.recv(), max(deadline - time.time(), 0.0))
            except TimeoutError:
                pytest.fail(f"Foxglove messages by channel at the deadline: { {t: len(v) for t, v in got.items()} }")
            if isinstance(frame, str):
                op = json.loads(frame)
                if op.get("op") == "advertise":
                    channels = {c["topic"]: c["id"] for c in op["channels"] if c["topic"] in wanted}
                    new = {len(by_id) + k: t for k, t in enumerate(sorted(channels)) if t not in by_id.values()}
                    by_id.update(new)
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": k, "channelId": channels[t]} for k, t in new.items()]}))
                    if set(by_id.values()) == set(wanted):
                        subscribed.set()
            elif frame[0] == MESSAGE_DATA:
                subscription, _ = struct.unpack_from("<IQ", frame, 1)
                got[by_id[subscription]].append(bytes(frame[13:]))
    return got


class _CellsListener:
    """The load cells each crane's bridge published, as the twin's nodes get them (a reader of the
    same topic, reliable, in the test process): what the twin weighed, whatever the OPC UA hops
    lost on a loaded machine. And each twin node's input readers, as its /diagnostics tells."""

    def __init__(self, namespaces: dict[str, str]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from ladle_twin_msgs.msg import LoadCells

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("cells_listener", context=self.context)
        self.cells: dict[str, list[tuple[float, float, float]]] = {crane: [] for crane in namespaces}
        self.subs = [self.node.create_subscription(LoadCells, f"{ns}/{CELLS_TOPIC}", self._keep(crane), STREAM_QOS)
                     for crane, ns in namespaces.items()]
        # (crane, status name) -> the writers each of its input readers matches, by its last report
        self.readers: dict[tuple[str, str], list[int]] = {}
        self.diagnostics = [self.node.create_subscription(DiagnosticArray, f"{ns}/{DIAGNOSTICS_TOPIC}",
                                                          self._report(crane), 10)
                            for crane, ns in namespaces.items()]
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def matched(self) -> bool:
        """Each crane's bridge is matched: nothing it publishes from now on is missed."""
        return all(sub.get_publisher_count() >= 1 for sub in self.subs)

    def inputs_matched(self) -> bool:
        """Every twin node of each crane has each of its input readers matched to a writer (its
        bridge's): what the bridge publishes from now on reaches the twin whole. The bridge's
        readers can see it before it sees them, so the test's own reader does not tell."""
        return all(min(self.readers.get((crane, diagnostics_name(node)), [0]), default=1) >= 1
                   for crane in self.cells for node in TWIN_NODES)

    def _report(self, crane: str) -> Any:
        def callback(msg: Any) -> None:
            for status in msg.status:
                self.readers[crane, status.name] = [int(v.value) for v in status.values
                                                    if v.key.startswith(MATCHED_KEY)]
        return callback

    def _keep(self, crane: str) -> Any:
        def callback(msg: Any) -> None:
            self.cells[crane].append((stamp_seconds(msg.header.stamp), msg.main_hoist_kg, msg.aux_hoist_kg))
        return callback

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def weighed(self, crane: str, plant: Plant) -> float:
        """The charge weighed from the samples heard, as offline weighs a bag's."""
        t, main, aux = (np.array(column, dtype=float) for column in zip(*sorted(self.cells[crane]), strict=True))
        none = np.zeros(0)
        return initial_hm_from_cells(ChargeRecord(none, none, t, main, aux, none, np.zeros((0, 4))), plant)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def _stop(*procs: subprocess.Popen[bytes]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    for proc in procs:
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_two_cranes_one_hmi_one_foxglove_each_its_own_charge(tmp_path: Path) -> None:  # noqa: PLR0915 (one scenario, start to end)
    plant = load_plant()
    run_id = uuid.uuid4().hex[:6]
    namespaces = {name: f"/mc{run_id}_{name.lower()}" for name in CHARGES}
    certs = make_trial_certificates(tmp_path / "certs")
    hmi_endpoint = f"opc.tcp://127.0.0.1:{free_port()}/ladle_twin/hmi"
    hmi_tree = yaml.safe_load(config_path("hmi_reference.yaml").read_text())
    del hmi_tree["crane"]
    hmi_tree.update(endpoint=hmi_endpoint, cranes=[{"name": n, "namespace": ns} for n, ns in namespaces.items()])
    hmi_tree["security"].update(certificate=str(certs.server_certificate), private_key=str(certs.server_private_key),
                                trusted_clients=str(certs.trusted_clients))
    (tmp_path / "hmi.yaml").write_text(yaml.safe_dump(hmi_tree))
    fox_port = free_port()
    procs: list[subprocess.Popen[bytes]] = []
    offline = {}
    bag_cells: dict[str, int] = {}
    plc_sims = []
    for name, spec in CHARGES.items():
        bag = write_charge(spec, plant, tmp_path / name)
        record = read_charge(bag)
        bag_cells[name] = record.cells_time.size
        offline[name] = replay_angle(record, plant, C)
        plc = yaml.safe_load(config_path("plc_reference.yaml").read_text())
        plc.update(endpoint=f"opc.tcp://127.0.0.1:{free_port()}/ladle_twin/plc", reconnect_min_s=0.2,
                   reconnect_max_s=1.0)
        plc_file = tmp_path / f"{name}_plc.yaml"
        plc_file.write_text(yaml.safe_dump(plc))
        plc_sims.append([*CLI, "plc-sim", str(bag), "--plc-config", str(plc_file), "--rate", str(RATE)])
        # angle mode: the crane's 5 ms step changes none of the masses compared
        procs.append(subprocess.Popen([*CLI, "run", "--plc-config", str(plc_file), "--c", str(C), "--namespace",
                                       namespaces[name], "--log-dir", str(tmp_path / f"{name}_logs"),
                                       "--time-step", "0.005"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    serve_out = (tmp_path / "serve.out").open("wb")
    serve = subprocess.Popen([*CLI, "serve", "--hmi-config", str(tmp_path / "hmi.yaml"), "--foxglove", str(fox_port),
                              "--log-dir", str(tmp_path / "serve_logs")], stdout=serve_out, stderr=subprocess.STDOUT)
    procs.append(serve)
    recorder = _Recorder()
    listener = _CellsListener(namespaces)
    names = ("PouredMass", "InitialMass", "ChargeId")
    final: dict[str, dict[str, float]] = {}
    end = max(spec.knots_s[-1] for spec in CHARGES.values())

    epoch = math.nan  # Unix time the last PLC starts playing
    epochs: dict[str, float] = {}  # each crane's PLC's
    async def watch() -> dict[str, list[bytes]]:
        nonlocal epoch
        client = await connect_trusted(hmi_endpoint, certs, time.time() + 90)
        try:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            # Two twins, a server and their nodes start on two cores: the PLCs play once every
            # node has been heard from and every twin node's input readers matched their bridge
            # (a bag played into a graph still starting would be weighed from a later sample
            # than offline: a join mid-charge, flagged, but not what this test is about)
            messages = [client.get_node(f"ns={idx};s={crane}.Health.{n}Message") for crane in CHARGES
                        for n in HEALTH_NODES]
            deadline = time.time() + 90
            # the Foxglove client subscribed to both cranes' channels before the pours (the
            # topics are advertised once the servers see their publishers, before any sample)
            subscribed = asyncio.Event()
            fox = asyncio.create_task(_foxglove_pours(f"ws://127.0.0.1:{fox_port}", namespaces,
                                                      deadline + end / RATE + 30, subscribed))
            while "not heard from yet" in [await m.read_value() for m in messages] or not listener.matched() \
                    or not listener.inputs_matched() or not subscribed.is_set():
                assert time.time() < deadline, "the twins' nodes did not all report"
                assert not fox.done() or fox.exception() is None, fox.exception()
                await asyncio.sleep(0.2)
            # each PLC plays START_DELAY s after its server is up (a PLC started late on a loaded
            # machine would otherwise skip the samples due before it: the twin would never weigh)
            sims = [subprocess.Popen([*cmd, "--start-in", str(START_DELAY)], stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True) for cmd in plc_sims]
            procs.extend(sims)  # type: ignore[arg-type]
            for crane, sim in zip(CHARGES, sims, strict=True):
                assert sim.stdout is not None
                line = sim.stdout.readline()
                assert "bag start at Unix time" in line, line
                epochs[crane] = float(line.split("bag start at Unix time ")[1].split()[0])
            epoch = max(epochs.values())
            sub = await client.create_subscription(50, recorder)
            await sub.subscribe_data_change([client.get_node(f"ns={idx};s={crane}.{n}")
                                             for crane in CHARGES for n in names])
            try:
                pours = await fox
            except BaseException as exc:  # whether the twins poured at all, as the HMI saw it
                seen = {k: (len(v), max((x for _, x in v if math.isfinite(x)), default=None))
                        for k, v in recorder.samples.items()}
                raise AssertionError(f"{exc}; the HMI's (samples, largest value) then: {seen}") from exc
            for crane, spec in CHARGES.items():
                deadline = epoch + end / RATE + 30
                # the crane's mean error and poured mass once each shows the pour's end (the flow
                # and the comparator publish apart: on a loaded machine one trails the other)
                at_end = {}
                for name in ("PouredMass", "MeanWeightError"):
                    node = client.get_node(f"ns={idx};s={crane}.{name}")
                    while True:
                        value = await node.read_data_value()
                        if value.SourceTimestamp and \
                                value.SourceTimestamp.timestamp() - epochs[crane] >= spec.knots_s[-1] - 1:
                            at_end[name] = value
                            break
                        assert time.time() < deadline, f"{crane}: {name} never showed the pour's end ({value})"
                        await asyncio.sleep(0.2)
                # and the subscription has notified the poured mass shown then (a loaded machine
                # delays notifications behind reads; a value written again unchanged is not notified)
                shown = await client.get_node(f"ns={idx};s={crane}.PouredMass").read_value()
                while shown not in [v for _, v in recorder.samples.get((crane, "PouredMass"), [])]:
                    assert time.time() < deadline, f"{crane}: PouredMass {shown} never notified"
                    await asyncio.sleep(0.1)
                mean_error = at_end["MeanWeightError"].Value
                assert mean_error is not None
                final[crane] = {"mean_error": float(mean_error.Value)}
            return pours
        finally:
            await client.disconnect()
    try:
        pours = asyncio.run(watch())
    finally:
        _stop(*procs)
        listener.close()
    serve_out.close()
    assert serve.returncode == 0, (tmp_path / "serve.out").read_text()

    for crane in CHARGES:
        mine = offline[crane]
        m0 = mine.initial_hm_mass
        # the HMI's object of this crane: its own charge, weighed, poured and compared as offline.
        # Weighed exactly as offline weighs the load cells the twin got; those are the bag's
        # unless the OPC UA hops lost some on a loaded machine (then a few 0.1 % off: printed)
        initial = [v for _, v in recorder.samples[crane, "InitialMass"] if math.isfinite(v)]
        heard = listener.weighed(crane, plant)
        assert initial and all(v == pytest.approx(heard, rel=1e-6) for v in initial), (crane, set(initial), heard)
        print(f"{crane}: {len(listener.cells[crane])} load cell samples heard of the bag's "
              f"{bag_cells[crane]}")
        assert heard == pytest.approx(m0, rel=0.005), (heard, m0)
        poured = [(t - epochs[crane], v) for t, v in recorder.samples[crane, "PouredMass"] if math.isfinite(v)]
        worst = max(abs(v - float(np.interp(t, mine.curve.time, mine.curve.poured_mass))) for t, v in poured)
        print(f"{crane}: weighed {100 * max(abs(v / m0 - 1.0) for v in initial):.3f} % off offline; "
              f"{len(poured)} PouredMass samples, worst {worst / 1e3:.2f} t = {100 * worst / m0:.2f} % "
              f"of its charge; MeanWeightError {final[crane]['mean_error']:.2f} % (its offline "
              f"{mine.error.error_percent:.2f} %)")
        # to the charge's end (its last tonnes still draining at 88 deg when the bag ends)
        assert max(v for _, v in poured) > 0.95 * float(mine.curve.poured_mass[-1]) and worst <= 0.01 * m0
        assert abs(final[crane]["mean_error"] - mine.error.error_percent) < 1.0
        assert {v for _, v in recorder.samples[crane, "ChargeId"]} <= {0, 1}
        # Foxglove: this crane's pour states (its weighed mass) and its own TF frames
        ns = namespaces[crane]
        states = [decode(p, "ladle_twin_msgs/msg/PourState") for p in pours[f"{ns}/twin/pour"]]
        assert all(s.initial_mass == pytest.approx(heard, rel=1e-6) for s in states if s.initial_mass > 0)
        frames = {t.child_frame_id for p in pours[f"{ns}/tf"]
                  for t in decode(p, "tf2_msgs/msg/TFMessage").transforms}
        assert frames and all(f.startswith(ns.strip("/") + "/") for f in frames), frames
    # the two charges really differ: had one crane's values reached the other, they would show
    a, b = (offline[c].initial_hm_mass for c in CHARGES)
    assert abs(a - b) > 0.02 * a


def test_the_hmi_config_names_each_crane_once(tmp_path: Path) -> None:
    base = {"endpoint": "opc.tcp://127.0.0.1:4850/hmi", "alarms": {"max_pour_rate": 5000.0,
                                                                   "max_weight_error_percent": 5.0},
            "security": {"policies": ["None"], "allow_anonymous": True}}
    config = hmi_config_from_dict({**base, "cranes": [{"name": "Crane1", "namespace": "crane1"},
                                                      {"name": "Crane2", "namespace": "/crane2/"}]})
    assert [(c.name, c.namespace) for c in config.cranes] == [("Crane1", "/crane1"), ("Crane2", "/crane2")]
    assert [(c.name, c.namespace) for c in hmi_config_from_dict({**base, "crane": "Crane1"}).cranes] == \
        [("Crane1", "")]
    bad: dict[str, tuple[dict[str, Any], str]] = {
        "both": ({"crane": "A", "cranes": [{"name": "B", "namespace": "/b"}]}, "not both"),
        "same name": ({"cranes": [{"name": "A", "namespace": "/a"}, {"name": "A", "namespace": "/b"}]},
                      "distinct names; A"),
        "same namespace": ({"cranes": [{"name": "A", "namespace": "/a"}, {"name": "B", "namespace": "a"}]},
                           "distinct namespaces; /a"),
        "bad namespace": ({"cranes": [{"name": "A", "namespace": "/9a"}]}, "cranes[0].namespace"),
        "no namespace": ({"cranes": [{"name": "A"}]}, "mapping of name and namespace"),
        "empty": ({"cranes": []}, "must be a list"),
        "bad name": ({"cranes": [{"name": "A.B", "namespace": "/a"}]}, "cranes[0].name must be a plain name"),
    }
    for case, (tree, message) in bad.items():
        with pytest.raises(InputError, match=message.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
            hmi_config_from_dict({**base, **tree})
        print(case, "refused")
