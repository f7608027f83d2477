"""One-cell versions of the 3x3 focal operators, called from fused kernels.

Each ``cell_*`` function returns the value the eager operator of :mod:`maplang.ops.focal`
computes at cell (r, c) of the array ``z``, with the same MV and map-edge rules and the same
operations in the same order (so results are bit-identical; tests/test_fused.py checks it):

* ``cell_slope(z, r, c, nr, nc, d)``, ``d = 8 h``; ``cell_aspect(z, r, c, nr, nc)``: Horn
  3x3 sums with PCRaster's interpolation of MV/off-map neighbours (``focal.horn_sums``);
* ``cell_grad(z, r, c, nr, nc, h, pr, pc)``: central difference toward offset (pr, pc),
  one-sided where one neighbour is missing, 0 where both are (gradx: (0, 1), grady: (-1, 0));
* ``cell_laplacian(z, r, c, nr, nc, h2)``: PCRaster's weighted second difference;

* ``cell_wsum(z, r, c, nr, nc, average)``: windowtotal/windowaverage of a 3-cell window,
  summed rows first as the separable eager kernel does;
* ``cell_wext(z, r, c, nr, nc, want_max)``: windowmaximum/windowminimum of a 3-cell window.

Reads reach two cells from (r, c) for slope/aspect (the interpolator), one for the others.
Slope, aspect, gradx/grady and laplacian are defined in :mod:`maplang.ops.focal`, whose
eager kernels call the same functions (one law each), and re-exported here.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..ops._kernel import is_mv, mv_of
from ..ops.focal import cell_aspect, cell_grad, cell_laplacian, cell_slope  # noqa: F401

__all__ = [
    "REACH",
    "cell_aspect",
    "cell_grad",
    "cell_laplacian",
    "cell_slope",
    "cell_wext",
    "cell_wsum",
]

#: how far (cells) each cell function reads from (r, c)
REACH = {"slope": 2, "aspect": 2, "grad": 1, "laplacian": 1, "wsum": 1, "wext": 1}


@njit(inline="always")
def cell_wsum(z, r, c, nr, nc, average):
    """windowtotal or windowaverage of the 3x3 window at (r, c), MV and off-map cells left out.

    Summed row by row, then the row totals, as the separable eager kernel does.

    Parameters
    ----------
    z : numpy.ndarray
        2-D float array (MV as NaN).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.
    average : bool
        The mean (windowaverage) rather than the total (windowtotal).

    Returns
    -------
    float
        The total or mean of the defined cells; NaN if none is defined.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.arange(9.0).reshape(3, 3); z[0, 0] = np.nan
    >>> cell_wsum(z, 1, 1, 3, 3, False), cell_wsum(z, 0, 0, 3, 3, True)
    (36.0, 2.6666666666666665)
    """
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
    """windowmaximum or windowminimum of the 3x3 window at (r, c), MV and off-map cells left out.

    Parameters
    ----------
    z : numpy.ndarray
        2-D array (float, int32 or uint8; MV by its dtype's rule).
    r, c : int
        The cell's row and column.
    nr, nc : int
        The array's shape.
    want_max : bool
        The maximum rather than the minimum.

    Returns
    -------
    scalar
        The extreme of the defined cells, of ``z``'s dtype; MV if none is defined.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.arange(9.0).reshape(3, 3); z[0, 0] = np.nan
    >>> cell_wext(z, 0, 0, 3, 3, True), cell_wext(z, 1, 1, 3, 3, False)
    (4.0, 1.0)
    """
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
