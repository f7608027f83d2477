"""Active region of a runout sub-step: the wet cells' bounding rows and columns plus a margin.

A sub-step of an explicit scheme changes only cells within a few cells of the flow (mass and
momentum move at most one cell per stage). :func:`wet_box` gives the box that holds them and
:class:`Window` cuts Fields to it and writes results back, so a step written in map algebra
runs on the box instead of the grid. Cells outside the box are dry at the start of the step and
stay untouched, so the result equals a sweep of the whole grid bit for bit as long as the
margin covers the scheme's reach (``models/runout.py`` states its reach; the tests check it).
"""

from __future__ import annotations

import numpy as np

from ..field import Field, ValueScale
from ..grid import Grid

__all__ = ["Window", "wet_box"]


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
