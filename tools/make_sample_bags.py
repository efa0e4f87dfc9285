"""Regenerate the shipped sample bags (three charges and a shift): python tools/make_sample_bags.py [OUT_DIR].

Deterministic (seeded) synthetic charges of the reference plant; see
ladle_twin_ros/offline/synthetic.py for what goes into them.
"""

import shutil
import sys
from pathlib import Path

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.offline.synthetic import SAMPLE_CHARGES, SHIFT_1, write_charge, write_shift


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "bags"
    plant = load_plant()
    for spec in SAMPLE_CHARGES:
        shutil.rmtree(out / spec.name, ignore_errors=True)
        print(write_charge(spec, plant, out))
    shutil.rmtree(out / SHIFT_1.name, ignore_errors=True)
    print(write_shift(SHIFT_1, plant, out))


if __name__ == "__main__":
    main()
