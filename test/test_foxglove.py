"""foxglove_node over the real Foxglove WebSocket protocol on loopback: a plain websocket client
sees the twin's channels advertised with their ROS 2 schemas, subscribes to twin/pour and decodes
the CDR messages it receives; and the shipped layout is what the code makes."""

from __future__ import annotations

import asyncio
import json
import re
import struct
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import websockets
from helpers.foxglove_ws import SUBPROTOCOL, decode, store
from helpers.ports import free_port

from ladle_twin_ros.core.crane_urdf import HM_SURFACE, crane_urdf
from ladle_twin_ros.core.link_poses import moving_transforms, quat_mul, rotate, urdf_joints, world_poses
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.foxglove_view import twin_layout
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import MESSAGE_TYPES, VIEW_TYPES

HELPER = Path(__file__).parent / "helpers" / "pub_pour_state.py"
MESSAGE_DATA = 0x01  # server -> client binary opcode



async def _connect(url: str, deadline: float) -> Any:
    while True:  # the node needs a moment to start listening
        try:
            return await websockets.connect(url, subprotocols=[SUBPROTOCOL])
        except OSError:
            assert time.monotonic() < deadline, "the Foxglove server did not come up"
            await asyncio.sleep(0.2)


async def _receive_pour(url: str, topic: str, deadline: float) -> tuple[dict[str, Any], list[bytes]]:
    ws = await _connect(url, deadline)
    channel: dict[str, Any] | None = None
    payloads: list[bytes] = []
    async with ws:
        while len(payloads) < 5:
            remaining = deadline - time.monotonic()
            assert remaining > 0, f"no twin/pour messages (channel {channel})"
            frame = await asyncio.wait_for(ws.recv(), remaining)
            if isinstance(frame, str):
                op = json.loads(frame)
                if op.get("op") == "advertise" and channel is None:
                    channel = next((c for c in op["channels"] if c["topic"] == topic), None)
                    if channel is not None:
                        await ws.send(json.dumps({"op": "subscribe",
                                                  "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
            elif frame[0] == MESSAGE_DATA:
                subscription, _log_time = struct.unpack_from("<IQ", frame, 1)
                assert subscription == 7
                payloads.append(bytes(frame[13:]))
    assert channel is not None
    return channel, payloads


def test_foxglove_client_receives_twin_pour() -> None:
    ns = f"/fox_{uuid.uuid4().hex[:8]}"
    port = free_port()
    node = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.foxglove_node", "--ros-args",
                             "-p", f"port:={port}", "-r", f"__ns:={ns}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    publisher = subprocess.Popen([sys.executable, str(HELPER), f"{ns}/twin/pour", "90"],
                                 stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        channel, payloads = asyncio.run(_receive_pour(f"ws://127.0.0.1:{port}", f"{ns}/twin/pour",
                                                      time.monotonic() + 60))
    finally:
        for proc in (publisher, node):
            proc.terminate()
            proc.wait(timeout=10)
    assert channel["encoding"] == "cdr"
    assert channel["schemaName"] == "ladle_twin_msgs/msg/PourState"
    assert channel["schemaEncoding"] == "ros2msg" and "float64 poured_mass" in channel["schema"]
    messages = [decode(p, "ladle_twin_msgs/msg/PourState") for p in payloads]
    assert all(m.flow_resistance_coefficient == 0.32 for m in messages)
    poured = [m.poured_mass for m in messages]
    assert poured == sorted(poured) and poured[0] >= 1000.0  # the helper's numbered samples, in order


def test_shipped_layout_is_generated() -> None:
    shipped = config_path("foxglove_layout.json").read_text(encoding="utf-8")
    assert shipped == twin_layout(), "run tools/make_foxglove_layout.py"
    text = json.dumps(json.loads(shipped))
    for path in ("/twin/pour.tilt_angle", "/twin/pour.mass_flow_rate", "/twin/weight_comparison.measured_hm_mass",
                 "/twin/weight_comparison.simulated_hm_mass", "/twin/friction.torque[0]", "/twin/pour.charge_id",
                 '"topicPath": "/twin/charges"', '"/robot_description"', '"panelType": "ThreeDee"',
                 'status[:]{name==\\"ladle_twin/comparator_node\\"}'):
        assert path in text
    # every plotted path is a field of its topic's message
    for path in re.findall(r'"value": "(/[^"]+)"', text):
        topic, _, name = path[1:].partition(".")
        assert name.split("[")[0] in {f[0] for f in store().get_msgdef(MESSAGE_TYPES[topic]).fields}, path


async def _view(url: str, ns: str, deadline: float) -> dict[str, list[tuple[int, bytes]]]:
    """Subscribe to the crane's view topics and its joint states once all are advertised; the
    messages of each (log time ns, CDR), until /robot_description came and 20 of /tf."""
    ws = await _connect(url, deadline)
    wanted = [f"{ns}/{t}" for t in (*VIEW_TYPES, "twin/joint_states")]
    channels: dict[str, dict[str, Any]] = {}
    got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in wanted}
    by_subscription: dict[int, str] = {}
    async with ws:
        while not (got[f"{ns}/robot_description"] and len(got[f"{ns}/tf"]) >= 20):
            remaining = deadline - time.monotonic()
            assert remaining > 0, ({t: len(v) for t, v in got.items()}, sorted(channels))
            frame = await asyncio.wait_for(ws.recv(), remaining)
            if isinstance(frame, str):
                op = json.loads(frame)
                if op.get("op") != "advertise":
                    continue
                channels.update({c["topic"]: c for c in op["channels"] if c["topic"] in wanted})
                if len(channels) == len(wanted) and not by_subscription:
                    # subscribed well after the crane published its URDF once: a late subscriber
                    by_subscription = {k: t for k, t in enumerate(wanted)}
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": k, "channelId": channels[t]["id"]} for k, t in by_subscription.items()]}))
            elif frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                got[by_subscription[subscription]].append((log_time, bytes(frame[13:])))
    for topic, typename in VIEW_TYPES.items():
        channel = channels[f"{ns}/{topic}"]
        assert (channel["schemaName"], channel["encoding"]) == (typename, "cdr")
    return got


def test_foxglove_draws_the_crane_from_its_urdf_and_tf() -> None:
    """crane_model_node + foxglove_node: a client that subscribes late still gets the URDF on
    /robot_description and the fixed frames on /tf_static; each /tf equals the link transforms
    of the joint state of the same stamp, rooted at world."""
    ns = f"/view_{uuid.uuid4().hex[:8]}"
    port = free_port()
    nodes = [subprocess.Popen([sys.executable, "-m", f"ladle_twin_ros.nodes.{name}", "--ros-args", *extra,
                               "-r", f"__ns:={ns}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for name, extra in (("crane_model_node", ()), ("foxglove_node", ("-p", f"port:={port}")))]
    try:
        got = asyncio.run(_view(f"ws://127.0.0.1:{port}", ns, time.monotonic() + 60))
    finally:
        for proc in nodes:
            proc.terminate()
            proc.wait(timeout=10)
    urdf = decode(got[f"{ns}/robot_description"][0][1], "std_msgs/msg/String").data
    assert urdf == crane_urdf(load_plant(), display=True)
    joints = urdf_joints(urdf)
    (static,) = [decode(raw, "tf2_msgs/msg/TFMessage") for _, raw in got[f"{ns}/tf_static"]][:1]
    assert {(t.header.frame_id, t.child_frame_id) for t in static.transforms} == {
        ("world", "bridge"), *((j.parent, j.child) for j in joints if j.kind == "fixed")}
    states = {}
    for _, raw in got[f"{ns}/twin/joint_states"]:
        js = decode(raw, "sensor_msgs/msg/JointState")
        states[(js.header.stamp.sec, js.header.stamp.nanosec)] = dict(zip(js.name, js.position, strict=True))
    compared = 0
    for _, raw in got[f"{ns}/tf"]:
        tf = decode(raw, "tf2_msgs/msg/TFMessage")
        stamp = (tf.transforms[0].header.stamp.sec, tf.transforms[0].header.stamp.nanosec)
        if stamp not in states:
            continue
        expected = {t.child: t for t in moving_transforms(joints, states[stamp])}
        assert {t.child_frame_id for t in tf.transforms} == {*expected, HM_SURFACE}
        # the HM disc: in the ladle's frame, level in the world
        (disc,) = [t for t in tf.transforms if t.child_frame_id == HM_SURFACE]
        r = disc.transform.rotation
        ladle_q = world_poses(joints, states[stamp])["ladle"][1]
        assert disc.header.frame_id == "ladle"
        up = rotate(quat_mul(ladle_q, (r.x, r.y, r.z, r.w)), (0.0, 0.0, 1.0))
        assert max(abs(a - b) for a, b in zip(up, (0.0, 0.0, 1.0), strict=True)) < 1e-6
        for t in tf.transforms:
            if t.child_frame_id == HM_SURFACE:
                continue
            e, tr, q = expected[t.child_frame_id], t.transform.translation, t.transform.rotation
            assert t.header.frame_id == e.parent
            assert max(abs(a - b) for a, b in zip((tr.x, tr.y, tr.z), e.translation, strict=True)) < 1e-3
            assert max(abs(a - b) for a, b in zip((q.x, q.y, q.z, q.w), e.rotation, strict=True)) < 1e-9
        compared += 1
    assert compared >= 5, compared
