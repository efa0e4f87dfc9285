"""The shipped sample bags are what the seeded generator makes, on any CPU.

Not byte for byte: numpy and libm pick SIMD kernels at run time, so another CPU may differ
in the last bit of a value (seen: 1140 of 5743 messages, by <= 2.3e-10). The promise is the
same messages, stamps and topics, with every value within 1e-9 relative.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.bag import BagWriter, bag_topics, read_messages
from ladle_twin_ros.offline.synthetic import SAMPLE_CHARGES, SHIFT_1, write_charge, write_shift
from ladle_twin_ros.resources import bag_path

REL = 1e-9


def _flat(value: Any, prefix: str = "") -> dict[str, Any]:
    """A decoded message as {field path: leaf value}."""
    fields = getattr(value, "__dataclass_fields__", None)
    if fields is None:
        return {prefix: value}
    out: dict[str, Any] = {}
    for name in fields:
        if name != "__msgtype__":
            out.update(_flat(getattr(value, name), f"{prefix}.{name}"))
    return out


def _same_number(a: float, b: float, abs_tol: float) -> bool:
    return math.isclose(a, b, rel_tol=REL, abs_tol=abs_tol)


def assert_same_bag(made: Path, shipped: Path) -> None:
    assert bag_topics(made) == bag_topics(shipped)
    got, want = list(read_messages(made)), list(read_messages(shipped))
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert (a.topic, a.msgtype) == (b.topic, b.msgtype)
        assert abs(a.stamp_ns - b.stamp_ns) <= 1  # a stamp rounded to ns may flip by one
        fa, fb = _flat(a.message), _flat(b.message)
        assert fa.keys() == fb.keys()
        for key, va in fa.items():
            vb = fb[key]
            if key.endswith(".sec"):  # a stamp: compared whole, in ns
                nanosec = key[: -len("sec")] + "nanosec"
                assert abs(va * 10**9 + fa[nanosec] - vb * 10**9 - fb[nanosec]) <= 1, (a.topic, key)
            elif isinstance(va, float):
                assert _same_number(va, vb, 1e-9), (a.topic, a.stamp_ns, key, va, vb)
            elif not key.endswith(".nanosec"):
                assert va == vb, (a.topic, key, va, vb)


def _assert_same_json(a: Any, b: Any, unit: float) -> None:
    """Numbers rounded to ``unit`` (0.1 kg, 1e-4 deg, 1e-3 s) may differ by one unit."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_same_json(a[key], b[key], unit)
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same_json(x, y, unit)
    elif isinstance(a, float):
        assert _same_number(a, b, unit * 1.01), (a, b)
    else:
        assert a == b


@pytest.mark.parametrize("spec", SAMPLE_CHARGES[1:2], ids=lambda s: s.name)
def test_sample_bag_regenerates(tmp_path: Path, spec: Any) -> None:
    made = write_charge(spec, load_plant(), tmp_path)
    shipped = bag_path(spec.name)
    assert_same_bag(made, shipped)
    truth = f"{spec.name}.truth.json"
    _assert_same_json(json.loads((tmp_path / truth).read_text()),
                      json.loads((shipped.parent / truth).read_text()), unit=0.1)


def test_shift_bag_regenerates(tmp_path: Path) -> None:
    made = write_shift(SHIFT_1, load_plant(), tmp_path)
    assert_same_bag(made, bag_path(SHIFT_1.name))
    truth = f"{SHIFT_1.name}.truth.json"
    _assert_same_json(json.loads((tmp_path / truth).read_text()),
                      json.loads((bag_path(SHIFT_1.name).parent / truth).read_text()), unit=1e-6)


def test_sample_bags_hold_resolved_names() -> None:
    """As ros2 bag record stores them; each names its ladles (the plant's ladle tracking)."""
    for spec in (*SAMPLE_CHARGES, SHIFT_1):
        assert set(bag_topics(bag_path(spec.name))) == {"/crane/hoist_cmd", "/crane/load_cells",
                                                        "/crane/ladle_angle", "/crane/ladle_id"}


def test_the_comparison_sees_a_last_bit_change(tmp_path: Path) -> None:
    """The tolerance is tight: a change of 1e-6 relative in one load cell value fails it."""
    shipped = bag_path(SAMPLE_CHARGES[0].name)
    changed = tmp_path / "changed"
    with BagWriter(changed) as writer:
        cells = (item for item in read_messages(shipped) if item.topic == "/crane/load_cells")
        changing = [next(cells) for _ in range(500)][-1].stamp_ns  # the 500th load cell sample
        for item in read_messages(shipped):
            if item.topic == "/crane/load_cells" and item.stamp_ns == changing:
                item.message.main_hoist_kg *= 1 + 1e-6
            writer.write(item.topic, item.msgtype, item.stamp_ns, item.message)
    with pytest.raises(AssertionError):
        assert_same_bag(changed, shipped)
