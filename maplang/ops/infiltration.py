"""Infiltration with run-on: rain in excess of a cell's infiltration capacity flows downslope.

``routeexcess(ldd, supply, capacity)`` is the runoff-routing step TRIGRS performs with
TopoIndex's flow lists, done here on a PCRaster local drain direction map (D8). Visiting cells
from the sources down the network (topological order of the ldd)::

    available = supply + run-on from upstream neighbours
    infiltration = min(available, capacity)
    runoff = available - infiltration          (passed whole to the downstream cell)

Rates per unit horizontal area (m/s): with equal cell areas the volumes balance exactly
(``sum(supply) = sum(infiltration) + runoff leaving at pits/outlets``). This is PCRaster's
``accuthresholdflux``/``accuthresholdstate`` pair with material = supply and threshold =
capacity, returned together. We differ from TRIGRS in the routing only: TopoIndex splits a
cell's runoff among several downslope neighbours by weights; an ldd sends it all to one.
MV cells in any input neither infiltrate nor pass water (runoff draining into them is lost at
that point and reported in ``outflow``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..field import Field, ValueScale

__all__ = ["routeexcess"]

# PCRaster ldd codes -> (drow, dcol); 5 = pit
_DR = np.array([0, 1, 1, 1, 0, 0, 0, -1, -1, -1], dtype=np.int64)
_DC = np.array([0, -1, 0, 1, -1, 0, 1, -1, 0, 1], dtype=np.int64)


@njit(cache=True)
def _routeexcess_kernel(ldd, supply, capacity, dr, dc, infil, runoff, runon, outflow):
    ny, nx = ldd.shape
    n = ny * nx
    indeg = np.zeros(n, dtype=np.int64)
    down = np.full(n, -1, dtype=np.int64)
    valid = np.zeros(n, dtype=np.bool_)
    for i in range(ny):
        for j in range(nx):
            k = i * nx + j
            code = ldd[i, j]
            ok = (
                code >= 1 and code <= 9 and not (np.isnan(supply[i, j]) or np.isnan(capacity[i, j]))
            )
            valid[k] = ok
            runon[i, j] = 0.0
            if not ok:
                infil[i, j] = np.nan
                runoff[i, j] = np.nan
                continue
            if code != 5:
                ii = i + dr[code]
                jj = j + dc[code]
                if 0 <= ii < ny and 0 <= jj < nx:
                    down[k] = ii * nx + jj
    for k in range(n):
        if valid[k] and down[k] >= 0:
            if valid[down[k]]:
                indeg[down[k]] += 1
    queue = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    for k in range(n):
        if valid[k] and indeg[k] == 0:
            queue[tail] = k
            tail += 1
    lost = 0.0
    while head < tail:
        k = queue[head]
        head += 1
        i = k // nx
        j = k % nx
        avail = supply[i, j] + runon[i, j]
        cap = capacity[i, j]
        f = avail if avail < cap else cap
        if f < 0.0:
            f = 0.0
        infil[i, j] = f
        r = avail - f
        runoff[i, j] = r
        d = down[k]
        if d >= 0 and valid[d]:
            runon[d // nx, d % nx] += r
            indeg[d] -= 1
            if indeg[d] == 0:
                queue[tail] = d
                tail += 1
        else:
            lost += r
    outflow[0] = lost
    return tail


def routeexcess(ldd: Field, supply, capacity):
    """Route rain in excess of infiltration capacity down an ldd (see module doc).

    Parameters
    ----------
    ldd : Field
        Ldd (must be free of cycles).
    supply : Field or float
        Rain plus any exfiltration, m/s.
    capacity : Field or float
        Infiltration capacity, m/s (e.g. K_s; 0 where the water table is at the surface).

    Returns
    -------
    (Field, Field, Field, float)
        ``(infiltration, runoff, runon, outflow)``: three scalar Fields (m/s) and the total
        runoff rate leaving the map at pits, edges or MV cells (m/s x cells). Raises
        ValueError when the ldd has a cycle.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, lddcreate
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
    >>> inf, runoff, runon, out = routeexcess(lddcreate(dem), 2e-6, 1e-6)
    >>> runoff.values  # each cell passes on 1e-6 m/s more than it received
    array([[1.e-06, 2.e-06, 3.e-06]])
    """
    if not isinstance(ldd, Field) or ldd.scale is not ValueScale.LDD:
        raise TypeError("routeexcess: ldd must be a Field of ldd scale")
    grid = ldd.grid

    def arr(x, name):
        if isinstance(x, Field):
            grid.check_same(x.grid, name)
            return np.ascontiguousarray(x.values, dtype=np.float64)
        return np.full(grid.shape, float(x))

    sup = arr(supply, "supply")
    cap = arr(capacity, "capacity")
    if np.any(cap[~np.isnan(cap)] < 0):
        raise ValueError("routeexcess: capacity must be >= 0")
    infil = np.full(grid.shape, np.nan)
    runoff = np.full(grid.shape, np.nan)
    runon = np.zeros(grid.shape)
    outflow = np.zeros(1)
    done = _routeexcess_kernel(
        np.ascontiguousarray(ldd.values), sup, cap, _DR, _DC, infil, runoff, runon, outflow
    )
    nvalid = int(np.count_nonzero(~np.isnan(infil)))
    if done != nvalid:
        raise ValueError("routeexcess: the ldd has a cycle (not a valid drainage network)")
    runon[np.isnan(infil)] = np.nan
    mk = lambda a: Field(a, grid, ValueScale.SCALAR)  # noqa: E731
    return mk(infil), mk(runoff), mk(runon), float(outflow[0])
