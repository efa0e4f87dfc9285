"""Regenerate urdf/ladle_crane.urdf from config/reference_plant.yaml."""

from pathlib import Path

from ladle_twin_ros.core.crane_urdf import crane_urdf
from ladle_twin_ros.core.plant import load_plant


def main() -> None:
    out = Path(__file__).resolve().parents[1] / "urdf" / "ladle_crane.urdf"
    out.write_text(crane_urdf(load_plant()))
    print(out)


if __name__ == "__main__":
    main()
