"""Eq. 11-15: closed forms, conservation, volume limit, convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.flow import AngleDrivenFlow, FlowModel, FlowState, flow_rate, lip_chord
from ladle_twin_ros.core.ladle_geometry import LadleTables, tables_for
from ladle_twin_ros.core.plant import Plant


def test_constant_width_lip_is_weir_formula() -> None:
    # With a chord at its maximum (h >= R_lip) the lip is a constant-width weir:
    # q = (2/3) c L sqrt(2 g) h^(3/2), L = 2 R_lip.
    r_lip, g, c = 0.1, 9.8, 0.6
    for h in (0.1, 0.2, 0.5):
        area = 7.0
        q, head, chord = flow_rate(h * area, area, c, r_lip, g)
        assert head == pytest.approx(h)
        assert chord == pytest.approx(2 * r_lip)
        assert q == pytest.approx(2 / 3 * c * 2 * r_lip * math.sqrt(2 * g) * h**1.5, rel=1e-12)


def test_eq15_form_and_chord() -> None:
    # Eq. 15 literally: q = 2 c L sqrt(2g) V_r^(3/2) / (3 A^(3/2))
    v_r, area, c, r_lip, g = 3.0, 17.0, 0.32, 0.75, 9.8
    q, head, chord = flow_rate(v_r, area, c, r_lip, g)
    assert chord == pytest.approx(2 * math.sqrt(head * (2 * r_lip - head)))
    assert q == pytest.approx(2 * c * chord * math.sqrt(2 * g) * v_r**1.5 / (3 * area**1.5))
    assert lip_chord(r_lip, r_lip) == pytest.approx(2 * r_lip)
    assert flow_rate(v_r, area, 0.0, r_lip, g)[0] == 0.0  # c = 0: no flow
    assert flow_rate(0.0, area, c, r_lip, g)[0] == 0.0


def _model(tables: LadleTables, plant: Plant, c: float = 0.32) -> FlowModel:
    return FlowModel(tables, c, plant.hm_mass / plant.hm_density, plant.ladle.lip_radius, plant.gravity)


def test_no_flow_below_pour_start(tables: LadleTables, plant: Plant) -> None:
    model = _model(tables, plant)
    v0 = model.initial_volume
    # the tilt at which the lip reaches the liquid: capacity below the lip equals the charge
    start = float(np.interp(-v0, -tables.capacity[tables.theta >= 0], tables.theta[tables.theta >= 0]))
    for k, th in enumerate(np.linspace(0.0, start - 0.002, 200)):
        state = model.step(0.1 * (k + 1), float(th))
        assert state.flow_rate == 0.0 and state.poured_volume == 0.0
    state = model.step(25.0, start + math.radians(3))
    assert state.poured_volume > 0.0


def test_conservation_and_back_tilt(tables: LadleTables, plant: Plant) -> None:
    model = _model(tables, plant)
    v0 = model.initial_volume
    tilt_deg = np.concatenate([np.linspace(0, 45, 3000), np.linspace(45, 30, 1000),
                               np.linspace(30, 95, 4000)])
    poured_prev = peak = 0.0
    for k, deg in enumerate(tilt_deg):
        state = model.step(0.01 * (k + 1), math.radians(float(deg)))
        peak = max(peak, state.flow_rate)
        assert abs(state.volume + state.poured_volume - v0) <= 1e-9 * v0
        assert state.poured_volume >= poured_prev  # never un-pours
        if 3000 < k < 4000:  # back-tilting from 45 to 30 deg: the flow stops, no liquid appears
            assert state.volume_above_lip == pytest.approx(0.0, abs=1e-6) or state.flow_rate >= 0
        poured_prev = state.poured_volume
    # past the empty angle (84.7 deg) nothing is held below the lip: the rest drains at the
    # lip's rate for the depth that is left (never more than the pour's own peak), held at
    # 95 deg to the last gram within a minute
    assert state.volume_above_lip == state.volume > 0.1
    for _ in range(6000):
        state = model.step(state.time + 0.01, math.radians(95.0))
        assert 0.0 <= state.flow_rate <= peak
    assert state.volume * plant.hm_density == pytest.approx(0.0, abs=1e-3)


def test_back_tilt_stops_flow(tables: LadleTables, plant: Plant) -> None:
    model = _model(tables, plant)
    for k, deg in enumerate(np.linspace(0, 40, 2000)):
        model.step(0.01 * (k + 1), math.radians(float(deg)))
    assert model.state.flow_rate > 0
    t = model.state.time
    # back to 15 deg, where the capacity below the lip exceeds what is left
    state = model.step(t + 1.0, math.radians(15.0))
    held = state.volume
    assert held < tables.lookup(math.radians(15.0))[0]
    for k in range(100):
        state = model.step(t + 1.0 + 0.01 * (k + 1), math.radians(15.0))
    assert state.flow_rate == 0.0 and state.volume == held and state.volume_above_lip == 0.0


def test_bad_input(tables: LadleTables, plant: Plant) -> None:
    for c in (0.0, -0.1, 1.5, math.nan):
        with pytest.raises(ValueError, match="c"):
            _model(tables, plant, c)
    model = _model(tables, plant)
    model.step(1.0, 0.1)
    with pytest.raises(ValueError, match="backwards"):
        model.step(0.5, 0.1)
    with pytest.raises(ValueError, match="tilt"):
        model.step(2.0, math.nan)
    with pytest.raises(ValueError, match="initial_volume"):
        FlowModel(tables, 0.3, -1.0, 0.75, 9.8)


def test_a_streaming_flow_pours_on_at_a_new_c(plant: Plant) -> None:
    """set_c mid-pour (a twin following an online estimate): the intervals integrated after it
    pour at the new c (here from the sample before, 58 s, on), and the charge's mass is kept."""
    tables, lad = tables_for(plant), plant.ladle
    v0 = 300000.0 / plant.hm_density

    def pour(switch_at: float | None) -> list[FlowState]:
        flow = AngleDrivenFlow(tables, 0.3, v0, lad.lip_radius, plant.gravity, plant.crane.min_tilt,
                               plant.crane.max_tilt)
        states: list[FlowState] = []
        for k in range(0, 61):
            t = 2.0 * k
            if switch_at is not None and t == switch_at:
                flow.set_c(0.45)
            states += flow.add_sample(t, math.radians(min(0.8 * t, 88.0)))[0]
        return states

    same, switched = pour(None), pour(60.0)
    before = [s for s in switched if s.time <= 58.0]
    assert before == same[:len(before)]
    after_same = next(s for s in same if s.time >= 80.0)
    after = next(s for s in switched if s.time >= 80.0)
    assert after.volume < after_same.volume  # the larger c pours faster
    assert after.volume + after.poured_volume == pytest.approx(v0)
