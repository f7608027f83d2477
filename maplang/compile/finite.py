"""The input check of the finite mode of ``@fused`` (``@fused(finite=True)``, docs/fused.md).

A finite-mode function promises that its Field arguments and numbers hold no missing value
(MV) and no infinity; its kernels then contain no MV test at all. Each call checks that
promise where the kernels read: every Field argument over the rows and columns of the call's
region grown by how far the kernels reach beyond it (the whole map without ``region=``), and
every number. A cell that breaks it raises :class:`MissingValueError` naming the argument
and the first such cell. The scan is one compiled pass per array (``|x| < inf`` for floats,
the sentinel for integers and booleans; rows in parallel), a few percent of a heavy
sub-step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..errors import InputError

__all__ = ["MissingValueError", "check_box", "check_inputs"]


class MissingValueError(InputError):
    """A Field argument or number of a finite-mode ``@fused`` function holds a missing value
    (or an infinity), which that mode's kernels do not test for: fill it, or call a function
    without ``finite=True``.

    Examples
    --------
    >>> str(MissingValueError("step: argument h holds NaN at row 2, col 3 (finite=True)"))
    'step: argument h holds NaN at row 2, col 3 (finite=True)'
    """


@njit(parallel=True, cache=True, nogil=True)
def _bad_rows(a, sentinel, r0, r1, c0, c1):  # pragma: no cover - compiled
    """Per (sample, row) of ``a[:, r0:r1, c0:c1]``: 1 where a cell is non-finite (floats) or
    equals ``sentinel`` (integers), else 0. Rows in parallel; each row an or-reduction
    that vectorises."""
    n = r1 - r0
    bad = np.zeros(a.shape[0] * n, np.uint8)
    for i in prange(a.shape[0] * n):
        s, r = np.uint64(i // n), np.uint64(r0 + i % n)
        b = False
        if a.dtype.kind == "f":  # (a compile-time choice)
            for c in range(c0, c1):
                b |= not (math.fabs(a[s, r, np.uint64(c)]) < np.inf)
        else:
            for c in range(c0, c1):
                b |= a[s, r, np.uint64(c)] == sentinel
        bad[i] = b
    return bad


_SENTINEL = {np.dtype(np.uint8): 255, np.dtype(np.int32): -(2**31)}


def check_box(name: str, arg: str, a: np.ndarray, box) -> None:
    """Raise :class:`MissingValueError` where ``a`` (rows, cols) or (S, rows, cols) holds MV
    or an infinity inside ``box``.

    Parameters
    ----------
    name : str
        The fused function's name (for the message).
    arg : str
        The argument's name.
    a : numpy.ndarray
        Its cells.
    box : tuple of int
        ``(r0, r1, c0, c1)``: the rows and columns checked.

    Raises
    ------
    MissingValueError
        The first offending cell, by sample, row and column.

    Examples
    --------
    >>> a = np.zeros((3, 4)); a[2, 1] = np.nan
    >>> check_box("f", "h", a, (0, 2, 0, 4))  # row 2 is outside the box: fine
    >>> check_box("f", "h", a, (0, 3, 0, 4))
    Traceback (most recent call last):
    ...
    maplang.compile.finite.MissingValueError: f: argument h holds NaN at row 2, col 1 (finite=True)
    """
    v = a if a.ndim == 3 else a.reshape((1, *a.shape))
    r0, r1, c0, c1 = box
    if r1 <= r0 or c1 <= c0:
        return
    if v.dtype.kind == "f":
        sentinel = v.dtype.type(0)
    elif v.dtype in _SENTINEL:
        sentinel = v.dtype.type(_SENTINEL[v.dtype])
    else:
        return
    bad = _bad_rows(v, sentinel, r0, r1, c0, c1)
    if not bad.any():
        return
    i = int(np.argmax(bad))
    s, r = divmod(i, r1 - r0)
    r += r0
    row = v[s, r, c0:c1]
    c = c0 + int(np.argmax(~np.isfinite(row) if v.dtype.kind == "f" else row == sentinel))
    where = f"sample {s}, row {r}, col {c}" if a.ndim == 3 else f"row {r}, col {c}"
    x = v[s, r, c]
    what = "NaN" if x != x else repr(float(x)) if v.dtype.kind == "f" else "the missing value"
    raise MissingValueError(f"{name}: argument {arg} holds {what} at {where} (finite=True)")


def _box(region, reach: int, nr: int, nc: int):
    """Bounding (r0, r1, c0, c1) of ``region`` grown by ``reach`` cells, clipped to the map."""
    if region is None or reach >= max(nr, nc):
        return 0, nr, 0, nc
    r0, r1, a, b = region
    r0, r1 = int(r0), int(r1)
    if np.ndim(a) == 0:
        c0, c1 = int(a), int(b)
    else:
        lo, hi = np.asarray(a), np.asarray(b)
        if len(lo) == nr:
            lo, hi = lo[r0:r1], hi[r0:r1]
        on = hi > lo
        if not on.any():
            return 0, 0, 0, 0
        c0, c1 = int(lo[on].min()), int(hi[on].max())
    if r1 <= r0 or c1 <= c0:
        return 0, 0, 0, 0
    return max(r0 - reach, 0), min(r1 + reach, nr), max(c0 - reach, 0), min(c1 + reach, nc)


def check_inputs(name, names, fields, numbers, region, reach, shape) -> None:
    """Check the finite mode's promise for one call (see the module docstring).

    Parameters
    ----------
    name : str
        The fused function's name.
    names : dict
        Argument name -> ``("F", index into fields)`` or ``("N", index into numbers)``.
    fields : list
        The Field (or FieldBatch) arguments.
    numbers : list
        The numbers (or per-sample arrays).
    region : tuple or None
        The call's ``region=``.
    reach : int
        How many cells beyond the region the kernels read.
    shape : tuple of int
        ``(rows, cols)`` of the grid.

    Raises
    ------
    MissingValueError
        A Field argument holds MV or an infinity where the kernels read, or a number is
        not finite.

    Examples
    --------
    >>> a = np.ones((4, 4)); a[0, 0] = np.nan
    >>> class F:  # a Field's array
    ...     _data = a
    >>> check_inputs("f", {"h": ("F", 0)}, [F], [], (2, 4, 0, 4), 1, (4, 4))  # rows 1-3
    >>> check_inputs("f", {"dt": ("N", 0)}, [], [math.inf], None, 0, (4, 4))
    Traceback (most recent call last):
    ...
    maplang.compile.finite.MissingValueError: f: number dt is inf (finite=True)
    """
    box = _box(region, reach, *shape)
    for arg, (kind, i) in names.items():
        if kind == "F":
            check_box(name, arg, fields[i]._data, box)
            continue
        v = numbers[i]
        if isinstance(v, np.ndarray):
            bad = ~np.isfinite(v) if v.dtype.kind == "f" else np.zeros(v.shape, bool)
            if bad.any():
                s = int(np.argmax(bad))
                raise MissingValueError(
                    f"{name}: number {arg} is {float(v[s])!r} for sample {s} (finite=True)"
                )
        elif isinstance(v, float) and not math.isfinite(v):
            raise MissingValueError(f"{name}: number {arg} is {v!r} (finite=True)")
