"""Flow operators on local drain direction (ldd) networks, with PCRaster names and semantics.

Ldd codes are PCRaster's, laid out like a numeric keypad; row 0 is the northern edge, so code
8 points to the row above::

    7 8 9        NW  N  NE
    4 5 6         W pit E
    1 2 3        SW  S  SE

* ``lddcreate(dem, outflowdepth, corevolume, corearea, catchmentprecipitation)``: D8 ldd with
  pits removed (see its docstring for the exact rules and where maplang differs);
* ``accuflux(ldd, material)``: material accumulated downstream, the cell's own included;
* ``upstream(ldd, material)``: sum of material over the cells that drain directly into a cell;
* ``downstream(ldd, expr)``: value of the downstream cell (a pit keeps its own value);
* ``lddcheck(ldd)`` (maplang, not PCRaster): raise :class:`UnsoundLddError` unless every
  non-MV cell drains, through non-MV cells, to a pit. ``ldd()`` conversion does not repair an
  ldd and maplang has no ``lddrepair``; ``accuflux`` runs the same check.

The rules follow PCRaster's manual pages and its C sources
(``calc/lddm.c``, ``calc/pitrem.c``, ``calc/doaccu.c``, ``calc/upstream.c``,
``calc/dwnstrm.c``). Kernels are Numba ``@njit(cache=True)``; ``accuflux`` visits cells in
topological order (in-degree counting and a queue, no recursion), the local ``upstream`` /
``downstream`` kernels run rows in parallel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..errors import InputError
from ..field import Field, ValueScale
from ._checks import field_arg
from ._kernel import is_mv, mv_of

__all__ = [
    "lddcreate",
    "accuflux",
    "upstream",
    "downstream",
    "lddcheck",
    "UnsoundLddError",
]

S, L = ValueScale.SCALAR, ValueScale.LDD
PIT = 5
LDD_MV = 255

# row / column offset of the downstream cell by ldd code (index 0 unused, 5 = pit)
_DR = np.array([0, 1, 1, 1, 0, 0, 0, -1, -1, -1], dtype=np.int64)
_DC = np.array([0, -1, 0, 1, -1, 0, 1, -1, 0, 1], dtype=np.int64)
# neighbour visiting order, PCRaster's FOR_ALL_LDD_NBS: codes 1..9 without 5
_NB = np.array([1, 2, 3, 4, 6, 7, 8, 9], dtype=np.int64)
# forward neighbours (E, SW, S, SE): each unordered pair of cells once
_EDGE_DR = np.array([0, 1, 1, 1], dtype=np.int64)
_EDGE_DC = np.array([1, -1, 0, 1], dtype=np.int64)
_COMPASS = {1: "SW", 2: "S", 3: "SE", 4: "W", 6: "E", 7: "NW", 8: "N", 9: "NE"}

# lddcreate's threshold defaults (PCRaster manual examples use "very large" values)
_INF_THRESHOLD = 1e31


class UnsoundLddError(InputError):
    """An ldd Field does not drain every cell to a pit (cycle, or flow off the map / into MV).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, accuflux, ldd
    >>> cycle = ldd(Field.from_numpy(np.array([[6, 4]]), like=Grid.from_origin(0, 10, 10, (1, 2))))
    >>> accuflux(cycle, 1.0)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.ops.flow.UnsoundLddError: accuflux: unsound ldd: cell (row 0, col 0) with code 6 (E) \
lies on a drainage cycle of 2 cells; ...
    """


# ---------------------------------------------------------------------------------------------
# argument checks
# ---------------------------------------------------------------------------------------------
_field = field_arg


def _ldd_arg(x, op: str) -> Field:
    return _field(x, op, "ldd", (L,), " (convert with ldd(x), or build one with lddcreate)")


def _scalar_arg(x, op: str, name: str, grid) -> np.ndarray:
    """Storage of a scalar Field on ``grid``, or a full array for a Python number."""
    if isinstance(x, Field):
        _field(x, op, name, (S,))
        grid.check_same(x.grid, f"{op} ldd and {name}")
        return x._data
    if isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool):
        v = float(x)
        if not math.isfinite(v):
            raise ValueError(f"{op}: {name} must be finite, got {x!r}")
        return np.full(grid.shape, v)
    raise TypeError(f"{op}: {name} must be a scalar Field or a number, got {type(x).__name__}")


def _cell_sides(grid, op: str) -> tuple[float, float]:
    t = grid.transform
    if t.b != 0 or t.d != 0:
        raise ValueError(f"{op}: grid {grid} is rotated; flow directions need a north-up grid")
    return grid.cellsize_x, grid.cellsize_y


# ---------------------------------------------------------------------------------------------
# small Numba helpers on flat (row-major) cell indices
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _code_between(a, b, nc):
    """Ldd code of the step from cell a to its neighbour b."""
    dr = b // nc - a // nc
    dc = b % nc - a % nc
    return np.uint8((1 - dr) * 3 + dc + 2)


@njit(cache=True, inline="always")
def _step(a, code, nc):
    """Flat index of the cell that code points to from cell a (no bounds check)."""
    return (a // nc + _DR[code]) * nc + (a % nc + _DC[code])


@njit(cache=True)
def _is_border(z, r, c):
    """True when a neighbour of (r, c) is off the map or MV: PCRaster's map edge."""
    nr, nc = z.shape
    for i in range(8):
        k = _NB[i]
        rr = r + _DR[k]
        cc = c + _DC[k]
        if rr < 0 or rr >= nr or cc < 0 or cc >= nc or z[rr, cc] != z[rr, cc]:
            return True
    return False


@njit(cache=True)
def _find(parent, x):
    """Union-find root with path halving."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


# ---------------------------------------------------------------------------------------------
# lddcreate, step 1: steepest descent (lddm.c "Lowest"/"Step1")
# ---------------------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def _ldd_steepest(z, dx, dy):
    """D8 code to the steepest lower neighbour; 5 for pits, 0 for unresolved flat cells.

    drop = (z - z_nb) / distance, distance dx, dy or hypot(dx, dy). A cell whose neighbours
    are all higher is a pit; a cell whose lowest neighbours are level with it is a flat cell
    (0), or a pit when a neighbour is off the map or MV (PCRaster: "border of a flat").
    Ties between equally steep neighbours go to the first in PCRaster's neighbour order.
    """
    nr, nc = z.shape
    ldd = np.empty((nr, nc), np.uint8)
    dist = np.empty(10)
    for k in range(1, 10):
        dist[k] = math.hypot(_DC[k] * dx, _DR[k] * dy)
    for r in prange(nr):
        for c in range(nc):
            h = z[r, c]
            if h != h:
                ldd[r, c] = LDD_MV
                continue
            best = -1.0
            bestk = 0
            border = False
            for i in range(8):
                k = _NB[i]
                rr = r + _DR[k]
                cc = c + _DC[k]
                if rr < 0 or rr >= nr or cc < 0 or cc >= nc:
                    border = True
                    continue
                hn = z[rr, cc]
                if hn != hn:
                    border = True
                    continue
                if hn <= h:
                    drop = (h - hn) / dist[k]
                    if drop > best:
                        best = drop
                        bestk = k
            if best < 0.0 or (best == 0.0 and border):
                ldd[r, c] = PIT
            elif best == 0.0:
                ldd[r, c] = 0
            else:
                ldd[r, c] = bestk
    return ldd


# ---------------------------------------------------------------------------------------------
# lddcreate, step 2: flats (lddm.c "Step2"/"Step3")
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _ldd_resolve_flats(z, ldd):
    """Give every flat cell (code 0) a direction, in place.

    Flats with an outlet (PCRaster type 1): layer by layer from the cells that already drain,
    each flat cell points to the first level neighbour (PCRaster order) resolved in an
    earlier layer, so a flat drains to its nearest outlet. Closed flats (type 2, all
    neighbours higher): one pit at the cell farthest (in steps) from the flat's rim, the
    lowest-index one on ties, and the rest of the flat drains to it along a breadth-first
    tree.
    """
    nr, nc = z.shape
    n = nr * nc
    zf = z.ravel()
    lf = ldd.ravel()
    layer = np.empty(n, np.int64)
    nxt = np.empty(n, np.int64)
    dirs = np.empty(n, np.uint8)
    stamp = np.zeros(n, np.int64)
    # --- type 1: layer 1 = flat cells with a level neighbour that already drains
    m = 0
    for a in range(n):
        if lf[a] != 0:
            continue
        r, c = a // nc, a % nc
        for i in range(8):
            k = _NB[i]
            rr, cc = r + _DR[k], c + _DC[k]
            if 0 <= rr < nr and 0 <= cc < nc:
                b = rr * nc + cc
                if zf[b] == zf[a] and lf[b] != 0 and lf[b] != LDD_MV:
                    layer[m] = a
                    m += 1
                    break
    tag = 1
    while m > 0:
        for j in range(m):
            a = layer[j]
            r, c = a // nc, a % nc
            for i in range(8):
                k = _NB[i]
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < nr and 0 <= cc < nc:
                    b = rr * nc + cc
                    if zf[b] == zf[a] and lf[b] != 0 and lf[b] != LDD_MV:
                        dirs[j] = k
                        break
        for j in range(m):  # commit the layer only now: temp codes are not outlets yet
            lf[layer[j]] = dirs[j]
        tag += 1
        m2 = 0
        for j in range(m):
            a = layer[j]
            r, c = a // nc, a % nc
            for i in range(8):
                k = _NB[i]
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < nr and 0 <= cc < nc:
                    b = rr * nc + cc
                    if lf[b] == 0 and zf[b] == zf[a] and stamp[b] != tag:
                        stamp[b] = tag
                        nxt[m2] = b
                        m2 += 1
        layer, nxt = nxt, layer
        m = m2
    # --- type 2: closed flats
    comp = np.full(n, -1, np.int64)
    dist = np.full(n, -1, np.int64)
    cells = np.empty(n, np.int64)
    queue = np.empty(n, np.int64)
    ncomp = 0
    for s in range(n):
        if lf[s] != 0 or comp[s] >= 0:
            continue
        # gather the flat: level, unresolved, 8-connected
        comp[s] = ncomp
        cells[0] = s
        size = 1
        head = 0
        while head < size:
            a = cells[head]
            head += 1
            r, c = a // nc, a % nc
            for i in range(8):
                k = _NB[i]
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < nr and 0 <= cc < nc:
                    b = rr * nc + cc
                    if lf[b] == 0 and comp[b] < 0 and zf[b] == zf[s]:
                        comp[b] = ncomp
                        cells[size] = b
                        size += 1
        # distance (in steps) from the rim, i.e. from cells next to higher ground
        qn = 0
        for j in range(size):
            a = cells[j]
            r, c = a // nc, a % nc
            for i in range(8):
                k = _NB[i]
                b = (r + _DR[k]) * nc + (c + _DC[k])
                if comp[b] != ncomp:
                    dist[a] = 0
                    queue[qn] = a
                    qn += 1
                    break
        head = 0
        while head < qn:
            a = queue[head]
            head += 1
            r, c = a // nc, a % nc
            for i in range(8):
                k = _NB[i]
                b = (r + _DR[k]) * nc + (c + _DC[k])
                if comp[b] == ncomp and dist[b] < 0:
                    dist[b] = dist[a] + 1
                    queue[qn] = b
                    qn += 1
        pit = cells[0]
        for j in range(size):
            a = cells[j]
            if dist[a] > dist[pit] or (dist[a] == dist[pit] and a < pit):
                pit = a
        # drain the flat to the pit along a breadth-first tree
        lf[pit] = PIT
        queue[0] = pit
        qn = 1
        head = 0
        while head < qn:
            a = queue[head]
            head += 1
            r, c = a // nc, a % nc
            for i in range(8):
                k = _NB[i]
                b = (r + _DR[k]) * nc + (c + _DC[k])
                if comp[b] == ncomp and lf[b] == 0:
                    lf[b] = _code_between(b, a, nc)
                    queue[qn] = b
                    qn += 1
        ncomp += 1


# ---------------------------------------------------------------------------------------------
# lddcreate, step 3: pit removal (pitrem.c), as a sweep over catchment saddles
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _ldd_basins(ldd):
    """Catchment id of every cell (-1 for MV) and the pit cell of every catchment."""
    nr, nc = ldd.shape
    n = nr * nc
    lf = ldd.ravel()
    basin = np.full(n, -1, np.int64)
    npit = 0
    for a in range(n):
        if lf[a] == PIT:
            npit += 1
    pits = np.empty(npit, np.int64)
    npit = 0
    for a in range(n):
        if lf[a] == PIT:
            basin[a] = npit
            pits[npit] = a
            npit += 1
    path = np.empty(n, np.int64)
    for a in range(n):
        if lf[a] == LDD_MV or basin[a] >= 0:
            continue
        m = 0
        b = a
        while basin[b] < 0:
            path[m] = b
            m += 1
            b = _step(b, lf[b], nc)
        label = basin[b]
        for j in range(m):
            basin[path[j]] = label
    return basin, pits


@njit(cache=True)
def _count_basin_edges(basin, nr, nc):
    count = 0
    for r in range(nr):
        for c in range(nc):
            a = r * nc + c
            if basin[a] < 0:
                continue
            for i in range(4):
                rr = r + _EDGE_DR[i]
                cc = c + _EDGE_DC[i]
                if rr < nr and 0 <= cc < nc:
                    b = rr * nc + cc
                    if basin[b] >= 0 and basin[b] != basin[a]:
                        count += 1
    return count


@njit(cache=True)
def _basin_edges(z, basin):
    """Every pair of neighbouring cells in different catchments, with its saddle height.

    The saddle of a pair is max(z_a, z_b): the level at which water crosses between them.
    Each unordered pair is listed once (neighbours E, SW, S, SE), in raster order.
    """
    nr, nc = z.shape
    zf = z.ravel()
    count = _count_basin_edges(basin, nr, nc)
    ea = np.empty(count, np.int64)
    eb = np.empty(count, np.int64)
    ew = np.empty(count, np.float64)
    m = 0
    for r in range(nr):
        for c in range(nc):
            a = r * nc + c
            if basin[a] < 0:
                continue
            for i in range(4):
                rr = r + _EDGE_DR[i]
                cc = c + _EDGE_DC[i]
                if rr < nr and 0 <= cc < nc:
                    b = rr * nc + cc
                    if basin[b] >= 0 and basin[b] != basin[a]:
                        ea[m] = a
                        eb[m] = b
                        ew[m] = max(zf[a], zf[b])
                        m += 1
    return ea, eb, ew


@njit(cache=True, inline="always")
def _at(th, a):
    """Threshold at cell a: th is a one-element array (non-spatial) or one value per cell."""
    return th[0] if th.shape[0] == 1 else th[a]


@njit(cache=True)
def _reverse_path(lf, out_cell, con_cell, nc, limit):
    """Reverse the drainage path from out_cell down to its pit; out_cell then drains to
    con_cell (pitrem.c "ReversePath")."""
    cur = out_cell
    newds = con_cell
    for _ in range(limit):
        old = lf[cur]
        lf[cur] = _code_between(cur, newds, nc)
        if old == PIT:
            return
        newds = cur
        cur = _step(cur, old, nc)
    raise RuntimeError("lddcreate: internal error, drainage path does not end in a pit")


@njit(cache=True)
def _try_remove(
    root, s, out_cell, con_cell, lf, zf, filled, basin, parent, pits, ncell,
    thdepth, thvol, tharea, thprec, need_core, cellarea, nr, nc, stamp, queue, tag,
):  # fmt: skip
    """PCRaster's pit test for the catchment ``root`` overflowing at level ``s``.

    Keep the pit (return False) if depth = s - z_pit > outflowdepth, or (when they can bind)
    if the core volume, core area or catchment precipitation exceed their thresholds. The
    core is the set of cells of the catchment below s connected to the pit (8-neighbours);
    removing the pit fills it to s (PCRaster's --lddfill) and reverses the path from the
    outflow cell to the pit.
    """
    p = pits[root]
    if s - zf[p] > _at(thdepth, p):
        return False
    if need_core:
        core_n = 0
        core_v = 0.0
        qn = 0
        if filled[p] < s:
            stamp[p] = tag
            queue[0] = p
            qn = 1
        head = 0
        while head < qn:
            a = queue[head]
            head += 1
            core_n += 1
            core_v += s - filled[a]
            r, c = a // nc, a % nc
            for k in range(1, 10):
                if k == PIT:
                    continue
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < nr and 0 <= cc < nc:
                    b = rr * nc + cc
                    if stamp[b] != tag and basin[b] >= 0 and filled[b] < s:
                        if _find(parent, basin[b]) == root:
                            stamp[b] = tag
                            queue[qn] = b
                            qn += 1
        volume = core_v * cellarea
        area = core_n * cellarea
        precip = volume / (ncell[root] * cellarea) * 1000.0
        if volume > _at(thvol, p) or area > _at(tharea, p) or precip > _at(thprec, p):
            return False
        for j in range(qn):
            filled[queue[j]] = s
    _reverse_path(lf, out_cell, con_cell, nc, lf.shape[0] + 1)
    return True


@njit(cache=True)
def _ldd_remove_pits(
    ldd, z, basin, pits, order, ea, eb, ew, thdepth, thvol, tharea, thprec, need_core, cellarea
):  # fmt: skip
    """Remove pits in place, deciding each as PCRaster's pitrem.c does (see lddcreate).

    Catchment saddles are swept upward (Kruskal order over a union-find of catchments). When
    two catchments first touch at level s and one of them is "open" (its pit may still be
    removed), the open catchment whose pit PCRaster would process first (higher pit; lower
    index on ties) takes the pit test at s: removed, it joins the other catchment; kept, it
    is closed, and an open neighbour is tested against it at s too. Pits next to the map edge
    or MV start closed (PCRaster's default --lddout). As in pitrem.c, an open catchment is
    kept without a test when it would drain into a kept interior pit higher than its own.
    """
    nr, nc = z.shape
    lf = ldd.ravel()
    zf = z.ravel()
    nb = pits.shape[0]
    parent = np.arange(nb)
    ncell = np.zeros(nb, np.int64)
    closed = np.zeros(nb, np.bool_)
    edge = np.zeros(nb, np.bool_)  # closed because its pit is an edge pit (--lddout)
    for a in range(basin.shape[0]):
        if basin[a] >= 0:
            ncell[basin[a]] += 1
    for b in range(nb):
        p = pits[b]
        edge[b] = _is_border(z, p // nc, p % nc)
        closed[b] = edge[b]
    filled = zf.copy() if need_core else zf[:1].copy()
    stamp = np.full(zf.shape[0] if need_core else 1, -1, np.int64)
    queue = np.empty(zf.shape[0] if need_core else 1, np.int64)
    tag = 0
    for j in range(order.shape[0]):
        e = order[j]
        a = ea[e]
        b = eb[e]
        ra = _find(parent, basin[a])
        rb = _find(parent, basin[b])
        if ra == rb or (closed[ra] and closed[rb]):
            continue
        s = ew[e]
        # the open catchment PCRaster processes first decides; x is the decider
        if closed[ra] or closed[rb]:
            if closed[rb]:
                x, y, xa, ya = ra, rb, a, b
            else:
                x, y, xa, ya = rb, ra, b, a
            # pitrem.c: never drain into a kept interior pit that is higher than our own
            if not edge[y] and zf[pits[y]] > zf[pits[x]]:
                closed[x] = True
                continue
        else:
            pa = pits[ra]
            pb = pits[rb]
            if zf[pa] > zf[pb] or (zf[pa] == zf[pb] and pa < pb):
                x, y, xa, ya = ra, rb, a, b
            else:
                x, y, xa, ya = rb, ra, b, a
        tag += 1
        if _try_remove(
            x, s, xa, ya, lf, zf, filled, basin, parent, pits, ncell,
            thdepth, thvol, tharea, thprec, need_core, cellarea, nr, nc, stamp, queue, tag,
        ):  # fmt: skip
            parent[x] = y
            ncell[y] += ncell[x]
            continue
        closed[x] = True
        if closed[y]:
            continue
        if zf[pits[x]] > zf[pits[y]]:
            closed[y] = True  # pitrem.c: y's overflow leads into the higher kept pit x
            continue
        # x is kept: y now overflows into the closed x at the same level
        tag += 1
        if _try_remove(
            y, s, ya, xa, lf, zf, filled, basin, parent, pits, ncell,
            thdepth, thvol, tharea, thprec, need_core, cellarea, nr, nc, stamp, queue, tag,
        ):  # fmt: skip
            parent[y] = x
            ncell[x] += ncell[y]
        else:
            closed[y] = True


def _threshold(x, name: str, grid) -> np.ndarray:
    """lddcreate threshold: a one-element array (number) or the flat storage of a Field."""
    if isinstance(x, Field):
        _field(x, "lddcreate", name, (S,))
        grid.check_same(x.grid, f"lddcreate elevation and {name}")
        return np.ascontiguousarray(x._data).ravel()
    if isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool):
        v = float(x)
        if math.isnan(v):
            raise ValueError(f"lddcreate: {name} is NaN; give a number or a scalar Field")
        return np.array([v])
    raise TypeError(f"lddcreate: {name} must be a number or a scalar Field, got {type(x).__name__}")


def lddcreate(
    dem,
    outflowdepth=_INF_THRESHOLD,
    corevolume=_INF_THRESHOLD,
    corearea=_INF_THRESHOLD,
    catchmentprecipitation=_INF_THRESHOLD,
) -> Field:
    """Local drain direction map from a DEM (PCRaster ``lddcreate``), pits removed.

    dem: scalar elevation Field (map units). Thresholds: numbers or scalar Fields on the DEM's
    grid, read at the pit cell, in PCRaster's --unittrue units: ``outflowdepth`` in elevation
    units, ``corevolume`` in map units cubed, ``corearea`` in map units squared,
    ``catchmentprecipitation`` in millimetres (of elevation units taken as metres). The
    defaults, 1e31, remove every pit that can be removed. Returns an ldd Field; MV where the
    DEM or a threshold Field is MV (such cells are ignored, as off-map cells).

    Rules (PCRaster's, from its manual and ``lddm.c``/``pitrem.c``):

    1. Each cell drains to the neighbour with the steepest drop, (z - z_nb) / distance
       (distance dx, dy, or the diagonal). No lower-or-level neighbour: pit (5). Only level
       neighbours: a flat cell, except at the border (a neighbour off the map or MV), where it
       is a pit.
    2. Flats with an outlet drain to their nearest outlet, breadth-first from it (ties: first
       neighbour in PCRaster's order 1,2,3,4,6,7,8,9). A closed flat gets one pit, at its cell
       farthest from the rim, and drains to it.
    3. Pits are removed. A pit's catchment overflows at its outflow level, the lowest saddle
       max(z_a, z_b) over all neighbouring cell pairs leading into another catchment. The pit
       is removed if core depth = level - z_pit <= outflowdepth, core volume (sum of level -
       z over the core, times cell area) <= corevolume, core area <= corearea and
       1000 * core volume / catchment area <= catchmentprecipitation, where the core is the
       part of the catchment below the level (depressions already removed count as filled to
       their own level, PCRaster's --lddfill). Removing reverses the drainage path from the
       outflow cell down to the pit, and the outflow cell then drains across the saddle; the
       merged catchment is tested again at its next saddle. Pits are processed as PCRaster's
       pitrem.c does (highest pit first; a catchment meeting a kept catchment is tested at
       that saddle); that order is realised here as one upward sweep over the saddles with a
       union-find of catchments, O(n log n).
    4. Pits with a neighbour off the map or MV are never removed (PCRaster's default
       ``--lddout``; ``--lddin`` is not implemented): every catchment ends in such an edge
       pit, or in a pit kept by a threshold, or - in a region of cells that touches no edge
       pit at all - in that region's lowest pit.

    Where maplang deliberately differs from PCRaster:

    * PCRaster (pitrem.c) keeps a pit whose lowest overflow leads into a catchment with a
      *higher* pit. maplang does so when that pit is an interior pit kept by a threshold, but
      not when it is an edge pit: a depression lower than the edge outlet it spills to (common
      near the map edge) drains over its spill point and off the map. So with the default
      thresholds every interior pit is removed, where PCRaster keeps some.
    * Ties between equally steep neighbours go to the first in neighbour order, not to a
      random one; drops are compared in double, not single, precision; a closed flat gets
      exactly one pit.
    * The core is the 8-connected set of catchment cells below the level reached from the pit
      (PCRaster walks the ldd upstream); the catchment area in the precipitation criterion is
      that of the catchment when it reaches the saddle.

    Parameters
    ----------
    dem : Field
        Scalar elevations.
    outflowdepth, corevolume, corearea, catchmentprecipitation : float or Field
        Pit-removal thresholds (see above); default 1e31 (remove every pit).

    Returns
    -------
    Field
        Ldd.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, lddcreate
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> ldd = lddcreate(dem)  # every row drains east (6) to a pit (5) on the east edge
    >>> ldd.values[0]
    array([6, 6, 5], dtype=uint8)
    """
    dem = _field(dem, "lddcreate", "elevation (dem)", (S,))
    grid = dem.grid
    dx, dy = _cell_sides(grid, "lddcreate")
    ths = [
        _threshold(v, name, grid)
        for v, name in (
            (outflowdepth, "outflowdepth"),
            (corevolume, "corevolume"),
            (corearea, "corearea"),
            (catchmentprecipitation, "catchmentprecipitation"),
        )
    ]
    z = np.array(dem._data, dtype=np.float64, order="C")
    for th in ths:  # a cell with MV on any input is ignored (PCRaster)
        if th.size > 1:
            z.ravel()[np.isnan(th)] = np.nan
    ldd = _ldd_steepest(z, dx, dy)
    _ldd_resolve_flats(z, ldd)
    basin, pits = _ldd_basins(ldd)
    if pits.size > 1:
        ea, eb, ew = _basin_edges(z, basin)
        order = np.argsort(ew, kind="stable")
        need_core = _core_can_bind(z, ths[1:], dx * dy)
        _ldd_remove_pits(ldd, z, basin, pits, order, ea, eb, ew, *ths, need_core, dx * dy)
    return Field(ldd, grid, L)


def _core_can_bind(z, ths, cellarea) -> bool:
    """False when corevolume, corearea and catchmentprecipitation can never keep a pit.

    Bounds over the map: core volume <= n * cellarea * (zmax - zmin), core area <=
    n * cellarea, catchment precipitation <= 1000 * (zmax - zmin).
    """
    valid = ~np.isnan(z)
    n = int(valid.sum())
    if n == 0:
        return False
    relief = float(np.nanmax(z) - np.nanmin(z))
    bounds = (n * cellarea * relief, n * cellarea, 1000.0 * relief)
    for th, bound in zip(ths, bounds, strict=True):
        vals = th if th.size == 1 else th[valid.ravel()]
        if vals.size and float(vals.min()) < bound:
            return True
    return False


# ---------------------------------------------------------------------------------------------
# ldd soundness and topological order
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _ldd_order(ldd):
    """Downstream index and a topological (upstream-first) order of the non-MV cells.

    Returns (status, cell, other, ds, order, nvalid). status 0: sound; 1: ``cell`` drains off
    the map; 2: ``cell`` drains into the MV cell ``other``; 3: ``cell`` lies on a cycle of
    ``other`` cells.
    """
    nr, nc = ldd.shape
    n = nr * nc
    ds = np.full(n, -2, np.int64)
    indeg = np.zeros(n, np.int64)
    nvalid = 0
    order = np.empty(n, np.int64)
    for r in range(nr):
        for c in range(nc):
            a = r * nc + c
            k = ldd[r, c]
            if k == LDD_MV:
                continue
            nvalid += 1
            if k == PIT:
                ds[a] = -1
                continue
            rr = r + _DR[k]
            cc = c + _DC[k]
            if rr < 0 or rr >= nr or cc < 0 or cc >= nc:
                return 1, a, -1, ds, order[:0], nvalid
            b = rr * nc + cc
            if ldd[rr, cc] == LDD_MV:
                return 2, a, b, ds, order[:0], nvalid
            ds[a] = b
            indeg[b] += 1
    m = 0
    for a in range(n):
        if ds[a] != -2 and indeg[a] == 0:
            order[m] = a
            m += 1
    head = 0
    while head < m:
        a = order[head]
        head += 1
        b = ds[a]
        if b >= 0:
            indeg[b] -= 1
            if indeg[b] == 0:
                order[m] = b
                m += 1
    if m < nvalid:
        for a in range(n):
            if ds[a] != -2 and indeg[a] > 0:
                length = 1
                b = ds[a]
                while b != a:
                    b = ds[b]
                    length += 1
                return 3, a, length, ds, order[:m], nvalid
    return 0, -1, -1, ds, order[:m], nvalid


def _sound_order(lddf: Field, op: str):
    status, cell, other, ds, order, _ = _ldd_order(np.ascontiguousarray(lddf._data))
    if status == 0:
        return ds, order
    nc = lddf.shape[1]
    r, c = divmod(int(cell), nc)
    code = int(lddf._data[r, c])
    where = f"cell (row {r}, col {c}) with code {code} ({_COMPASS.get(code, '?')})"
    if status == 1:
        why = f"{where} drains off the map"
    elif status == 2:
        r2, c2 = divmod(int(other), nc)
        why = f"{where} drains into the missing-value cell (row {r2}, col {c2})"
    else:
        why = f"{where} lies on a drainage cycle of {other} cells"
    raise UnsoundLddError(
        f"{op}: unsound ldd: {why}; every non-MV cell must drain to a pit (code 5) through "
        f"non-MV cells (ldd() does not repair directions; build the ldd with lddcreate)"
    )


def lddcheck(ldd) -> Field:
    """Return ``ldd`` unchanged if it is sound; raise :class:`UnsoundLddError` otherwise.

    Sound: every non-MV cell drains through non-MV cells, without a cycle, to a pit (5). The
    error names the first offending cell (0-based row/col), its code and the reason (flow off
    the map, into an MV cell, or a cycle and its length). maplang helper: PCRaster repairs such
    ldds with ``lddrepair`` instead, which maplang does not provide.

    Parameters
    ----------
    ldd : Field
        Ldd.

    Returns
    -------
    Field
        ``ldd`` itself.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, lddcreate
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> ldd = lddcreate(dem)  # every row drains east (6) to a pit (5) on the east edge
    >>> lddcheck(ldd) is ldd
    True
    """
    f = _ldd_arg(ldd, "lddcheck")
    _sound_order(f, "lddcheck")
    return f


# ---------------------------------------------------------------------------------------------
# accuflux, upstream, downstream
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _k_accuflux(ds, order, material, out):
    """out[a] = material[a] + sum of out over the cells draining into a, in upstream-first
    order; MV (NaN) material makes the cell and everything downstream of it NaN."""
    mf = material.ravel()
    of = out.ravel()
    acc = np.zeros(of.shape[0])
    for a in range(of.shape[0]):
        if ds[a] == -2:
            of[a] = np.nan
    for j in range(order.shape[0]):
        a = order[j]
        of[a] = acc[a] + mf[a]
        b = ds[a]
        if b >= 0:
            acc[b] += of[a]


def accuflux(ldd, material) -> Field:
    """Material accumulated over the ldd (PCRaster ``accuflux``).

    Equation: flux(c) = material(c) + sum of flux over the cells that drain into c, i.e. the
    sum of material over c and its whole upstream catchment (units of material, e.g. m3 of
    runoff, or cells when material is 1). ldd: ldd Field, must be sound (see ``lddcheck``);
    material: scalar Field or number, >= 0 as PCRaster requires. MV on ldd or material gives
    MV, and MV material also makes every cell downstream of it MV.

    Parameters
    ----------
    ldd : Field
        Sound ldd.
    material : Field or float
        Scalar, >= 0.

    Returns
    -------
    Field
        Scalar, units of ``material``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, lddcreate
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> ldd = lddcreate(dem)  # every row drains east (6) to a pit (5) on the east edge
    >>> accuflux(ldd, 1.0).values[0]  # cells upstream, the cell included
    array([1., 2., 3.])
    """
    lddf = _ldd_arg(ldd, "accuflux")
    m = np.ascontiguousarray(_scalar_arg(material, "accuflux", "material", lddf.grid))
    valid = lddf._data != LDD_MV
    neg = valid & (m < 0)
    if neg.any():
        r, c = np.argwhere(neg)[0]
        raise ValueError(
            f"accuflux: material must be >= 0 (PCRaster's domain), got {m[r, c]!r} at "
            f"(row {r}, col {c}) and {int(neg.sum())} negative cell(s) in all"
        )
    ds, order = _sound_order(lddf, "accuflux")
    out = np.empty(lddf.shape, np.float64)
    _k_accuflux(ds, order, m, out)
    return Field(out, lddf.grid, S)


@njit(cache=True, parallel=True)
def _k_upstream(ldd, material, out):
    nr, nc = ldd.shape
    for r in prange(nr):
        for c in range(nc):
            if ldd[r, c] == LDD_MV or material[r, c] != material[r, c]:
                out[r, c] = np.nan
                continue
            total = 0.0
            for k in range(1, 10):
                if k == PIT:
                    continue
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < nr and 0 <= cc < nc:
                    kn = ldd[rr, cc]
                    # the neighbour drains into (r, c) when its code points back at us
                    if kn != LDD_MV and kn != PIT and kn == 10 - k:
                        v = material[rr, cc]
                        if v != v:
                            total = np.nan
                            break
                        total += v
            out[r, c] = total


def upstream(ldd, material) -> Field:
    """Sum of ``material`` over the cells that drain directly into each cell (PCRaster
    ``upstream``).

    ldd: ldd Field; material: scalar Field or number. Result: scalar, 0 where nothing drains
    in; MV where ldd or material is MV, or where a cell draining in has MV material. The ldd
    need not be sound: a cell pointing off the map simply drains into no cell.

    Parameters
    ----------
    ldd : Field
        Ldd.
    material : Field or float
        Scalar.

    Returns
    -------
    Field
        Scalar.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, lddcreate
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> ldd = lddcreate(dem)  # every row drains east (6) to a pit (5) on the east edge
    >>> upstream(ldd, 1.0).values[0]
    array([0., 1., 1.])
    """
    lddf = _ldd_arg(ldd, "upstream")
    m = _scalar_arg(material, "upstream", "material", lddf.grid)
    out = np.empty(lddf.shape, np.float64)
    _k_upstream(lddf._data, m, out)
    return Field(out, lddf.grid, S)


@njit(cache=True, parallel=True)
def _k_downstream(ldd, x, out):
    nr, nc = ldd.shape
    mv = mv_of(out[0, 0])
    for r in prange(nr):
        for c in range(nc):
            k = ldd[r, c]
            v = x[r, c]
            if k == LDD_MV or is_mv(v):
                out[r, c] = mv
                continue
            if k == PIT:
                out[r, c] = v
                continue
            rr, cc = r + _DR[k], c + _DC[k]
            if rr < 0 or rr >= nr or cc < 0 or cc >= nc or ldd[rr, cc] == LDD_MV:
                out[r, c] = mv
            else:
                out[r, c] = x[rr, cc]  # MV downstream stays MV


def downstream(ldd, expr) -> Field:
    """Value of ``expr`` at the downstream cell (PCRaster ``downstream``); a pit keeps its own.

    ldd: ldd Field; expr: Field of any scale on the same grid. Result: the scale of expr; MV
    where ldd or expr is MV, where the downstream cell is MV on either, or where the ldd points
    off the map.

    Parameters
    ----------
    ldd : Field
        Ldd.
    expr : Field
        Any value scale.

    Returns
    -------
    Field
        The scale of ``expr``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, lddcreate
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> dem = Field.from_numpy(np.array([[3.0, 2, 1], [3, 2, 1], [3, 2, 1]]), like=g)
    >>> ldd = lddcreate(dem)  # every row drains east (6) to a pit (5) on the east edge
    >>> downstream(ldd, dem).values[0]
    array([2., 1., 1.])
    """
    lddf = _ldd_arg(ldd, "downstream")
    if not isinstance(expr, Field):
        raise TypeError(f"downstream: expression must be a Field, got {type(expr).__name__}")
    lddf.grid.check_same(expr.grid, "downstream ldd and expression")
    out = np.empty(lddf.shape, expr.scale.dtype)
    _k_downstream(lddf._data, expr._data, out)
    return Field(out, lddf.grid, expr.scale)
