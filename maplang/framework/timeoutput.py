"""Time series at points, written as CSV (PCRaster's ``TimeoutputTimeseries``), and values of
a Field at map coordinates.

``TimeoutputTimeseries("h_gauges", self, idMap)`` in ``initial()``, then ``ts.sample(field)`` in
every ``dynamic()``: one row per time step, one column per location. The locations are

* a nominal/ordinal/boolean Field (``idMap``: cells with id ``k`` form location ``k``; boolean
  true cells form location 1), or a path to such a map;
* a :class:`~maplang.framework.parameters.Points` value, ``(("D", x, y), ...)``: one cell per
  point, columns named by the points;
* a list of ``(x, y)`` map coordinates (locations 1, 2, ... in order);
* None: the whole map is one location.

As in PCRaster, a scalar/directional variable gives the mean of the location's cells with a
value, other scales the most frequent value (ties: the smallest).

The CSV convention (one for every model): file ``OUT/[<sample>/]<name>.csv``, header
``timestep,<label>,<label>,...`` where a label is the location id (``1,2,...``) or the point's
name; one row per time step from the first to the last (a step without a sample gives ``nan``;
after ``stop()`` the rows end at the last sampled step); values as Python floats, ``nan`` for a
missing value. It is written atomically when the time loop ends.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_text
from ..field import Field, ValueScale
from .base import FrameworkError, context

__all__ = ["TimeoutputTimeseries", "values_at"]


def values_at(field: Field, points) -> np.ndarray:
    """Values of ``field`` at map coordinates.

    Parameters
    ----------
    field : Field
    points : sequence of (x, y), or a Points value ((name, x, y), ...)
        Map coordinates in the field's CRS.

    Returns
    -------
    numpy.ndarray
        float64, one value per point; NaN for a missing value. Raises ValueError naming the
        point when it lies outside the grid.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    >>> f = Field.from_numpy(np.array([[1.0, 2.0], [3.0, np.nan]]), like=g)
    >>> values_at(f, [(15.0, 15.0), (5.0, 5.0), (15.0, 5.0)])
    array([ 2.,  3., nan])
    """
    if _is_named(points):
        points = [(x, y) for _, x, y in points]
    rows, cols = _cells(field.grid, points)
    data = field.values[rows, cols]
    out = data.astype(np.float64)
    if field.scale.is_float:
        return out
    out[data == field.scale.mv] = np.nan
    return out


def _is_named(points) -> bool:
    return (
        isinstance(points, list | tuple)
        and len(points) > 0
        and all(
            isinstance(p, list | tuple) and len(p) == 3 and isinstance(p[0], str) for p in points
        )
    )


def _cells(grid, points):
    pts = list(points)
    rc = [grid.index(float(x), float(y)) for x, y in pts]
    if not rc:
        raise ValueError("values_at: no points given")
    rows, cols = zip(*rc, strict=True)
    return np.asarray(rows), np.asarray(cols)


def _ids_from(id_map, grid) -> tuple[np.ndarray, int]:
    """Flat int array of location ids (0 = none) and the number of locations."""
    if _is_named(id_map):
        id_map = [(x, y) for _, x, y in id_map]
    if isinstance(id_map, Field):
        grid.check_same(id_map.grid, "TimeoutputTimeseries idMap and sampled Field")
        if id_map.scale not in (ValueScale.NOMINAL, ValueScale.ORDINAL, ValueScale.BOOLEAN):
            raise FrameworkError(
                f"TimeoutputTimeseries: idMap must be nominal, ordinal or boolean, got "
                f"{id_map.scale}"
            )
        ids = id_map.values.astype(np.int64).reshape(-1)
        ids[id_map.mask.reshape(-1)] = 0
        ids[ids < 0] = 0
        return ids, int(ids.max(initial=0))
    rows, cols = _cells(grid, id_map)
    ids = np.zeros(grid.shape, dtype=np.int64)
    ids[rows[::-1], cols[::-1]] = np.arange(len(rows), 0, -1)  # first point wins a shared cell
    return ids.reshape(-1), len(rows)


class TimeoutputTimeseries:
    """Collect a variable at locations every time step; write ``<name>.csv`` at the end.

    Parameters
    ----------
    tssFilename : str
        Output name relative to the output folder (a suffix such as ``.tss`` becomes
        ``.csv``).
    model : DynamicModel
        The running model (``self``).
    idMap : Field, str, Points value, list of (x, y), or None
        The locations (see the module doc).
    noHeader : bool
        Write no header row.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import DynamicFramework, DynamicModel, Field, Grid
    >>> class Rise(DynamicModel):
    ...     def initial(self):
    ...         g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    ...         self.h = Field.from_numpy(np.array([[1.0, 2.0], [3.0, 4.0]]), like=g)
    ...         self.ts = TimeoutputTimeseries("h", self, (("top", 5.0, 15.0), ("low", 15, 5)))
    ...     def dynamic(self):
    ...         self.ts.sample(self.h * self.currentTimeStep())
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> DynamicFramework(Rise(), 2, out=out, quiet=True).run()
    0
    >>> print((out / "h.csv").read_text().strip())
    timestep,top,low
    1,1.0,4.0
    2,2.0,8.0
    """

    def __init__(self, tssFilename, model, idMap=None, noHeader=False):
        if not isinstance(tssFilename, str | os.PathLike):
            raise TypeError("TimeoutputTimeseries: tssFilename must be a string")
        name = Path(os.fspath(tssFilename))
        if name.is_absolute():
            raise FrameworkError(
                f"TimeoutputTimeseries({str(name)!r}): give a name relative to the output folder"
            )
        self._name = name.with_suffix(".csv")
        self._model = model
        self._header = not noHeader
        if isinstance(idMap, str | os.PathLike):
            idMap = model.readmap(idMap)
        self._labels = [p[0] for p in idMap] if _is_named(idMap) else None
        self._locations = idMap
        self._ids = None
        self._nloc = 1
        self._rows: dict[int, list] = {}
        self._written = False
        context(model).timeseries.append(self)

    def _setup(self, field: Field):
        if self._locations is None:
            self._ids = np.ones(field.grid.shape[0] * field.grid.shape[1], dtype=np.int64)
            self._nloc = 1
        else:
            self._ids, self._nloc = _ids_from(self._locations, field.grid)
        self._grid = field.grid

    def sample(self, expression: Field) -> None:
        """Store the value(s) of ``expression`` at the locations for the current time step.

        Parameters
        ----------
        expression : Field
            The variable; every call must give a Field on the same grid.

        Returns
        -------
        None

        Raises
        ------
        TypeError
            Not a Field.
        GridMismatchError
            A Field on another grid than the first call's.

        Examples
        --------
        See :class:`TimeoutputTimeseries`.
        """
        if not isinstance(expression, Field):
            raise TypeError(
                f"TimeoutputTimeseries.sample: expected a Field, got {type(expression).__name__}"
            )
        if self._ids is None:
            self._setup(expression)
        else:
            self._grid.check_same(expression.grid, "TimeoutputTimeseries samples")
        step = self._model.currentTimeStep()
        self._rows[step] = _location_values(expression, self._ids, self._nloc)

    def write(self) -> Path | None:
        """Write the CSV (atomically); called by the framework when the time loop ends.

        One row per time step of the run; a step without a sample gets NaN (rows after a
        ``stop()`` are left out).

        Returns
        -------
        pathlib.Path or None
            The file written; None when already written or in a dry (FOSM) pass.

        Examples
        --------
        See :class:`TimeoutputTimeseries`.
        """
        ctx = context(self._model)
        if self._written or ctx.dry:
            return None
        self._written = True
        sdir = self._model._sample_dir()
        path = (sdir if sdir is not None else ctx.out_dir) / self._name
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        if self._header:
            w.writerow(["timestep", *(self._labels or range(1, self._nloc + 1))])
        for step in range(ctx.first_step, ctx.last_step + 1):
            if step not in self._rows:
                if ctx.stopped and step > max(self._rows, default=0):
                    break
                vals = [float("nan")] * self._nloc
            else:
                vals = self._rows[step]
            w.writerow([step, *(repr(float(v)) for v in vals)])
        atomic_write_text(path, buf.getvalue())
        return path


def _location_values(field: Field, ids: np.ndarray, nloc: int) -> list[float]:
    data = field.values.reshape(-1)
    valid = (ids > 0) & ~field.mask.reshape(-1)
    sel_ids = ids[valid]
    vals = data[valid]
    if field.scale.is_float:
        total = np.bincount(sel_ids, weights=vals.astype(np.float64), minlength=nloc + 1)
        count = np.bincount(sel_ids, minlength=nloc + 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = total / count
        return [float(v) for v in mean[1 : nloc + 1]]
    out = [float("nan")] * nloc
    if sel_ids.size:
        pairs, counts = np.unique(
            np.stack([sel_ids, vals.astype(np.int64)]), axis=1, return_counts=True
        )
        # per location: the value with the highest count; np.unique sorts by (id, value), so
        # the first maximum is the smallest value among ties
        order = np.lexsort((pairs[1], -counts, pairs[0]))
        first = np.unique(pairs[0][order], return_index=True)[1]
        for loc, val in zip(pairs[0][order][first], pairs[1][order][first], strict=True):
            if 1 <= loc <= nloc:
                out[int(loc) - 1] = float(val)
    return out
