"""Eq. 12 integrated along a whole tilt grid in compiled code: the offline pour's inner loop.

The steps are :func:`ladle_twin_ros.core.flow.pour_step`'s (the midpoint rule, the head over the
lip bounded as :func:`~ladle_twin_ros.core.flow.head` bounds it, Eq. 11, 14, 15), written once more
for numba because a calibration integrates a charge's 30 000 steps some 25 times: in Python that
is 2 s a charge, compiled a few ms. The streaming flow of the nodes keeps the Python steps;
test_pour_kernel holds the two equal.

:meth:`LadleTables.head_bound` computes a tilt's row of depths the first time a pour needs it;
the kernel cannot, so it stops at a step that needs a row not there yet, says which, and is called
again from that step once the row is computed (:func:`integrate_volume`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ladle_twin_ros.core.ladle_geometry import LadleTables

FloatArray = NDArray[np.float64]
_NO_SURFACE = 1e-12  # core.flow's: an area at most this is none


@njit(cache=True)
def _q(head: float, c: float, lip_radius: float, sqrt_2g: float) -> float:  # pragma: no cover (compiled)
    h = head if head < lip_radius else lip_radius
    return (4.0 / 3.0) * c * math.sqrt(h * (2.0 * lip_radius - h)) * sqrt_2g * head * math.sqrt(head)


@njit(cache=True)
def _depth_of(volumes: FloatArray, depths: FloatArray, volume: float) -> float:  # pragma: no cover
    lo, hi = 0, volumes.size  # bisect_right
    while lo < hi:
        mid = (lo + hi) // 2
        if volume < volumes[mid]:
            hi = mid
        else:
            lo = mid + 1
    if lo <= 0:
        return float(depths[0])
    if lo >= volumes.size:
        return float(depths[volumes.size - 1])
    v0, v1 = volumes[lo - 1], volumes[lo]
    return float(depths[lo - 1] + (depths[lo] - depths[lo - 1]) * (volume - v0) / (v1 - v0))


@njit(cache=True)
def _head(volume: float, capacity: float, area: float, free_head: float, theta: float,
          row_volumes: FloatArray, row_depths: FloatArray, row_known: NDArray[np.bool_],
          empty_volumes: FloatArray, empty_depths: FloatArray, theta_min: float, theta_step: float,
          empty_angle: float) -> tuple[float, int]:  # pragma: no cover (compiled)
    """(head, -1), or (0, the row of depths it needs first)."""
    v_r = volume - capacity
    if v_r <= 0.0:
        return 0.0, -1
    slab = v_r / area if area > _NO_SURFACE else math.inf
    if slab <= free_head:
        return slab, -1
    pos = (theta - theta_min) / theta_step
    i = min(max(int(pos), 0), row_known.size - 2)
    if not row_known[i]:
        return 0.0, i
    if not row_known[i + 1]:
        return 0.0, i + 1
    below = _depth_of(row_volumes[i], row_depths[i], volume)
    above = _depth_of(row_volumes[i + 1], row_depths[i + 1], volume)
    bound = below + (pos - i) * (above - below)
    if theta < empty_angle:
        at_empty = _depth_of(empty_volumes, empty_depths, volume)
        bound = at_empty if at_empty < bound else bound
    return (slab if slab < bound else bound), -1


@njit(cache=True)
def _integrate(volume: FloatArray, first: int, steps: FloatArray, at: FloatArray, mid: FloatArray,
               c_at: FloatArray, lip_radius: float, sqrt_2g: float, row_volumes: FloatArray,
               row_depths: FloatArray, row_known: NDArray[np.bool_], empty_volumes: FloatArray,
               empty_depths: FloatArray, theta_min: float, theta_step: float,
               empty_angle: float) -> tuple[int, int]:  # pragma: no cover (compiled)
    """``volume[k + 1]`` from ``volume[k]`` for k from ``first`` on; ``at``/``mid``: (capacity,
    area, free head, tilt) rows at the grid's points and steps' middles. Returns (n, -1) when
    done, or (k, row) at the step k that needs that row of depths."""
    rows = (row_volumes, row_depths, row_known, empty_volumes, empty_depths, theta_min, theta_step,
            empty_angle)
    for k in range(first, steps.size):
        v = volume[k]
        dt, c = steps[k], c_at[k]
        above_end = v - at[k + 1, 0]
        poured = 0.0
        if above_end > 0.0:
            half = 0.0
            outrun = False
            if v > at[k, 0]:
                h, need = _head(v, at[k, 0], at[k, 1], at[k, 2], at[k, 3], *rows)
                if need >= 0:
                    return k, need
                half = _q(h, c, lip_radius, sqrt_2g) * 0.5 * dt
                if not half < v - at[k, 0]:  # a stream that outruns the step: all above goes
                    poured = above_end
                    outrun = True
            if not outrun and v - half > mid[k, 0]:
                h, need = _head(v - half, mid[k, 0], mid[k, 1], mid[k, 2], mid[k, 3], *rows)
                if need >= 0:
                    return k, need
                poured = _q(h, c, lip_radius, sqrt_2g) * dt
                poured = poured if poured < above_end else above_end
        volume[k + 1] = v - poured
    return steps.size, -1


def integrate_volume(tables: LadleTables, initial_volume: float, steps: FloatArray, at: FloatArray,
                     mid: FloatArray, c_at: FloatArray, lip_radius: float, gravity: float) -> FloatArray:
    """The volume held at each grid point (m^3) from ``initial_volume``: :func:`~ladle_twin_ros.
    core.flow.pour_step` over each of ``steps`` (s), with ``at`` the (capacity, area, free head,
    tilt) of :meth:`LadleTables.sections` at the grid's points (n + 1 rows), ``mid`` at the steps'
    middles (n rows), ``c_at`` each step's c."""
    volume = np.empty(steps.size + 1)
    volume[0] = initial_volume
    first, sqrt_2g = 0, math.sqrt(2.0 * gravity)
    while True:
        first, need = _integrate(volume, first, steps, at, mid, c_at, lip_radius, sqrt_2g,
                                 tables.row_volumes, tables.row_depths, tables.row_known,
                                 tables.empty_volumes, tables.empty_depths, tables.theta_min, tables.step,
                                 tables.geometry.empty_angle)
        if need < 0:
            return volume
        tables.fill_row(need)
