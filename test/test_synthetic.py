"""The shipped sample bags are what the seeded generator makes (byte for byte)."""

from __future__ import annotations

from pathlib import Path

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.resources import bag_path
from ladle_twin_ros.synthetic import SAMPLE_CHARGES, write_charge


def test_sample_bag_regenerates_identically(tmp_path: Path) -> None:
    spec = SAMPLE_CHARGES[1]
    made = write_charge(spec, load_plant(), tmp_path)
    shipped = bag_path(spec.name)
    assert (made / f"{spec.name}.mcap").read_bytes() == (shipped / f"{spec.name}.mcap").read_bytes()
    truth = f"{spec.name}.truth.json"
    assert (tmp_path / truth).read_text() == (shipped.parent / truth).read_text()
