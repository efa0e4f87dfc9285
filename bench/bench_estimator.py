"""The online estimate of c against issue 16's targets, per charge, in one run.

Charges: the three sample bags; synthetic ones with c 0.22 and 0.42 (the plant's 0.32 -+ 0.1);
two with c drifting within the pour (0.25 -> 0.40, 0.40 -> 0.28); one whose video angle reads
1.5 deg high, with and without the tilt offset estimated. Per charge: c at 25/50/75 % poured
against the true c of that moment (targets 0.05 / 0.03 / 0.03), the remaining HM predicted 30 s
ahead (mean |predicted - measured|, % of the charge; target 1 %), the twin's mean error following
the estimate vs at the fixed c = 0.32 (target: at most half, for c 0.32 -+ 0.1), and the cost per
load cell sample (target < 1 ms).

    python bench/bench_estimator.py
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from pathlib import Path

from ladle_twin_ros.core.flow_estimator import EstimatorSettings
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.charge import ChargeRecord, read_charge
from ladle_twin_ros.offline.pipeline import POURED_MARKS, estimate_charge, replay_angle
from ladle_twin_ros.offline.synthetic import SAMPLE_CHARGES, ChargeSpec, write_charge
from ladle_twin_ros.resources import bag_path

LIMITS = {0.25: 0.05, 0.5: 0.03, 0.75: 0.03}
KNOTS = ((0, 10, 40, 250), (0, 0, 19, 88))


def _c_at(spec: ChargeSpec, t: float) -> float:
    """The true c at bag time ``t`` (linear from c to c_end over the knots)."""
    if spec.c_end is None:
        return spec.c
    return spec.c + (spec.c_end - spec.c) * min(max(t / spec.knots_s[-1], 0.0), 1.0)


def main() -> None:
    plant = load_plant()
    folder = Path(tempfile.mkdtemp(prefix="bench_estimator_"))
    made = [ChargeSpec("c_0.22", 41, 0.22, 330000.0, *KNOTS), ChargeSpec("c_0.42", 42, 0.42, 326000.0, *KNOTS),
            ChargeSpec("drift_0.25_0.40", 43, 0.25, 328000.0, *KNOTS, c_end=0.40),
            ChargeSpec("drift_0.40_0.28", 44, 0.40, 324000.0, *KNOTS, c_end=0.28),
            ChargeSpec("offset_1.5deg", 45, 0.30, 331000.0, *KNOTS)]
    cases: list[tuple[str, ChargeSpec, ChargeRecord, EstimatorSettings]] = []
    for spec in SAMPLE_CHARGES:
        cases.append((spec.name, spec, read_charge(bag_path(spec.name)), EstimatorSettings()))
    for spec in made:
        rec = read_charge(write_charge(spec, plant, folder))
        if spec.name.startswith("offset"):
            rec = dataclasses.replace(rec, angle=rec.angle + math.radians(1.5))
            cases.append((f"{spec.name} (offset fixed at 0)", spec, rec, EstimatorSettings()))
            cases.append((f"{spec.name} (offset estimated)", spec, rec, EstimatorSettings(offset=True)))
        else:
            cases.append((spec.name, spec, rec, EstimatorSettings()))
    print(f"{'charge':34s} {'c at 25/50/75 % poured (true)':44s} {'pred 30 s':>9s} {'adaptive/fixed':>16s} "
          f"{'ms/sample':>9s}")
    for name, spec, rec, settings in cases:
        start = time.perf_counter()
        result = estimate_charge(rec, plant, settings=settings, predict_every=0)
        cost = (time.perf_counter() - start) / rec.cells_time.size * 1e3
        scored = estimate_charge(rec, plant, settings=settings)  # with the predictions, once a second
        marks = []
        ok = True
        for f in POURED_MARKS:
            est = next(e for e in result.estimates if e.poured_fraction >= f)
            true = _c_at(spec, est.time)
            miss = abs(est.c - true) > LIMITS[f]
            ok &= not miss
            marks.append(f"{est.c:.3f} ({true:.2f}){'!' if miss else ''}")
        fixed = replay_angle(rec, plant, 0.32).error.error_percent
        adaptive = scored.adaptive.error.error_percent
        ratio = adaptive / fixed
        halves = "" if abs(spec.c - 0.32) < 0.09 or ratio <= 0.5 else "!"
        pred = scored.prediction_error_percent_30s
        offset = result.estimates[-1].tilt_offset
        print(f"{name:34s} {' '.join(marks):44s} {pred:8.2f}%{'!' if pred > 1.0 else ' '} "
              f"{adaptive:5.2f}/{fixed:5.2f} % {ratio:4.2f}{halves} {cost:8.3f}"
              + (f"   tilt offset {math.degrees(offset):+.2f} deg (true -1.50)" if settings.offset else ""))
    print("! = a target missed (c within 0.05/0.03/0.03 of the true c at 25/50/75 % poured; 30 s "
          "prediction within 1 %; adaptive <= half the fixed-c error where c is 0.32 -+ 0.1)")


if __name__ == "__main__":
    main()
