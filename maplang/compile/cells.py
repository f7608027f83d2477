"""One-cell versions of the 3x3 focal operators, called from fused kernels.

Each ``cell_*`` function returns the value the eager operator of :mod:`maplang.ops.focal`
computes at cell (r, c) of the array ``z``, with the same MV and map-edge rules and the same
operations in the same order (so results are bit-identical; tests/test_fused.py checks it):

* ``cell_slope(z, r, c, nr, nc, d)``, ``d = 8 h``; ``cell_aspect(z, r, c, nr, nc)``: Horn
  3x3 sums with PCRaster's interpolation of MV/off-map neighbours (``focal._horn_filled``);
* ``cell_grad(z, r, c, nr, nc, h, pr, pc)``: central difference toward offset (pr, pc),
  one-sided where one neighbour is missing, 0 where both are (gradx: (0, 1), grady: (-1, 0));
* ``cell_laplacian(z, r, c, nr, nc, h2)``: PCRaster's weighted second difference;
* ``cell_wsum(z, r, c, nr, nc, average)``: windowtotal/windowaverage of a 3-cell window,
  summed rows first as the separable eager kernel does;
* ``cell_wext(z, r, c, nr, nc, want_max)``: windowmaximum/windowminimum of a 3-cell window.

Reads reach two cells from (r, c) for slope/aspect (the interpolator), one for the others.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..ops._kernel import is_mv, mv_of
from ..ops.focal import _horn_filled, cell_grad, cell_laplacian  # noqa: F401 - one law

REACH = {"slope": 2, "aspect": 2, "grad": 1, "laplacian": 1, "wsum": 1, "wext": 1}


@njit(inline="always")
def _horn(z, r, c, nr, nc):
    we = sn = np.nan
    if 0 < r < nr - 1 and 0 < c < nc - 1:
        we = (z[r - 1, c - 1] + 2.0 * z[r, c - 1] + z[r + 1, c - 1]) - (
            z[r - 1, c + 1] + 2.0 * z[r, c + 1] + z[r + 1, c + 1]
        )
        sn = (z[r + 1, c - 1] + 2.0 * z[r + 1, c] + z[r + 1, c + 1]) - (
            z[r - 1, c - 1] + 2.0 * z[r - 1, c] + z[r - 1, c + 1]
        )
    if not (we == we and sn == sn):
        we, sn = _horn_filled(z, r, c, nr, nc)
    return we, sn


@njit(inline="always")
def cell_slope(z, r, c, nr, nc, d):
    if z[r, c] != z[r, c]:
        return np.nan
    we, sn = _horn(z, r, c, nr, nc)
    gx = we / d
    gy = sn / d
    return math.sqrt(gx * gx + gy * gy)


@njit(inline="always")
def cell_aspect(z, r, c, nr, nc):
    if z[r, c] != z[r, c]:
        return np.nan
    we, sn = _horn(z, r, c, nr, nc)
    if we == 0.0 and sn == 0.0:
        return -1.0
    a = math.atan2(we, sn)
    if a < 0.0:
        a += 2.0 * math.pi
    deg = a * (180.0 / math.pi)
    if deg >= 360.0:
        deg -= 360.0
    return deg


@njit(inline="always")
def cell_wsum(z, r, c, nr, nc, average):
    t = 0.0
    w = 0.0
    for rr in range(max(0, r - 1), min(nr, r + 2)):
        rt = 0.0
        rw = 0.0
        for cc in range(max(0, c - 1), min(nc, c + 2)):
            v = z[rr, cc]
            ok = v == v
            rt += 1.0 * v if ok else 0.0
            rw += 1.0 if ok else 0.0
        t += 1.0 * rt
        w += 1.0 * rw
    if w > 0.0:
        return t / w if average else t
    return np.nan


@njit(inline="always")
def _row_extreme(z, rr, c, nc, want_max):
    best = mv_of(z[rr, c])
    found = False
    for cc in range(max(0, c - 1), min(nc, c + 2)):
        v = z[rr, cc]
        if is_mv(v):
            continue
        if not found or (v > best if want_max else v < best):
            best = v
            found = True
    return best


@njit(inline="always")
def cell_wext(z, r, c, nr, nc, want_max):
    b = _row_extreme(z, r, c, nc, want_max)
    for rr in range(max(0, r - 1), min(nr, r + 2)):
        if rr == r:
            continue
        v = _row_extreme(z, rr, c, nc, want_max)
        if is_mv(v):
            continue
        if is_mv(b) or (v > b if want_max else v < b):
            b = v
    return b
