"""Ladle geometry: closed forms, an independent voxel count, table interpolation error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.flow import head
from ladle_twin_ros.core.ladle_geometry import LadleGeometry, LadleTables
from ladle_twin_ros.core.plant import Plant


def test_upright_closed_forms(geometry: LadleGeometry) -> None:
    rb, rt, h = geometry.r_bottom, geometry.r_top, geometry.depth
    frustum = math.pi * h / 3 * (rb**2 + rb * rt + rt**2)
    assert geometry.capacity_below_lip(0.0) == pytest.approx(frustum, rel=1e-12)
    assert geometry.lip_surface_area(0.0) == pytest.approx(math.pi * rt**2, rel=1e-12)
    # a hair off upright goes through the general (quadrature) path and agrees
    assert geometry.capacity_below_lip(1e-7) == pytest.approx(frustum, rel=1e-5)
    assert geometry.lip_surface_area(1e-7) == pytest.approx(math.pi * rt**2, rel=1e-4)


def test_cylinder_tilted_closed_form(plant: Plant) -> None:
    # For a cylinder of radius r, depth H tilted by theta with the surface through the
    # lip not reaching the bottom: V = pi r^2 (H - r tan theta); A = pi r^2 / cos theta.
    from dataclasses import replace

    cyl = LadleGeometry(replace(plant.ladle, bottom_radius=2.0, top_radius=2.0))
    for deg in (5.0, 20.0, 40.0):
        th = math.radians(deg)
        assert cyl.capacity_below_lip(th) == pytest.approx(math.pi * 4 * (4.3 - 2 * math.tan(th)), rel=1e-7)
        assert cyl.lip_surface_area(th) == pytest.approx(math.pi * 4 / math.cos(th), rel=1e-5)
        reg = cyl.region(th, cyl.lip_level(th))
        # centroid of the liquid of a tilted cylinder: x = r^2 tan(theta) / (4 (H - r tan theta))
        # (from the wedge above the level disc), z from the same decomposition
        height = 4.3 - 2 * math.tan(th)
        assert reg.com_x == pytest.approx(4 * math.tan(th) / (4 * height), rel=1e-6)


def _voxel(geometry: LadleGeometry, theta: float, level: float, n: int = 240) -> tuple[float, float, float]:
    rt, h = geometry.r_top, geometry.depth
    xs = (np.arange(n) + 0.5) / n * 2 * rt - rt
    zs = (np.arange(n) + 0.5) / n * h
    cell = (2 * rt / n) ** 2 * (h / n)
    x, y, z = np.meshgrid(xs, xs, zs, indexing="ij", sparse=True)
    r = geometry.r_bottom + geometry.taper * z
    inside = (x**2 + y**2 <= r**2) & (math.cos(theta) * z - math.sin(theta) * x < level)
    vol = inside.sum() * cell
    com_x = float((inside * x).sum() * cell / vol)
    com_z = float((inside * z).sum() * cell / vol)
    return float(vol), com_x, com_z


@pytest.mark.parametrize("deg", [0.0, 25.0, 55.0, 75.0])
def test_against_voxels(geometry: LadleGeometry, deg: float) -> None:
    th = math.radians(deg)
    level = geometry.lip_level(th)
    vol, cx, cz = _voxel(geometry, th, level)
    reg = geometry.region(th, level)
    assert reg.volume == pytest.approx(vol, rel=0.005)
    assert reg.com_x == pytest.approx(cx, abs=0.005 * geometry.r_top)
    assert reg.com_z == pytest.approx(cz, abs=0.005 * geometry.depth)


def test_surface_area_is_volume_derivative(geometry: LadleGeometry) -> None:
    for deg in (10.0, 45.0, 80.0):
        th = math.radians(deg)
        s = geometry.lip_level(th)
        d = 1e-5
        dv = (geometry.region(th, s + d).volume - geometry.region(th, s - d).volume) / (2 * d)
        assert geometry.region(th, s).surface_area == pytest.approx(dv, rel=1e-4)


def test_liquid_for_volume_round_trip(geometry: LadleGeometry, plant: Plant) -> None:
    v = plant.hm_mass / plant.hm_density
    for deg in (0.0, 15.0, 40.0, 70.0):
        reg = geometry.liquid(math.radians(deg), v * 0.6)
        assert reg.volume == pytest.approx(v * 0.6, rel=1e-8)
    upright = geometry.liquid(0.0, v)
    assert upright.com_x == 0.0 and 0 < upright.com_z < geometry.depth
    tilted = geometry.liquid(math.radians(30), v)
    assert tilted.com_x > 0  # liquid runs towards the lip
    with pytest.raises(ValueError, match="volume"):
        geometry.liquid(0.3, -1.0)
    with pytest.raises(ValueError, match="exceeds"):
        geometry.liquid(0.3, geometry.full_volume * 1.1)
    with pytest.raises(ValueError, match="theta"):
        geometry.liquid(math.inf, 1.0)


def test_tables_are_the_region_at_the_lip(tables: LadleTables, geometry: LadleGeometry) -> None:
    """The tables' stacked quadrature (every tilt at once) is region() at the lip, tilt by tilt,
    the upright tilt and the ones past the empty angle among them; a cylinder (no taper: a wall
    cut only at the bottom and the rim) too."""
    from dataclasses import replace

    assert 0.0 in tables.theta.tolist() and tables.theta_max > geometry.empty_angle
    cylinder = LadleGeometry(replace(geometry.spec, bottom_radius=2.0, top_radius=2.0))
    for geo, table in ((geometry, tables), (cylinder, cylinder.tables(-0.2, 1.6, math.radians(0.5)))):
        regions = [geo.region(th, geo.lip_level(th)) for th in table.theta.tolist()]
        scale = geo.full_volume
        assert np.max(np.abs(table.capacity - [r.volume for r in regions])) < 1e-12 * scale
        assert np.max(np.abs(table.surface_area - [r.surface_area for r in regions])) < 1e-12 * scale
        lip_height = [geo.lip_level(th) - geo.level_range(th)[0] for th in table.theta.tolist()]
        assert np.all(table.free_head <= np.maximum(lip_height, 0.0) + 1e-12)


def test_capacity_monotone_and_empties(tables: LadleTables, geometry: LadleGeometry) -> None:
    pouring = tables.theta >= 0
    assert np.all(np.diff(tables.capacity[pouring]) <= 1e-9)
    # the last liquid leaves when the lip and the bottom rim's near edge are level
    empty_at = math.atan2(geometry.depth, geometry.r_top - geometry.r_bottom)
    assert geometry.capacity_below_lip(empty_at + 1e-3) == 0.0
    assert geometry.capacity_below_lip(empty_at - 0.02) > 0.0


def test_table_interpolation_error(tables: LadleTables, geometry: LadleGeometry) -> None:
    """Linear interpolation on the 0.1 deg table, checked half-way between every pair of nodes.

    Errors reported in the README: V_lad within 1e-3 m^3 (< 7 kg HM) everywhere;
    A_surf within 1e-4 relative up to 80 deg and 1e-3 up to 84 deg. In the last
    0.7 deg before the ladle empties (< 0.4 t left) A_surf falls to 0 like a
    square root and the linear table is off by up to ~14 %.
    """
    worst_cap = 0.0
    worst_area = {80.0: 0.0, 84.0: 0.0}
    for th in tables.theta[:-1] + tables.step / 2:
        if th < 0:
            continue  # back-tilted: capacity is the full ladle, no surface at the lip
        cap, area = tables.lookup(float(th))
        reg = geometry.region(float(th), geometry.lip_level(float(th)))
        worst_cap = max(worst_cap, abs(cap - reg.volume))
        for limit in worst_area:
            if math.degrees(th) < limit:
                rel = abs(area - reg.surface_area) / reg.surface_area
                worst_area[limit] = max(worst_area[limit], rel)
    assert worst_cap < 1e-3
    assert worst_area[80.0] < 1e-4
    assert worst_area[84.0] < 1e-3
    with pytest.raises(ValueError, match="outside the ladle tables"):
        tables.lookup(math.radians(150))


def _true_head(geometry: LadleGeometry, theta: float, volume: float) -> float:
    return geometry.liquid(theta, volume).level - geometry.lip_level(theta)


def test_the_head_bound_lies_between_the_true_head_and_the_depth_and_grows_with_the_tilt(
        tables: LadleTables, geometry: LadleGeometry) -> None:
    """LadleTables.head_bound: never below the head the free surface really has over the lip (so
    it bounds only what is unphysical), never above the depth of the liquid held, non-decreasing
    in the tilt (so the flow at a held volume is), and the true head itself from the empty angle
    on, where the lip is the interior's lowest point."""
    empty = geometry.empty_angle
    assert math.degrees(empty) == pytest.approx(84.685, abs=1e-3)  # atan(depth / (r_top - r_bottom))
    assert geometry.capacity_below_lip(empty + 1e-6) < 1e-9 < geometry.capacity_below_lip(empty - 0.01)
    for volume in (0.05, 0.3, 1.0, 3.0, 8.0):
        thetas = [th for th in np.arange(math.radians(70.0), math.radians(110.0), math.radians(0.05)).tolist()
                  if tables.lookup(th)[0] < volume]
        bounds = [tables.head_bound(th, volume) for th in thetas]
        assert np.all(np.diff(bounds) >= -1e-9), volume
        for th, bound in zip(thetas[::7], bounds[::7], strict=True):
            true = _true_head(geometry, th, volume)
            depth = geometry.liquid(th, volume).level - geometry.level_range(th)[0]
            # the tables interpolate in the tilt (0.1 deg) and the volume (48 depths a row)
            assert true - 2e-3 <= bound <= depth + 2e-3, (volume, math.degrees(th))
            if th > empty + tables.step:
                assert bound == pytest.approx(true, abs=2e-3), (volume, math.degrees(th))


def test_eq_11_holds_unbounded_where_a_pour_runs(tables: LadleTables) -> None:
    """Below 80 deg the bound is above any head a pour has there (< 0.4 m, up to 4 m^3 above the
    lip): the paper's h = V_r / A_surf holds as written; it binds only towards the empty angle."""
    bound_at = []
    for deg in np.arange(5.0, 90.0, 0.5).tolist():
        section = tables.section(math.radians(deg))
        for v_r in (0.5, 2.0, 4.0):
            slab = v_r / section[1] if section[1] > 0.0 else math.inf
            h = head(tables, section[0] + v_r, section)
            if h < slab * (1.0 - 1e-9):
                bound_at.append(deg)
            elif deg < 80.0:
                assert h == pytest.approx(slab, rel=1e-12)
    assert min(bound_at) >= 80.0 and max(bound_at) == 89.5


def test_the_volumes_of_a_depth_row_are_the_regions(geometry: LadleGeometry) -> None:
    for deg in (-5.0, 0.0, 45.0, 84.6, 84.7, 88.0, 119.0):
        theta = math.radians(deg)
        lo, hi = geometry.level_range(theta)
        levels = np.linspace(lo - 0.1, hi + 0.1, 29)
        expected = [geometry.region(theta, level).volume for level in levels.tolist()]
        np.testing.assert_allclose(geometry.volumes_below(theta, levels), expected, rtol=1e-12, atol=1e-12)
