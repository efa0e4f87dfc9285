"""Regenerate config/foxglove_layout.json from ladle_twin_ros.io.foxglove_view (a test checks
the shipped file is what this makes)."""

from pathlib import Path

from ladle_twin_ros.io.foxglove_view import twin_layout

if __name__ == "__main__":
    out = Path(__file__).resolve().parents[1] / "config" / "foxglove_layout.json"
    out.write_text(twin_layout(), encoding="utf-8")
    print(f"wrote {out}")
