"""Facts the docs state that the code holds: kept from drifting by reading them from the code."""

from __future__ import annotations

from pathlib import Path

from ladle_twin_ros.nodes.common import WRITER_QOS

DOCS = Path(__file__).resolve().parents[1] / "docs"
PACKAGE = Path(__file__).resolve().parents[1] / "ladle_twin_ros"


def qos_table() -> str:
    """The QoS each topic is written with, as docs/topics.md shows it."""
    rows = ["| topic | reliability | durability | history |", "|---|---|---|---|"]
    for topic, qos in WRITER_QOS.items():
        rows.append(f"| `{topic}` | {qos.reliability.name.lower()} | "
                    f"{qos.durability.name.lower().replace('_', '-')} | keep last {qos.depth} |")
    return "\n".join(rows)


def test_the_qos_table_is_the_writers_own() -> None:
    text = (DOCS / "topics.md").read_text()
    assert qos_table() in text, f"docs/topics.md: replace its QoS table with\n{qos_table()}"


def test_the_layout_names_every_room_of_the_package() -> None:
    """docs/development.md's layout lists each folder and each module at the package root."""
    text = (DOCS / "development.md").read_text()
    rooms = sorted(p.name + "/" for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    modules = sorted(p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py")
    missing = [name for name in (*rooms, *modules) if f"ladle_twin_ros/{name}" not in text]
    assert not missing, f"docs/development.md's layout lacks {missing}"
