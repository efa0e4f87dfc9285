"""Eq. 12 integrated along a whole tilt grid in compiled code: the offline pour's inner loop.

The steps are :func:`ladle_twin_ros.core.flow.pour_step`'s (the midpoint rule, the head over the
lip bounded as :func:`~ladle_twin_ros.core.flow.head` bounds it, Eq. 11, 14, 15), written once more
in C (``pour_kernel.c``, built with the package into the extension ``_pour_kernel`` and called
through ctypes) because a calibration integrates a charge's 30 000 steps some 25 times: in Python
that is 2 s a charge, compiled a few ms. Loading it costs a millisecond, where a JIT compiler
costs most of a second in every process that fits a charge. The streaming flow of the nodes keeps
the Python steps; test_pour_kernel holds the two equal.

:meth:`LadleTables.head_bound` computes a tilt's row of depths the first time a pour needs it;
the kernel cannot, so it stops at a step that needs a row not there yet, says which, and is called
again from that step once the row is computed (:func:`integrate_volume`).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from importlib.util import find_spec

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.flow import NO_SURFACE
from ladle_twin_ros.core.ladle_geometry import LadleTables

FloatArray = NDArray[np.float64]
_EXTENSION = "ladle_twin_ros.core._pour_kernel"


def _load() -> Callable[..., int]:
    spec = find_spec(_EXTENSION)
    if spec is None or spec.origin is None:
        raise ImportError(f"{_EXTENSION} is not built: install the package (`make setup`, `pip install -e .` "
                          "or `colcon build`), which compiles core/pour_kernel.c")
    kernel = ctypes.CDLL(spec.origin).integrate_volume
    f64, i64 = ctypes.c_double, ctypes.c_int64
    ptr = ctypes.c_void_p
    kernel.restype = i64
    kernel.argtypes = [ptr, i64, i64, ptr, ptr, ptr, ptr, f64, f64, ptr, ptr, ptr, i64, i64, ptr, ptr, i64,
                       f64, f64, f64, f64, ctypes.POINTER(i64)]
    return kernel


_KERNEL = _load()


def integrate_volume(tables: LadleTables, initial_volume: float, steps: FloatArray, at: FloatArray,
                     mid: FloatArray, c_at: FloatArray, lip_radius: float, gravity: float) -> FloatArray:
    """The volume held at each grid point (m^3) from ``initial_volume``: :func:`~ladle_twin_ros.
    core.flow.pour_step` over each of ``steps`` (s), with ``at`` the (capacity, area, free head,
    tilt) of :meth:`LadleTables.sections` at the grid's points (n + 1 rows), ``mid`` at the steps'
    middles (n rows), ``c_at`` each step's c."""
    n = steps.size
    if at.shape != (n + 1, 4) or mid.shape != (n, 4) or c_at.shape != (n,):
        raise ValueError(f"integrate_volume: {n} steps need at {(n + 1, 4)}, mid {(n, 4)} and c_at {(n,)}; "
                         f"got {at.shape}, {mid.shape}, {c_at.shape}")
    volume = np.empty(n + 1)
    volume[0] = initial_volume
    # held here, so that no copy made for C order is freed while the kernel reads it
    arrays = [np.ascontiguousarray(a, dtype=np.float64)
              for a in (steps, at, mid, c_at, tables.empty_volumes, tables.empty_depths)]
    data = [a.ctypes.data for a in arrays]
    # the rows of depths are filled in place (fill_row) between calls, so their addresses hold
    rows_v, rows_d, known = tables.row_volumes, tables.row_depths, tables.row_known.view(np.uint8)
    assert rows_v.flags.c_contiguous and rows_d.flags.c_contiguous and known.flags.c_contiguous
    need = ctypes.c_int64(-1)
    first, sqrt_2g = 0, math.sqrt(2.0 * gravity)
    while True:
        first = _KERNEL(volume.ctypes.data, first, n, *data[:4], lip_radius, sqrt_2g, rows_v.ctypes.data,
                        rows_d.ctypes.data, known.ctypes.data, *rows_v.shape, *data[4:],
                        tables.empty_volumes.size, tables.theta_min, tables.step, tables.geometry.empty_angle,
                        NO_SURFACE, ctypes.byref(need))
        if need.value < 0:
            return volume
        tables.fill_row(need.value)
