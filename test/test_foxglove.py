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

import websockets
from helpers.ports import free_port

from ladle_twin_ros.io.bag import typestore
from ladle_twin_ros.io.foxglove_view import twin_layout
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import MESSAGE_TYPES

HELPER = Path(__file__).parent / "helpers" / "pub_pour_state.py"
MESSAGE_DATA = 0x01  # server -> client binary opcode



async def _receive_pour(url: str, topic: str, deadline: float) -> tuple[dict, list[bytes]]:
    while True:  # the node needs a moment to start listening
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"])
            break
        except OSError:
            assert time.monotonic() < deadline, "the Foxglove server did not come up"
            await asyncio.sleep(0.2)
    channel: dict | None = None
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
    store = typestore()
    messages = [store.deserialize_cdr(p, "ladle_twin_msgs/msg/PourState") for p in payloads]
    assert all(m.flow_resistance_coefficient == 0.32 for m in messages)
    poured = [m.poured_mass for m in messages]
    assert poured == sorted(poured) and poured[0] >= 1000.0  # the helper's numbered samples, in order


def test_shipped_layout_is_generated() -> None:
    shipped = config_path("foxglove_layout.json").read_text(encoding="utf-8")
    assert shipped == twin_layout(), "run tools/make_foxglove_layout.py"
    text = json.dumps(json.loads(shipped))
    for path in ("/twin/pour.tilt_angle", "/twin/pour.mass_flow_rate", "/twin/weight_comparison.measured_hm_mass",
                 "/twin/weight_comparison.simulated_hm_mass", "/twin/friction.torque[0]", "/twin/pour.charge_id",
                 '"topicPath": "/twin/charges"'):
        assert path in text
    # every plotted path is a field of its topic's message
    store = typestore()
    for path in re.findall(r'"value": "(/[^"]+)"', text):
        topic, _, name = path[1:].partition(".")
        assert name.split("[")[0] in store.types[MESSAGE_TYPES[topic]].__dataclass_fields__, path
