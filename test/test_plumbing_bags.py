"""rosbags and rosidl agree on the twin's messages: round trips and RIHS01 hashes."""

from __future__ import annotations

import json
import logging
import re
import struct
from pathlib import Path
from typing import Any

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from ladle_twin_ros.io.bag import (
    MESSAGE_NAMES,
    BagError,
    BagWriter,
    bag_topics,
    msgtype,
    read_messages,
    typestore,
)
from ladle_twin_ros.resources import bag_path, msg_dir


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
    decoded: Any = typestore().deserialize_cdr(raw, msgtype("PourState"))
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


def _copy(src: Path, dst: Path) -> None:
    with BagWriter(dst) as writer:
        for item in read_messages(src):
            writer.write(item.topic, item.msgtype, item.stamp_ns, item.message)


def test_a_flipped_bit_is_detected(tmp_path: Path) -> None:
    """Chunks carry CRCs: one bit flipped in a load cell value is a corrupt bag, not a changed
    value read back silently."""
    bag = tmp_path / "bag"
    _copy(bag_path("charge_1"), bag)
    first = next(m for m in read_messages(bag) if m.topic == "/crane/load_cells")
    data = bytearray((bag / "bag.mcap").read_bytes())
    at = data.find(struct.pack("<d", first.message.main_hoist_kg))
    assert at > 0
    data[at] ^= 0x01
    (bag / "bag.mcap").write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupt bag .*[Cc]hecksum"):
        list(read_messages(bag))


def test_a_cut_recording_is_read_to_its_last_complete_chunk(tmp_path: Path,
                                                            caplog: pytest.LogCaptureFixture) -> None:
    """As a crash leaves it: no metadata.yaml, the MCAP file cut in the middle of a chunk."""
    whole = tmp_path / "whole"
    _copy(bag_path("charge_1"), whole)
    want = list(read_messages(whole))
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (whole / "whole.mcap").read_bytes()
    (cut / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    with caplog.at_level(logging.WARNING):
        got = list(read_messages(cut))
    assert "no metadata.yaml" in caplog.text and "truncated MCAP" in caplog.text
    assert re.search(r"the last \d+ bytes \(a chunk cut off while it was written\) are lost", caplog.text)
    # everything before the cut, nothing after it, each message intact
    assert 0.5 * len(want) < len(got) < 2 / 3 * len(want)
    assert [(m.topic, m.stamp_ns) for m in got] == [(m.topic, m.stamp_ns) for m in want[: len(got)]]
    assert got[-1].message == want[len(got) - 1].message
    assert set(bag_topics(cut)) == set(bag_topics(whole))


def test_an_input_definition_missing_a_contract_field_is_one_clear_error() -> None:
    """A foreign LadleAngle without ``source``: the offline reader and the live player say the
    same, naming the field, instead of one reading it and the other failing later."""
    from types import SimpleNamespace

    from ladle_twin_ros.io.bag import BagError, BagMessage
    from ladle_twin_ros.io.charge import input_values

    stamp = SimpleNamespace(sec=1, nanosec=0)
    foreign = BagMessage("/crane/ladle_angle", "other_msgs/msg/Tilt", 1_000_000_000,
                         SimpleNamespace(header=SimpleNamespace(stamp=stamp, frame_id=""), angle=0.5))
    with pytest.raises(BagError, match="has no field 'source'"):
        input_values("crane/ladle_angle", foreign)
    complete = BagMessage("/crane/ladle_angle", "other_msgs/msg/Tilt", 1_000_000_000,
                          SimpleNamespace(header=SimpleNamespace(stamp=stamp, frame_id="x"), angle=0.5, source="video"))
    assert input_values("crane/ladle_angle", complete) == (0.5,)
    from ladle_twin_ros.graph.player import to_rclpy

    with pytest.raises(BagError, match="has no field 'source'"):
        to_rclpy("crane/ladle_angle", foreign)
    live = to_rclpy("crane/ladle_angle", complete)
    assert (live.angle, live.source, live.header.stamp.sec, live.header.frame_id) == (0.5, "video", 1, "x")


def test_a_recording_cut_between_two_chunks_says_what_is_lost(tmp_path: Path,
                                                              caplog: pytest.LogCaptureFixture) -> None:
    """Cut right after a complete chunk (the crash came before the next was written): no bytes
    of the file are lost, and the warning says that the writer's unwritten rest is, not "the
    last 0 bytes"."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    whole = tmp_path / "whole"
    _copy(bag_path("charge_1"), whole)
    data = (whole / "whole.mcap").read_bytes()
    ends = []
    with (whole / "whole.mcap").open("rb") as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                ends.append(stream.tell())
    assert len(ends) >= 3
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut.mcap").write_bytes(data[: ends[1]])
    with caplog.at_level(logging.WARNING):
        got = list(read_messages(cut))
    assert got and "it ends after a complete record: what its writer had not written yet is lost" in caplog.text
    assert "the last 0 bytes" not in caplog.text
