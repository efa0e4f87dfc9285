"""Ladle interior geometry: V_lad(theta), A_surf(theta), and the liquid's free surface
and centre of mass for a given volume (inputs of Eq. 6 and Eq. 11-15).

The interior is a frustum of a cone in the ladle frame (origin at the centre of
the inner bottom, z up the axis, x towards the pouring lip, y along the trunnion
axis). Tilting by theta about the trunnion axis lowers the lip: a body point
(x, z) sits at world height Z = -sin(theta) x + cos(theta) (z - h_trun) relative
to the trunnion. The liquid fills ``u = cos(theta) z - sin(theta) x < s``.

Integrals are semi-analytic: each horizontal slice of the frustum (a disc of
radius r(z)) is cut by the free surface along a chord, and the cut-off circular
segment has closed-form area and first moment; the remaining 1-D integral over z
is split at the kinks (where the chord leaves the disc) and done by
Gauss-Legendre quadrature, so results are accurate to ~1e-7 relative.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field
from functools import cache, cached_property

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.plant import LadleSpec, Plant
from ladle_twin_ros.core.validation import InputError, finite, in_range, non_negative, positive

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(64)
_SIN_EPS = 1e-12

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LiquidRegion:
    """Liquid below the plane u = level, in the ladle frame."""

    level: float  # s, m
    volume: float  # m^3
    com_x: float  # x_l, m (towards the lip)
    com_z: float  # y_l of the paper, m above the inner bottom
    surface_area: float  # free-surface area, m^2


# The ladle at one tilt, as the flow over the lip needs it (a plain tuple: the integrators make
# one per step): V_lad (m^3), A_surf (m^2), the free head (m: heads up to it are below
# LadleTables.head_bound whatever is held), theta (rad).
LipSection = tuple[float, float, float, float]

# Depths at which a tilt's liquid volumes are tabulated for LadleTables.head_bound: quadratic
# spacing, dense near the bottom where a little liquid lies in a thin wedge.
_DEPTH_FRACTIONS = np.linspace(0.0, 1.0, 48) ** 2
DepthRow = tuple[list[float], list[float]]  # volumes (m^3, increasing) held to each depth (m)


@dataclass(frozen=True)
class LadleTables:
    """V_lad and A_surf sampled on a uniform tilt grid, linearly interpolated, and the bound on
    the head over the lip (:meth:`head_bound`) from rows of volume by depth (a tilt's row is
    computed the first time a pour needs it)."""

    theta_min: float  # rad
    step: float  # rad
    capacity: FloatArray  # V_lad, m^3
    surface_area: FloatArray  # A_surf, m^2
    free_head: FloatArray  # m, see LipSection
    geometry: LadleGeometry = field(compare=False, repr=False)
    empty_row: DepthRow = field(compare=False, repr=False)  # at the empty angle
    _depth_rows: dict[int, DepthRow] = field(default_factory=dict, init=False, compare=False, repr=False)
    # the same rows as arrays for the compiled integrator (core.pour_kernel): volumes, depths, and
    # whether a tilt's row is computed yet
    row_volumes: FloatArray = field(init=False, compare=False, repr=False)
    row_depths: FloatArray = field(init=False, compare=False, repr=False)
    row_known: NDArray[np.bool_] = field(init=False, compare=False, repr=False)
    empty_volumes: FloatArray = field(init=False, compare=False, repr=False)  # empty_row's
    empty_depths: FloatArray = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        shape = (self.capacity.size, _DEPTH_FRACTIONS.size)
        object.__setattr__(self, "row_volumes", np.zeros(shape))
        object.__setattr__(self, "row_depths", np.zeros(shape))
        object.__setattr__(self, "row_known", np.zeros(self.capacity.size, dtype=np.bool_))
        object.__setattr__(self, "empty_volumes", np.array(self.empty_row[0], dtype=np.float64))
        object.__setattr__(self, "empty_depths", np.array(self.empty_row[1], dtype=np.float64))

    @property
    def theta(self) -> FloatArray:
        return self.theta_min + self.step * np.arange(self.capacity.size, dtype=np.float64)

    @property
    def theta_max(self) -> float:
        return self.theta_min + self.step * (self.capacity.size - 1)

    def lookup(self, theta: float) -> tuple[float, float]:
        """(V_lad, A_surf) at ``theta`` (rad), which must lie within the table."""
        pos = (theta - self.theta_min) / self.step
        last = self.capacity.size - 1
        if not 0.0 <= pos <= last:
            raise InputError(
                f"theta={math.degrees(theta):.3f} deg is outside the ladle tables "
                f"[{math.degrees(self.theta_min):.1f}, {math.degrees(self.theta_max):.1f}] deg"
            )
        i = min(int(pos), last - 1)
        f = pos - i
        cap, area = self.capacity, self.surface_area
        return (
            float(cap[i] + f * (cap[i + 1] - cap[i])),
            float(area[i] + f * (area[i + 1] - area[i])),
        )

    def section(self, theta: float) -> LipSection:
        """V_lad, A_surf and the free head at ``theta`` (rad, within the table)."""
        cap, area = self.lookup(theta)
        pos = (theta - self.theta_min) / self.step
        i = min(int(pos), self.capacity.size - 2)
        free = self.free_head
        return cap, area, float(free[i] + (pos - i) * (free[i + 1] - free[i])), theta

    def sections(self, theta: FloatArray) -> list[LipSection]:
        """:meth:`section` at each of ``theta`` (no range check: callers validate theta first)."""
        return [(cap, area, free, th) for cap, area, free, th in self.section_array(theta).tolist()]

    def section_array(self, theta: FloatArray) -> FloatArray:
        """:meth:`sections` as an array, a row per tilt: V_lad, A_surf, the free head, theta."""
        grid = self.theta
        theta = np.asarray(theta, dtype=np.float64)
        return np.column_stack([np.interp(theta, grid, values)
                                for values in (self.capacity, self.surface_area, self.free_head)] + [theta])

    def head_bound(self, theta: float, volume: float) -> float:
        """m: the most the free surface of ``volume`` held at ``theta`` can stand above the lip.

        The head over the lip grows with the tilt and never exceeds the depth of the liquid (its
        free surface above the interior's lowest point; from the empty angle on the lip is that
        point and the depth is the head). So the head is at most the depth at ``theta`` and, before
        the empty angle, at most the depth the liquid would have there. Non-decreasing in the tilt,
        as the head is (test_geometry checks both on the table)."""
        pos = (theta - self.theta_min) / self.step
        i = min(max(int(pos), 0), self.capacity.size - 2)
        rows = self._depth_rows
        below = _depth_of(rows.get(i) or self._depth_row(i), volume)
        above = _depth_of(rows.get(i + 1) or self._depth_row(i + 1), volume)
        depth = below + (pos - i) * (above - below)
        if theta < self.geometry.empty_angle:
            return min(depth, _depth_of(self.empty_row, volume))
        return depth

    def _depth_row(self, row: int) -> DepthRow:
        volumes, depths = self._depth_rows[row] = self.geometry.depth_row(self.theta_min + self.step * row)
        self.row_volumes[row], self.row_depths[row], self.row_known[row] = volumes, depths, True
        return self._depth_rows[row]

    def fill_row(self, row: int) -> None:
        """Compute the tilt's row of :meth:`head_bound` (the compiled integrator asks for those it
        meets that are not there yet)."""
        if not self.row_known[row]:
            self._depth_row(row)


def _depth_of(row: DepthRow, volume: float) -> float:
    """The depth to which ``volume`` fills, linear between the row's points (clamped at its ends)."""
    volumes, depths = row
    k = bisect.bisect_right(volumes, volume)
    if k <= 0:
        return depths[0]
    if k >= len(volumes):
        return depths[-1]
    v0, v1 = volumes[k - 1], volumes[k]
    return depths[k - 1] + (depths[k] - depths[k - 1]) * (volume - v0) / (v1 - v0)


class LadleGeometry:
    """Frustum interior of the ladle with its pouring lip on the rim at +x."""

    def __init__(self, spec: LadleSpec) -> None:
        self.spec = spec
        self.r_bottom = spec.bottom_radius
        self.r_top = spec.top_radius
        self.depth = spec.depth
        self.taper = (spec.top_radius - spec.bottom_radius) / spec.depth

    @cached_property
    def full_volume(self) -> float:
        """pi H / 3 (r_b^2 + r_b r_t + r_t^2)."""
        rb, rt = self.r_bottom, self.r_top
        return math.pi * self.depth / 3.0 * (rb * rb + rb * rt + rt * rt)

    @cached_property
    def empty_angle(self) -> float:
        """rad: the tilt at which the wall below the lip turns horizontal and the ladle holds
        nothing below the lip any more (the lip level with the bottom's rim)."""
        return math.atan2(self.depth, self.r_top - self.r_bottom)

    def depth_row(self, theta: float) -> DepthRow:
        """The volumes held at ``theta`` to depths from 0 to the whole interior's (quadratically
        spaced), the depth measured from the interior's lowest point."""
        lo, hi = self.level_range(theta)
        depth = _DEPTH_FRACTIONS * (hi - lo)
        return np.maximum.accumulate(self.volumes_below(theta, lo + depth)).tolist(), depth.tolist()

    def volumes_below(self, theta: float, levels: FloatArray) -> FloatArray:
        """:meth:`region`'s volume below each of ``levels`` at once."""
        c, s = math.cos(theta), abs(math.sin(theta))
        if s < _SIN_EPS:
            return np.array([self._upright_region(c, level).volume for level in levels.tolist()])
        w, seg, _, _ = self._stacked(np.array([c]), np.array([s]), levels)
        return np.asarray((w * seg).sum(axis=(1, 2)), dtype=np.float64)

    def regions(self, theta: FloatArray, levels: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`region`'s volume and surface area at each (tilt, level) pair at once."""
        volume, area = np.empty(theta.size), np.empty(theta.size)
        c, s = np.cos(theta), np.abs(np.sin(theta))
        upright = s < _SIN_EPS
        for i in np.flatnonzero(upright).tolist():
            reg = self.region(float(theta[i]), float(levels[i]))
            volume[i], area[i] = reg.volume, reg.surface_area
        tilted = ~upright
        s = s[tilted]
        w, seg, inside, root = self._stacked(c[tilted], s, levels[tilted])
        volume[tilted] = (w * seg).sum(axis=(1, 2))
        area[tilted] = (w * np.where(inside, 2.0 * root, 0.0)).sum(axis=(1, 2)) / s
        return volume, area

    def _stacked(self, c: FloatArray, s: FloatArray,
                 levels: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
        """:meth:`region`'s quadrature below each of ``levels`` (cos and |sin| of the tilt, each
        one value or one per level, s > 0): its weights, the segment areas at the nodes, whether
        the chord lies inside the wall and its half length, a row per level and the segments
        between the kinks stacked (an empty one weighs nothing)."""
        rb, k, depth = self.r_bottom, self.taper, self.depth
        cuts = [np.zeros_like(levels), np.full_like(levels, depth)]
        for denom, num in ((c - k * s, levels + s * rb), (c + k * s, levels - s * rb)):
            crosses = np.abs(denom) > 1e-15
            cuts.append(np.where(crosses, np.clip(num / np.where(crosses, denom, 1.0), 0.0, depth), 0.0))
        bounds = np.sort(np.stack(cuts, axis=1), axis=1)
        half = 0.5 * (bounds[:, 1:] - bounds[:, :-1])[:, :, None]
        z = bounds[:, :-1, None] + half * (_GL_NODES + 1.0)
        r = rb + k * z
        a = (c[:, None, None] * z - levels[:, None, None]) / s[:, None, None]
        inside = np.abs(a) < r
        ac = np.clip(a, -r, r)
        root = np.sqrt(np.maximum(r * r - ac * ac, 0.0))
        seg = np.where(a <= -r, math.pi * r * r, np.where(inside, r * r * np.arccos(ac / r) - ac * root, 0.0))
        return half * _GL_WEIGHTS, np.asarray(seg, dtype=np.float64), inside, root

    def lip_level(self, theta: float) -> float:
        """Level s of the plane through the lip point (r_top, 0, depth)."""
        return math.cos(theta) * self.depth - math.sin(theta) * self.r_top

    def level_range(self, theta: float) -> tuple[float, float]:
        """Lowest and highest level u over the interior (both extremes lie on the rims)."""
        c, s = math.cos(theta), abs(math.sin(theta))
        ends = [c * 0.0 - s * self.r_bottom, c * self.depth - s * self.r_top,
                c * 0.0 + s * self.r_bottom, c * self.depth + s * self.r_top]
        return min(ends), max(ends)

    def region(self, theta: float, level: float) -> LiquidRegion:
        """Volume, centre of mass and free-surface area of the liquid below ``level``."""
        theta = finite("theta", theta)
        level = finite("level", level)
        c, s = math.cos(theta), math.sin(theta)
        if abs(s) < _SIN_EPS:
            return self._upright_region(c, level)
        sign = 1.0 if s > 0 else -1.0
        s = abs(s)
        rb, k, depth = self.r_bottom, self.taper, self.depth
        cuts = [0.0, depth]
        # Where the chord x = a(z) = (c z - level) / s touches the rim x = +-r(z).
        for denom, num in ((c - k * s, level + s * rb), (c + k * s, level - s * rb)):
            if abs(denom) > 1e-15:
                z_cut = num / denom
                if 0.0 < z_cut < depth:
                    cuts.append(z_cut)
        cuts.sort()
        volume = mom_x = mom_z = chord_int = 0.0
        for z0, z1 in itertools.pairwise(cuts):
            if z1 - z0 < 1e-15:
                continue
            half = 0.5 * (z1 - z0)
            z = z0 + half * (_GL_NODES + 1.0)
            w = half * _GL_WEIGHTS
            r = rb + k * z
            a = (c * z - level) / s
            inside = np.abs(a) < r
            ac = np.clip(a, -r, r)
            root = np.sqrt(np.maximum(r * r - ac * ac, 0.0))
            seg = np.where(a <= -r, math.pi * r * r,
                           np.where(inside, r * r * np.arccos(ac / r) - ac * root, 0.0))
            volume += float(w @ seg)
            mom_z += float(w @ (seg * z))
            mom_x += float(w @ np.where(inside, (2.0 / 3.0) * root**3, 0.0))
            chord_int += float(w @ np.where(inside, 2.0 * root, 0.0))
        if volume <= 0.0:
            return LiquidRegion(level, 0.0, 0.0, 0.0, chord_int / s)
        return LiquidRegion(level, volume, sign * mom_x / volume, mom_z / volume, chord_int / s)

    def _upright_region(self, c: float, level: float) -> LiquidRegion:
        # Plane perpendicular to the axis (theta = 0 within the model's tilt range, c > 0):
        # the liquid fills the frustum up to height z_raw, the free surface a disc.
        z_raw = level / c
        zl = min(max(z_raw, 0.0), self.depth)
        rb, k = self.r_bottom, self.taper
        # V(z) = pi (rb^2 z + rb k z^2 + k^2 z^3 / 3) and its first moment about z = 0.
        volume = math.pi * (rb * rb * zl + rb * k * zl**2 + k * k * zl**3 / 3.0)
        moment = math.pi * (rb * rb * zl**2 / 2.0 + 2.0 * rb * k * zl**3 / 3.0 + k * k * zl**4 / 4.0)
        area = math.pi * (rb + k * zl) ** 2 if 0.0 < z_raw <= self.depth * (1 + 1e-12) else 0.0
        com_z = moment / volume if volume > 0 else 0.0
        return LiquidRegion(level, volume, 0.0, com_z, area)

    def capacity_below_lip(self, theta: float) -> float:
        """V_lad(theta): liquid volume the ladle holds before it pours over the lip."""
        return self.region(theta, self.lip_level(theta)).volume

    def lip_surface_area(self, theta: float) -> float:
        """A_surf(theta): area of the liquid surface in the horizontal plane through the lip."""
        return self.region(theta, self.lip_level(theta)).surface_area

    def liquid(self, theta: float, volume: float, level_guess: float | None = None) -> LiquidRegion:
        """Free surface and centre of mass of ``volume`` of liquid at tilt ``theta``.

        Volumes above the capacity below the lip are treated as filling the
        ladle above the lip (the stream over the lip is not part of the ladle's
        liquid); callers pass the liquid actually held.
        """
        volume = non_negative("volume", volume)
        if volume > self.full_volume * (1.0 + 1e-9):
            raise InputError(
                f"volume={volume:.4f} m^3 exceeds the ladle's interior {self.full_volume:.4f} m^3"
            )
        lo, hi = self.level_range(finite("theta", theta))
        if volume == 0.0:
            return LiquidRegion(lo, 0.0, 0.0, 0.0, 0.0)
        if abs(math.sin(theta)) < _SIN_EPS:
            return self._upright_region(math.cos(theta), self._upright_level(volume) * math.cos(theta))
        # Safeguarded Newton on V(level) - volume; dV/dlevel = surface area.
        level = level_guess if level_guess is not None and lo < level_guess < hi else 0.5 * (lo + hi)
        for _ in range(100):
            reg = self.region(theta, level)
            err = reg.volume - volume
            if abs(err) <= 1e-10 * self.full_volume:
                return reg
            if err > 0:
                hi = level
            else:
                lo = level
            step = err / reg.surface_area if reg.surface_area > 0 else math.inf
            candidate = level - step
            level = candidate if lo < candidate < hi else 0.5 * (lo + hi)
        raise RuntimeError(f"free-surface level did not converge (theta={theta}, volume={volume})")

    def _upright_level(self, volume: float) -> float:
        lo, hi = 0.0, self.depth
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self._upright_region(1.0, mid).volume < volume:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def tables(self, theta_min: float, theta_max: float, step: float) -> LadleTables:
        """V_lad and A_surf on a uniform grid from ``theta_min`` to ``theta_max`` (rad)."""
        positive("step", step)
        if not theta_min < theta_max:
            raise InputError(f"theta_min ({theta_min}) must be < theta_max ({theta_max})")
        in_range("theta_min", theta_min, -math.pi / 2, math.pi)
        in_range("theta_max", theta_max, -math.pi / 2, math.pi)
        n = math.ceil((theta_max - theta_min) / step - 1e-9) + 1
        grid = theta_min + step * np.arange(n, dtype=np.float64)
        lips = np.array([self.lip_level(th) for th in grid.tolist()])
        # every tilt at once: 1301 calls of region() cost each process that builds the tables 0.2 s
        capacity, area = self.regions(grid, lips)
        # the lip above the interior's lowest point: 0 from the empty angle on
        lip_height = lips - np.array([self.level_range(th)[0] for th in grid.tolist()])
        # the head bound is the lesser of a depth at least the lip's height and, before the empty
        # angle, the depth there of at least what the lip holds (the bound grows with the volume)
        empty_row = self.depth_row(self.empty_angle)
        at_empty = np.interp(capacity, empty_row[0], empty_row[1])
        free_head = np.where(grid < self.empty_angle, np.minimum(lip_height, at_empty), lip_height)
        return LadleTables(theta_min, step, capacity, area, np.maximum(free_head, 0.0), self, empty_row)


TABLE_STEP = math.radians(0.1)


@cache
def _tables_for(plant: Plant) -> LadleTables:
    return LadleGeometry(plant.ladle).tables(plant.crane.min_tilt, plant.crane.max_tilt, TABLE_STEP)


def tables_for(plant: Plant) -> LadleTables:
    """The plant's V_lad / A_surf tables at 0.1 deg (cached per plant)."""
    return _tables_for(plant)


def charge_capacity(plant: Plant) -> float:
    """The most hot metal (kg) the plant's ladle holds upright: a charge weighs (0, this]."""
    return float(tables_for(plant).capacity[0]) * plant.hm_density
