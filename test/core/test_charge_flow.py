"""The flow node's rules (:class:`ChargeFlow`) under the orderings DDS delivers: load cells and
tilts one at a time both ways round, tilts ahead of the load cells, tilts from before the
weighing, a restart from a checkpoint, a new ladle spliced on."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import pytest

from ladle_twin_ros.core.calibration import angle_pour
from ladle_twin_ros.core.charge_flow import ChargeFlow, FlowSettings, PourOutput
from ladle_twin_ros.core.ladles import LadleIdentity
from ladle_twin_ros.core.plant import Plant

C = 0.3
STEP = 0.01


def _settings(mode: Literal["angle", "hoist"] = "angle", **kw: Any) -> FlowSettings:
    return FlowSettings(mode, C, STEP, 5, **kw)


def _charge(plant: Plant, start: float = 0.0) -> tuple[list[tuple[float, float]], list[tuple[float, float, float]]]:
    """Tilts every 2 s (0 -> 88 deg over 120 s) and load cells at 10 Hz (main, aux gross kg) that
    weigh the twin's own HM at C; stamps from ``start``."""
    tilt_time = np.arange(0.0, 120.0 + 1e-9, 2.0)
    tilt = np.radians(np.interp(tilt_time, [0.0, 10.0, 40.0, 120.0], [0.0, 0.0, 30.0, 88.0]))
    truth = angle_pour(tilt_time, tilt, tilt_time, np.zeros_like(tilt_time), plant.hm_mass, plant, C, STEP)
    cells_time = np.arange(0.0, 120.0, 0.1)
    hm = np.interp(cells_time, truth.curve.time, truth.curve.hm_mass)
    tare = plant.ladle.empty_mass + plant.crane.main_hook_mass + plant.crane.aux_hook_mass
    cells = [(start + float(t), 0.6 * (m + tare), 0.4 * (m + tare)) for t, m in zip(cells_time, hm, strict=True)]
    return [(start + float(t), float(a)) for t, a in zip(tilt_time, tilt, strict=True)], cells


def _feed(flow: ChargeFlow, tilts: list[tuple[float, float]], cells: list[tuple[float, float, float]],
          cells_first: bool) -> list[PourOutput]:
    """Both streams merged by stamp; at equal stamps the load cells first (or the tilt first)."""
    events = [(t, 0 if cells_first else 1, "cells", (m, a)) for t, m, a in cells] + \
             [(t, 1 if cells_first else 0, "tilt", (a, 0.0)) for t, a in tilts]
    out: list[PourOutput] = []
    for t, _, kind, (x, y) in sorted(events):
        out += flow.add_cells(t, x, y) if kind == "cells" else flow.add_tilt(t, x)
    return out


def _curve(out: list[PourOutput]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([o.state.time for o in out]), np.array([o.state.volume for o in out])


def test_both_orders_give_the_offline_pour(plant: Plant) -> None:
    tilts, cells = _charge(plant)
    a = _feed(ChargeFlow(plant, _settings()), tilts, cells, cells_first=True)
    b = _feed(ChargeFlow(plant, _settings()), tilts, cells, cells_first=False)
    ta, va = _curve(a)
    tb, vb = _curve(b)
    np.testing.assert_allclose(ta, tb, atol=1e-9)
    np.testing.assert_allclose(va, vb, atol=1e-12)
    assert {o.charge_id for o in a} == {1}
    # the weighed charge, integrated as the offline pipeline does from the same tilts
    m0 = a[0].initial_hm_mass
    assert m0 == pytest.approx(plant.hm_mass, rel=1e-9)
    t, th = np.array([x for x, _ in tilts]), np.array([x for _, x in tilts])
    offline = angle_pour(t, th, t, np.zeros_like(t), m0, plant, C, STEP).curve
    np.testing.assert_allclose(va * plant.hm_density, np.interp(ta, offline.time, offline.hm_mass), atol=1e-6)
    # angle mode: each sample's last state goes out; the newest tilt waits for load cells past it
    assert set(np.round(ta[(ta % 2.0) < 1e-6], 6)) >= {18.0, 60.0}


def _waiting(flow: ChargeFlow) -> float | None:
    return flow.waiting  # read afresh: each call may change it


def test_a_tilt_ahead_of_the_load_cells_waits_for_them(plant: Plant) -> None:
    tilts, cells = _charge(plant)
    flow = ChargeFlow(plant, _settings())
    for t, m, a in cells[:200]:  # 20 s of load cells: weighed, upright
        flow.add_cells(t, m, a)
    assert flow.initial == pytest.approx(plant.hm_mass, rel=1e-9)
    early = [x for x in tilts if x[0] <= 19.9]
    out = [o for t, a in early for o in flow.add_tilt(t, a)]
    ahead = flow.add_tilt(22.0, tilts[11][1])  # stamped past the newest load cells (19.9 s)
    assert ahead == [] and _waiting(flow) == 22.0
    assert max(o.state.time for o in out) <= 18.0 + 1e-9
    reached = flow.add_cells(22.0, *cells[220][1:])
    assert reached and reached[-1].state.time == pytest.approx(22.0) and _waiting(flow) is None
    # the load cells lost: the caller gives up waiting, the held tilt goes in
    assert flow.add_tilt(24.0, tilts[12][1]) == [] and _waiting(flow) == 24.0
    released = flow.drain(wait_for_cells=False)
    assert released[-1].state.time == pytest.approx(24.0) and _waiting(flow) is None


def test_hoist_mode_skips_tilts_from_before_the_weighing(plant: Plant) -> None:
    tilts, cells = _charge(plant, start=100.0)
    # the hooks swing for the first 2 s: that window is refused, the weighing starts after it
    cells = [(t, m + (30000.0 if t < 102.0 and round(t * 10) % 2 else 0.0), a) for t, m, a in cells]
    flow = ChargeFlow(plant, _settings("hoist"))
    # the crane's joint states, 25 Hz, from before the ladle came (kept history) and while weighing
    tilts = [(float(t), 0.0) for t in np.arange(80.0, 110.0, 0.04)] + [x for x in tilts if x[0] >= 110.0]
    out = _feed(flow, tilts, cells, cells_first=True)
    charge = flow.tracker.current
    assert charge is not None and charge.weighed_at is not None and charge.weighed_at > 102.0
    assert min(o.state.time for o in out) >= charge.weighed_at
    assert flow.skipped_before_weighing > 0
    assert all(o.charge_id == 1 for o in out)
    times = np.array([o.state.time for o in out])
    assert np.all(np.diff(times)[np.diff(times) < 1.0] <= 5 * STEP + 1e-6)  # every 5th state at least
    # and each crane state from the weighing on, answered with a state of its stamp (but the
    # newest: held until load cells reach it)
    answered = [t for t, _ in tilts[:-1] if t >= charge.weighed_at]
    assert answered and all(np.min(np.abs(times - t)) < 1e-6 for t in answered)


def test_a_restart_goes_on_from_the_checkpoint(plant: Plant) -> None:
    tilts, cells = _charge(plant)
    whole = _feed(ChargeFlow(plant, _settings()), tilts, cells, cells_first=True)
    first = ChargeFlow(plant, _settings())
    half = [x for x in tilts if x[0] <= 60.0], [x for x in cells if x[0] <= 60.0]
    _feed(first, *half, cells_first=True)
    saved = first.checkpoint()
    assert saved is not None and saved["initial"] == pytest.approx(plant.hm_mass, rel=1e-9)
    again = ChargeFlow(plant, _settings())
    said = again.resume(saved)
    assert again.resumed_at == pytest.approx(saved["flow"]["time"]) and said.startswith("restarted mid-pour")
    # the new process hears everything again (the crane's kept joint states, a replayed bag)
    out = _feed(again, tilts, cells, cells_first=True)
    assert out and all(o.resumed for o in out) and min(o.state.time for o in out) > saved["flow"]["time"]
    t, v = _curve(out)
    tw, vw = _curve(whole)
    # as the uninterrupted pour, to float rounding of the volume (the restart keeps the poured
    # volume, not the held one), short of the tip-out near 85 deg, where a step's dump amplifies it
    pouring = t < 110.0
    np.testing.assert_allclose(v[pouring], np.interp(t, tw, vw)[pouring], atol=1e-6 * vw[0])
    assert v[-1] == pytest.approx(vw[-1], abs=1e-9)


def test_an_unusable_checkpoint_changes_nothing(plant: Plant) -> None:
    flow = ChargeFlow(plant, _settings())
    with pytest.raises((KeyError, TypeError, ValueError)):
        flow.resume({"initial": 3e5, "flow": {"nonsense": 1}, "charge": {}})
    assert flow.initial is None and flow.flow is None and flow.resumed_at is None


def test_a_spliced_new_ladle_is_a_new_charge_weighed_afresh(plant: Plant) -> None:
    tilts, cells = _charge(plant)
    tilts2, cells2 = _charge(plant, start=121.0)
    lighter = [(t, m - 6000.0, a - 4000.0) for t, m, a in cells2]  # 10 t less in the second ladle
    flow = ChargeFlow(plant, _settings())
    out = _feed(flow, tilts + tilts2, cells + lighter, cells_first=True)
    by_charge = {o.charge_id: o for o in out}
    assert set(by_charge) == {1, 2}
    assert by_charge[2].initial_hm_mass == pytest.approx(plant.hm_mass - 10000.0, rel=1e-9)
    assert min(o.state.time for o in out if o.charge_id == 2) >= 121.0
    assert any("charge 2" in note for note in flow.notes)


def test_rejections_are_collected_for_the_caller(plant: Plant) -> None:
    flow = ChargeFlow(plant, _settings())
    assert flow.add_cells(0.0, math.nan, 1.0) == []
    assert flow.rejections == [("non_finite_load_cells", "NaN/inf load cell value")]


def test_an_estimate_sets_c_only_for_its_own_pouring_charge(plant: Plant) -> None:
    tilts, cells = _charge(plant)
    flow = ChargeFlow(plant, _settings())
    _feed(flow, [x for x in tilts if x[0] <= 30.0], [x for x in cells if x[0] <= 30.0], cells_first=True)
    flow.set_estimate(2, True, 0.4)
    flow.set_estimate(1, False, 0.4)
    assert flow.c == C
    flow.set_estimate(1, True, 0.4)
    out = _feed(flow, [x for x in tilts if x[0] > 30.0], [x for x in cells if x[0] > 30.0], cells_first=True)
    assert out and all(o.c == 0.4 for o in out)


def test_tilts_trailing_past_a_splice_are_not_the_new_ladles(plant: Plant) -> None:
    """The tilts trail the load cells (a loaded machine): the last ladle's tilts at full tilt come
    after the new ladle was hooked and weighed. They are not integrated into the new charge, but
    into the last one, to its end."""
    tilts, cells = _charge(plant)
    tilts2, cells2 = _charge(plant, start=121.0)
    flow = ChargeFlow(plant, _settings())
    out = _feed(flow, [x for x in tilts if x[0] <= 80.0], cells, cells_first=True)
    out += _feed(flow, [], cells2[:100], cells_first=True)  # the new ladle hooked and weighed
    assert flow.charge_id == 2 and flow.initial is not None
    out += _feed(flow, [x for x in tilts if x[0] > 80.0] + tilts2, [], cells_first=True)
    second = [o for o in out if o.charge_id == 2]
    assert second and min(o.state.time for o in second) >= 121.0
    assert max(o.state.time for o in out if o.charge_id == 1) > 118.0


@pytest.mark.parametrize("poured", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("cells_first", [True, False])
def test_a_charge_joined_mid_pour_is_followed_from_where_it_was_weighed(plant: Plant, poured: float,
                                                                       cells_first: bool) -> None:
    """The flow joins at 10/50/90 % of the pour: it starts at the join weighing's stamp with the
    HM left then, at the tilt interpolated there, flags every output, and follows the rest of
    the pour as the twin that saw it all (the same model and tilts: within 0.2 % of the charge);
    nothing of the part it did not see is integrated. The same in hoist mode."""
    tilts, cells = _charge(plant)
    whole = _feed(ChargeFlow(plant, _settings()), tilts, cells, cells_first=True)
    t_whole, v_whole = _curve(whole)
    m0 = whole[0].initial_hm_mass
    join = float(np.interp(poured, (m0 - v_whole * plant.hm_density) / m0, t_whole))
    late = ([x for x in tilts if x[0] >= join], [x for x in cells if x[0] >= join])
    flow = ChargeFlow(plant, _settings())
    out = _feed(flow, *late, cells_first=cells_first)
    charge = flow.tracker.current
    assert charge is not None and charge.joined and charge.weighed_at is not None
    assert out and all(o.joined for o in out) and out[0].state.time == pytest.approx(charge.weighed_at)
    t, v = _curve(out)
    apart = np.max(np.abs(v - np.interp(t, t_whole, v_whole))) * plant.hm_density / m0
    assert apart < 0.002, apart
    assert out[0].initial_hm_mass == pytest.approx(float(np.interp(t[0], t_whole, v_whole)) * plant.hm_density,
                                                   rel=0.01)
    # hoist mode: the crane model takes the ladle over at its tilt (test_shadow_crane.py), so the
    # flow meets the charge tilted as here, and joins it the same way
    hoist = _feed(ChargeFlow(plant, _settings("hoist")), *late, cells_first=cells_first)
    t_h, v_h = _curve(hoist)
    assert all(o.joined for o in hoist) and t_h[0] == pytest.approx(t[0])
    assert np.max(np.abs(v_h - np.interp(t_h, t, v))) * plant.hm_density / m0 < 1e-9


@pytest.mark.parametrize("cells_first", [True, False])
def test_a_splice_pours_the_same_whichever_stream_comes_first(plant: Plant, cells_first: bool) -> None:
    """The next ladle hooked while the last one pours at full tilt (plc-sim --loop): the last
    charge's tilts stamped before the hook belong to it, also those that come after the hook's
    load cells (the crane model's states trail them): both orders pour the same."""
    tilts, cells = _charge(plant)
    second_t, second_c = _charge(plant, start=121.0)
    both = tilts + second_t, cells + second_c
    ahead = _feed(ChargeFlow(plant, _settings()), *both, cells_first=True)
    # the load cells up to past the hook first, then the tilts: all the first charge's come late
    flow = ChargeFlow(plant, _settings())
    late = [o for t, m, a in both[1] if t <= 125.0 for o in flow.add_cells(t, m, a)]
    late += [o for t, a in both[0] for o in flow.add_tilt(t, a)]
    late += [o for t, m, a in both[1] if t > 125.0 for o in flow.add_cells(t, m, a)]
    first = [o for o in ahead if o.charge_id == 1]
    assert first and first[-1].state.time > 118.0  # to the last tilt before the hook
    got = [o for o in late if o.charge_id == 1]
    assert [o.state.time for o in got] == pytest.approx([o.state.time for o in first])
    assert [o.state.volume for o in got] == pytest.approx([o.state.volume for o in first], abs=1e-12)
    assert {o.charge_id for o in late} == {1, 2} and not any(r == "tilt_of_the_last_ladle" for r, _ in flow.rejections)


@pytest.mark.parametrize(("said_at", "source"), [(0.0, "ladle"), (3.0, "ladle"), (30.0, "plant")])
def test_a_ladle_named_by_its_weighing_pours_at_its_own_c(plant: Plant, said_at: float, source: str) -> None:
    """The ladle tracking names L04 at its hook, during its weighing, or only 30 s on (too late:
    the pour's c is chosen at the weighing, the plant's then); L04's charges known end before."""
    tilts, cells = _charge(plant)
    flow = ChargeFlow(plant, _settings(ladle_charges={"L04": [(-7200.0, 0.26), (-3600.0, 0.26)]}))
    flow.add_identity(said_at, LadleIdentity("L04"))
    out = _feed(flow, tilts, cells, cells_first=True)
    assert {o.c for o in out} == {0.26 if source == "ladle" else C} and flow.c_source == source
    assert any("ladle L04's own c" in n for n in flow.notes) == (source == "ladle")


def test_a_ladles_charges_learnt_on_the_way_give_its_next_charges_c(plant: Plant) -> None:
    tilts, cells = _charge(plant)
    flow = ChargeFlow(plant, _settings())
    flow.learn("L07", -600.0, 0.29)
    flow.learn("L07", -600.0, 0.29)  # heard again (a restarted reader): once
    flow.learn("L07", -300.0, math.nan)  # no fit: says nothing
    flow.add_identity(0.0, LadleIdentity("L07"))
    out = _feed(flow, tilts, cells, cells_first=False)
    assert {o.c for o in out} == {0.29} and flow.ladle_charges == {"L07": [(-600.0, 0.29)]}
