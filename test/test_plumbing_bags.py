"""rosbags and rosidl agree on the twin's messages: round trips and RIHS01 hashes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from ladle_twin_ros.io.bag import (
    MESSAGE_NAMES,
    BagError,
    BagWriter,
    msgtype,
    read_messages,
    typestore,
)
from ladle_twin_ros.resources import msg_dir


@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_rihs01_matches_rosidl(name: str) -> None:
    generated = json.loads((msg_dir() / f"{name}.json").read_text())
    rosidl_hash = next(
        h["hash_string"] for h in generated["type_hashes"] if h["type_name"] == msgtype(name)
    )
    assert typestore().hash_rihs01(msgtype(name)) == rosidl_hash


def test_installed_msg_text_is_the_source(tmp_path: Path) -> None:
    source = Path(__file__).resolve().parents[1] / "msg_defs" / "msg"
    for name in MESSAGE_NAMES:
        assert (msg_dir() / f"{name}.msg").read_text() == (source / f"{name}.msg").read_text()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip(tmp_path: Path, storage: str) -> None:
    store = typestore()
    hoist = store.types[msgtype("HoistCommand")]
    header = store.types["std_msgs/msg/Header"]
    stamp = store.types["builtin_interfaces/msg/Time"]
    cells = store.types[msgtype("LoadCells")]
    path = tmp_path / "bag"
    with BagWriter(path, storage=storage) as writer:
        for i in range(5):
            h = header(stamp=stamp(sec=i, nanosec=500), frame_id="crane")
            writer.write("crane/hoist_cmd", msgtype("HoistCommand"), i * 10**9,
                         hoist(header=h, main_hoist_rpm=0.0, aux_hoist_rpm=12.5 + i,
                               main_trolley_speed=0.0, aux_trolley_speed=-0.01))
            writer.write("crane/load_cells", msgtype("LoadCells"), i * 10**9 + 1,
                         cells(header=h, main_hoist_kg=400000.0 - i, aux_hoist_kg=100.0 * i))
    got = list(read_messages(path))
    assert [m.topic for m in got] == ["crane/hoist_cmd", "crane/load_cells"] * 5
    assert [m.message.aux_hoist_rpm for m in got[::2]] == [12.5, 13.5, 14.5, 15.5, 16.5]
    assert [m.message.main_hoist_kg for m in got[1::2]] == [400000.0 - i for i in range(5)]
    assert got[2].message.header.stamp.sec == 1


def test_rosbags_cdr_equals_rclpy_cdr() -> None:
    from ladle_twin_msgs.msg import PourState

    msg = PourState()
    msg.header.frame_id = "ladle"
    msg.tilt_angle = 0.7
    msg.poured_mass = 12345.5
    msg.pouring = True
    raw = serialize_message(msg)
    decoded = typestore().deserialize_cdr(raw, msgtype("PourState"))
    assert decoded.tilt_angle == 0.7 and decoded.poured_mass == 12345.5 and decoded.pouring
    again = typestore().serialize_cdr(decoded, msgtype("PourState"))
    assert deserialize_message(bytes(again), PourState) == msg


def test_not_a_bag_is_a_clear_error(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not a bag")
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        list(read_messages(junk))
    with pytest.raises(BagError):
        list(read_messages(tmp_path / "missing"))
