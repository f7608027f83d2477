"""Active region of a runout sub-step: the cells within a margin of the flow.

A sub-step of an explicit scheme changes only cells within a few cells of the flow (mass and
momentum move at most one cell per stage). :func:`wet_box` gives the bounding box that holds
them, :func:`wet_spans` the tighter per-row column spans (the form the compiled sub-step's
``region=(r0, r1, jlo, jhi)`` takes; :func:`sample_spans` those of every sample of a batch),
and :class:`Window` cuts Fields to a box and writes
results back. Cells outside the region are dry at the start of the step and stay untouched, so
the result equals a sweep of the whole grid bit for bit as long as the margin covers the
scheme's reach (``models/runout.py`` states its reach; the tests check it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..field import Field, ValueScale
from ..grid import Grid

__all__ = ["Window", "sample_spans", "wet_box", "wet_spans"]


def wet_box(h: np.ndarray, margin: int):
    """``(r0, r1, c0, c1)`` (inclusive) of the cells with ``h > 0`` grown by ``margin`` cells and
    clipped to the grid; ``None`` when no cell is wet.

    Parameters
    ----------
    h : numpy.ndarray
        Flow thickness (m), 2-D.
    margin : int
        Cells added on every side (the scheme's reach per step).

    Returns
    -------
    tuple of int or None
        ``(r0, r1, c0, c1)``, inclusive row and column bounds, or ``None`` if nothing is wet.

    Examples
    --------
    >>> import numpy as np
    >>> h = np.zeros((5, 6)); h[2, 3] = 1.0
    >>> wet_box(h, 1)
    (1, 3, 2, 4)
    >>> wet_box(h, 9)
    (0, 4, 0, 5)
    >>> wet_box(np.zeros((2, 2)), 1) is None
    True
    """
    rows = np.flatnonzero((h > 0).any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero((h[rows[0] : rows[-1] + 1] > 0).any(axis=0))
    ny, nx = h.shape
    return (
        max(int(rows[0]) - margin, 0),
        min(int(rows[-1]) + margin, ny - 1),
        max(int(cols[0]) - margin, 0),
        min(int(cols[-1]) + margin, nx - 1),
    )


@njit(cache=True)
def _spans(h, k, dom, margin, dry_k, s0, s1, slo, shi, jlo, jhi):
    # wet cells searched in rows s0..s1-1, row r between columns slo[r] and shi[r] (half-open)
    ny, nx = h.shape
    first, last = np.full(ny, nx, np.int64), np.full(ny, -1, np.int64)
    r0, r1 = ny, -1
    for r in range(s0, s1):
        for c in range(slo[r], shi[r]):
            if dom[r, c] and h[r, c] > 0.0:
                first[r] = c
                break
        if first[r] == nx:
            continue
        for c in range(shi[r] - 1, first[r] - 1, -1):
            if dom[r, c] and h[r, c] > 0.0:
                last[r] = c
                break
        r0, r1 = min(r0, r), r
    if r1 < 0:
        return 0, 0
    b0, b1 = max(r0 - margin, 0), min(r1 + margin, ny - 1)  # the box (wet_box)
    c0, c1 = nx, -1
    for r in range(r0, r1 + 1):
        c0, c1 = min(c0, first[r]), max(c1, last[r])
    c0, c1 = max(c0 - margin, 0), min(c1 + margin, nx - 1)
    for r in range(b0, b1 + 1):
        lo, hi = nx, -1
        for q in range(max(r - margin, 0), min(r + margin, ny - 1) + 1):
            lo, hi = min(lo, first[q]), max(hi, last[q])
        if hi >= lo:
            lo, hi = max(lo - margin, 0), min(hi + margin, nx - 1)
        if not dry_k:
            if hi >= lo:
                jlo[r], jhi[r] = lo, hi + 1
            continue
        for c in range(c0, min(lo, c1 + 1)):  # dry cells with k != 1 in the box, west ...
            if dom[r, c] and k[r, c] != 1.0:
                lo = c
                hi = max(hi, c)
                break
        for c in range(c1, max(hi, c0 - 1), -1):  # ... and east of the wet span
            if dom[r, c] and k[r, c] != 1.0:
                hi = c
                lo = min(lo, c)
                break
        if hi >= lo:
            jlo[r], jhi[r] = lo, hi + 1
    return b0, b1 + 1


def wet_spans(h: np.ndarray, k: np.ndarray, dom: np.ndarray, margin: int, within=None, dry_k=True):
    """Per-row column spans of the wet cells (in ``dom``, ``h > 0``) grown by ``margin``
    cells in every direction (a square of ``2 margin + 1`` around each), clipped to the grid,
    plus (``dry_k``) the dry cells with ``k != 1`` in the wet cells' box (:func:`wet_box`).

    The spans lie in the box. The dry ``k != 1`` cells in it (a ``k`` the flow left behind)
    are swept so that the sub-step sets them back to 1, as a sweep of the box does: the
    region's result equals the box's, bit for bit, ``k`` included.

    Parameters
    ----------
    h : numpy.ndarray
        Flow thickness (m), 2-D float64.
    k : numpy.ndarray
        Earth-pressure coefficient, same shape.
    dom : numpy.ndarray
        Flow domain (non-zero inside), same shape.
    margin : int
        Cells added on every side (the scheme's reach per step), >= 0.
    within : tuple or None
        A region of this form known to hold every active cell (the last sub-step's region,
        when its margin covers the scheme's reach): only it is searched. Default the grid.
    dry_k : bool, optional
        Add the dry ``k != 1`` cells of the box (default True; the ``fv`` scheme, which
        leaves ``k`` where the flow left it, sweeps the wet cells' spans only).

    Returns
    -------
    tuple or None
        ``(r0, r1, jlo, jhi)``: rows ``r0 <= r < r1`` and in row ``r`` the columns
        ``jlo[r] <= c < jhi[r]`` (half-open, ``jlo = jhi = 0`` outside the rows), the form of
        the fused kernels' ``region=``; ``None`` when no cell is active. The number of cells
        is ``(jhi - jlo).sum()``.

    Examples
    --------
    >>> import numpy as np
    >>> h = np.zeros((6, 8)); h[1, 1] = h[4, 6] = 1.0
    >>> k, dom = np.ones((6, 8)), np.ones((6, 8), np.uint8)
    >>> r0, r1, jlo, jhi = wet_spans(h, k, dom, 1)
    >>> r0, r1, jlo.tolist(), jhi.tolist()
    (0, 6, [0, 0, 0, 5, 5, 5], [3, 3, 3, 8, 8, 8])
    >>> wet_spans(h, k, dom, 1, within=(0, 3, jlo, jhi))[3].tolist()  # (4, 6) not searched
    [3, 3, 3, 0, 0, 0]
    >>> k[3, 2] = k[0, 0] = 1.5  # dry cells the flow left with k != 1, in the box / not
    >>> wet_spans(h, k, dom, 0)[2:]
    (array([0, 1, 0, 2, 6, 0]), array([0, 2, 0, 3, 7, 0]))
    >>> wet_spans(h, k, dom, 0, dry_k=False)[2:]
    (array([0, 1, 0, 0, 6, 0]), array([0, 2, 0, 0, 7, 0]))
    >>> wet_spans(np.zeros((2, 2)), np.ones((2, 2)), np.ones((2, 2)), 1) is None
    True
    """
    ny, nx = h.shape
    if within is None:
        within = (0, ny, np.zeros(ny, np.int64), np.full(ny, nx, np.int64))
    jlo, jhi = np.zeros(ny, np.int64), np.zeros(ny, np.int64)
    r0, r1 = _spans(h, k, dom, int(margin), bool(dry_k), *within, jlo, jhi)
    if r1 == 0:
        return None
    return r0, r1, jlo, jhi


@njit(cache=True)
def _sample_spans(h, k, dom, margin, dry_k, act, s0, s1, slo, shi, jlo, jhi):
    ns, ny, nx = h.shape
    all_lo, all_hi = np.zeros(ny, np.int64), np.full(ny, nx, np.int64)
    u0, u1 = ny, 0
    for s in range(ns):
        if not act[s]:
            continue
        searched = False  # a sample with no region last time is searched everywhere
        for r in range(s0, s1):
            if shi[s, r] > slo[s, r]:
                searched = True
                break
        if searched:
            q0, q1 = _spans(h[s], k[s], dom, margin, dry_k, s0, s1, slo[s], shi[s], jlo[s], jhi[s])
        else:
            q0, q1 = _spans(h[s], k[s], dom, margin, dry_k, 0, ny, all_lo, all_hi, jlo[s], jhi[s])
        if q1 > q0:
            u0, u1 = min(u0, q0), max(u1, q1)
    if u1 <= u0:
        return 0, 0
    return u0, u1


def sample_spans(h, k, dom, margin: int, active, within=None, dry_k=True):
    """Each ``active`` sample's :func:`wet_spans` in one array: the per-sample region a
    batched sub-step sweeps (each sample the cells its one-sample run sweeps).

    Parameters
    ----------
    h, k : numpy.ndarray
        Flow thickness (m) and earth-pressure coefficient, (S, rows, cols).
    dom : numpy.ndarray
        Flow domain (non-zero inside), (rows, cols).
    margin : int
        Cells added around the wet cells.
    active : array_like of bool
        (S,) the samples to cover (the others get empty spans).
    within : tuple or None
        The last call's result, if every active sample's wet cells lie in its own spans
        there (one sub-step since, the margin covering the scheme's reach): only those are
        searched (a sample with empty spans there: the whole grid). Default the whole grid.
    dry_k : bool, optional
        As :func:`wet_spans`.

    Returns
    -------
    tuple or None
        ``(r0, r1, jlo, jhi)`` with (S, rows) spans: sample s's row r covers columns
        ``jlo[s, r] <= c < jhi[s, r]``, rows ``r0 <= r < r1`` the union of the samples' rows
        (the form of a batched ``@fused`` call's ``region=``); None when no active sample
        is wet.

    Examples
    --------
    >>> import numpy as np
    >>> h = np.zeros((2, 6, 8)); h[0, 1, 1] = h[1, 3, 4] = 1.0
    >>> r0, r1, jlo, jhi = sample_spans(h, np.ones_like(h), np.ones((6, 8)), 1, [True, True])
    >>> r0, r1, jlo[:, :r1].tolist(), jhi[:, :r1].tolist()
    (0, 5, [[0, 0, 0, 0, 0], [0, 0, 3, 3, 3]], [[3, 3, 3, 0, 0], [0, 0, 6, 6, 6]])
    >>> one = wet_spans(h[1], np.ones((6, 8)), np.ones((6, 8)), 1)
    >>> bool((one[2] == jlo[1]).all() and (one[3] == jhi[1]).all())
    True
    >>> sample_spans(h, np.ones_like(h), np.ones((6, 8)), 1, [False, False]) is None
    True
    """
    S, ny, nx = h.shape
    if within is None:
        within = (0, ny, np.zeros((S, ny), np.int64), np.zeros((S, ny), np.int64))
    jlo, jhi = np.zeros((S, ny), np.int64), np.zeros((S, ny), np.int64)
    act = np.ascontiguousarray(active, dtype=np.bool_)
    r0, r1 = _sample_spans(h, k, dom, int(margin), bool(dry_k), act, *within, jlo, jhi)
    if r1 == 0:
        return None
    return r0, r1, jlo, jhi


class Window:
    """A rectangular part ``(r0, r1, c0, c1)`` of a grid: :meth:`cut` makes Fields of it,
    :meth:`put` writes a window Field back into the full array.

    Parameters
    ----------
    grid : Grid
        The full grid.
    box : tuple of int
        ``(r0, r1, c0, c1)``, inclusive, as returned by :func:`wet_box`.

    Examples
    --------
    >>> from maplang.grid import Grid
    >>> g = Grid.from_origin(0.0, 50.0, 10.0, (5, 6))
    >>> w = Window(g, (1, 3, 2, 4))
    >>> w.grid.shape, w.cells, w.full
    ((3, 3), 9, False)
    """

    def __init__(self, grid: Grid, box):
        self.box = box
        r0, r1, c0, c1 = box
        self.slices = (slice(r0, r1 + 1), slice(c0, c1 + 1))
        west, north = grid.transform @ (c0, r0)
        self.grid = Grid.from_origin(
            west, north, grid.cellsize, (r1 - r0 + 1, c1 - c0 + 1), crs=grid.crs
        )
        self.full = box == (0, grid.shape[0] - 1, 0, grid.shape[1] - 1)

    @property
    def cells(self) -> int:
        """Number of cells in the window.

        Returns
        -------
        int

        Examples
        --------
        >>> from maplang.grid import Grid
        >>> Window(Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), (0, 1, 0, 0)).cells
        2
        """
        return self.grid.shape[0] * self.grid.shape[1]

    def cut(self, a, scale=ValueScale.SCALAR) -> Field:
        """The window of ``a`` (a Field or an array) as a Field on the window's grid.

        Parameters
        ----------
        a : Field or numpy.ndarray
            Values on the full grid.
        scale : ValueScale
            Value scale of the result when ``a`` is an array (a Field keeps its own).

        Returns
        -------
        Field
            A contiguous copy of the window, on :attr:`grid`.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.grid import Grid
        >>> w = Window(Grid.from_origin(0.0, 30.0, 10.0, (3, 3)), (1, 2, 1, 2))
        >>> w.cut(np.arange(9.0).reshape(3, 3))._data
        array([[4., 5.],
               [7., 8.]])
        """
        arr = a._data if isinstance(a, Field) else a
        if isinstance(a, Field):
            scale = a.scale
        return Field(np.ascontiguousarray(arr[self.slices]), self.grid, scale)

    def put(self, target: Field, value: Field) -> None:
        """Write ``value`` (a Field on the window) into ``target``'s window, in place.

        Parameters
        ----------
        target : Field
            Field on the full grid, changed in place.
        value : Field
            Field on the window's grid.

        Returns
        -------
        None

        Examples
        --------
        >>> import numpy as np
        >>> from maplang.field import Field, ValueScale
        >>> from maplang.grid import Grid
        >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
        >>> w = Window(g, (0, 0, 1, 1))
        >>> full = Field(np.zeros((2, 2)), g, ValueScale.SCALAR)
        >>> w.put(full, w.cut(np.ones((2, 2))))
        >>> full._data
        array([[0., 1.],
               [0., 0.]])
        """
        target._data[self.slices] = value._data
