"""A leading sample axis for ``@fused``: S samples on one grid in one kernel call.

A :class:`FieldBatch` holds S maps of one value scale on one grid as an (S, rows, cols)
array. A ``@fused`` function called with FieldBatch arguments runs the same traced graph for
every sample: FieldBatch arguments are per sample, Field arguments shared by all samples,
numbers shared, and 1-D arrays of length S per-sample numbers. Field results come back as
FieldBatch, number results as length-S arrays (map reductions are per sample). ``active=``
(boolean, length S) skips samples: their outputs are left untouched (in ``out=``) and cost
only the test of the flag.

Regions are per sample: ``region=(r0, r1, jlo, jhi)`` with (S, rows) span arrays gives each
sample its own columns in each row (rows r0..r1-1 being the union of the samples' rows), so a
batch sweeps what each sample alone would, not the union of their regions. A box region or
1-D spans are the same for every sample.

Kernels loop over (sample, row) pairs in ``prange`` and over columns inside, so the work is
parallelised over samples and rows and vectorised along rows; each sample's arithmetic is
exactly that of a one-sample call (the tests require bit-identical results). Numbers
computed between kernels (``dt / dx``, results of reductions) are evaluated per sample in
Python: cheap next to the kernels for grids of thousands of cells and more.
"""

from __future__ import annotations

import operator

import numpy as np
from numba import njit

from ..field import Field, ValueScale, as_scale
from ..ops import zonal
from .codegen import Backend, index
from .plan import FULL
from .runtime import Executable, _Call, _eager_result

__all__ = ["BatchBackend", "BatchExecutable", "FieldBatch", "batched_names"]


class FieldBatch:
    """S Fields of one value scale on one grid, stored as one (S, rows, cols) array.

    Parameters
    ----------
    data : numpy.ndarray
        (S, rows, cols) array of the value scale's storage dtype (missing values as that
        scale's MV: NaN for scalar and directional), not copied.
    grid : Grid
        The grid shared by all samples.
    scale : ValueScale or str
        The value scale of every sample.

    Returns
    -------
    FieldBatch

    Raises
    ------
    ValueError
        ``data`` is not 3-D with the grid's shape, or its dtype is not the scale's.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Grid
    >>> b = FieldBatch(np.zeros((3, 2, 2)), Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), "scalar")
    >>> b.samples, b.scale.name
    (3, 'SCALAR')
    >>> FieldBatch(np.zeros((3, 2, 2), np.int32), b.grid, "scalar")
    Traceback (most recent call last):
    ...
    ValueError: FieldBatch: dtype int32 is not float64 (scalar)
    """

    def __init__(self, data: np.ndarray, grid, scale):
        scale = as_scale(scale)
        data = np.asarray(data)
        if data.ndim != 3 or data.shape[1:] != grid.shape:
            raise ValueError(f"FieldBatch: data shape {data.shape} is not (S, {grid.shape})")
        if data.dtype != scale.dtype:
            raise ValueError(f"FieldBatch: dtype {data.dtype} is not {scale.dtype} ({scale})")
        self._data, self.grid, self.scale = data, grid, scale

    @classmethod
    def from_fields(cls, fields) -> FieldBatch:
        """Stack Fields of one grid and value scale into a batch (a copy).

        Parameters
        ----------
        fields : iterable of Field
            At least one Field; all on the same grid with the same value scale.

        Returns
        -------
        FieldBatch
            ``len(fields)`` samples, sample i a copy of ``fields[i]``.

        Raises
        ------
        ValueError
            No Fields, or their grids or value scales differ.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> a = Field.from_numpy(np.array([[1.0, 2.0], [np.nan, 4.0]]),
        ...                      like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
        >>> b = FieldBatch.from_fields([a, a + 1.0])
        >>> b.samples, b.sample(1).values.tolist()
        (2, [[2.0, 3.0], [nan, 5.0]])
        """
        fields = list(fields)
        if not fields:
            raise ValueError("FieldBatch.from_fields needs at least one Field")
        g, vs = fields[0].grid, fields[0].scale
        for f in fields[1:]:
            g.check_same(f.grid, "FieldBatch.from_fields")
            if f.scale is not vs:
                raise ValueError(f"FieldBatch.from_fields: scales {vs} and {f.scale} differ")
        return cls(np.stack([f._data for f in fields]), g, vs)

    @classmethod
    def full(cls, value, like, samples: int, scale=ValueScale.SCALAR) -> FieldBatch:
        """A batch with every cell of every sample set to ``value``.

        Parameters
        ----------
        value : number
            The cell value (in the value scale's storage dtype).
        like : Field, FieldBatch or Grid
            Where the grid comes from.
        samples : int
            Number of samples S.
        scale : ValueScale or str, optional
            Value scale (default scalar).

        Returns
        -------
        FieldBatch

        Examples
        --------
        >>> from maplang import Grid
        >>> b = FieldBatch.full(0.5, Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), samples=2)
        >>> b.samples, b.dtype.name, b.sample(0).values.tolist()
        (2, 'float64', [[0.5, 0.5], [0.5, 0.5]])
        """
        grid = like.grid if hasattr(like, "grid") else like
        vs = as_scale(scale)
        return cls(np.full((samples, *grid.shape), value, dtype=vs.dtype), grid, vs)

    @property
    def samples(self) -> int:
        """Number of samples S.

        Returns
        -------
        int

        Examples
        --------
        >>> from maplang import Grid
        >>> FieldBatch.full(0.0, Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), samples=4).samples
        4
        """
        return self._data.shape[0]

    @property
    def dtype(self):
        """Storage dtype of the cells (the value scale's).

        Returns
        -------
        numpy.dtype

        Examples
        --------
        >>> from maplang import Grid
        >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
        >>> FieldBatch.full(1, g, samples=2, scale="nominal").dtype.name
        'int32'
        """
        return self._data.dtype

    def sample(self, i: int) -> Field:
        """Sample i as a Field (a view: writes go to the batch).

        Parameters
        ----------
        i : int
            Sample index, ``0 <= i < samples`` (negative counts from the end).

        Returns
        -------
        Field
            Sharing memory with the batch.

        Examples
        --------
        >>> from maplang import Grid
        >>> from maplang.compile.api import fused
        >>> @fused
        ... def plus_one(a):
        ...     return a + 1.0
        >>> b = FieldBatch.full(0.0, Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), samples=2)
        >>> s1 = b.sample(1)
        >>> _ = plus_one(s1, out=s1)  # writes into sample 1 of b
        >>> b.sample(1).values.tolist(), b.sample(0).values.tolist()
        ([[1.0, 1.0], [1.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]])
        """
        return Field(self._data[i], self.grid, self.scale)

    def copy(self) -> FieldBatch:
        """An independent copy (same grid and value scale, copied data).

        Returns
        -------
        FieldBatch

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Grid
        >>> b = FieldBatch.full(1.0, Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), samples=2)
        >>> c = b.copy()
        >>> np.shares_memory(c.sample(0).values, b.sample(0).values), c.samples
        (False, 2)
        """
        return FieldBatch(self._data.copy(), self.grid, self.scale)

    def __repr__(self) -> str:
        return f"FieldBatch({self.samples} x {self.scale}, {self.grid})"


class BatchBackend(Backend):
    """CPU backend with a leading sample index ``smp`` on batched arrays and numbers.

    Parameters
    ----------
    batched : set of str
        Names of the (S, rows, cols) arrays (:func:`batched_names`); output arrays
        (``o<j>``) always carry the sample axis.

    Examples
    --------
    >>> b = BatchBackend({"a0"})
    >>> b.row_index, b.extra_args
    ('smp, r', ['active'])
    """

    row_index = "smp, r"
    span_index = "smp, r"  # (S, rows) spans: each sample its own columns
    extra_args = ["active"]

    def __init__(self, batched: set):
        self.batched = batched  # names of (S, rows, cols) arrays

    # the sample index is unsigned like the row and column ones: Numba adds negative-index
    # wraparound to a signed index, which keeps LLVM from vectorising the column loop
    def scalar(self, name: str) -> str:
        """Source of the per-sample number ``name``: its element for sample ``smp``.

        Parameters
        ----------
        name : str
            The argument (``"s2"``), a length-S array in a batch kernel.

        Returns
        -------
        str
            The indexing expression.

        Examples
        --------
        >>> BatchBackend(set()).scalar("s2")
        's2[np.uint64(smp)]'
        """
        return f"{name}[np.uint64(smp)]"

    def read(self, array: str, off, clamp: bool = False) -> str:
        """Source reading ``array`` at offset ``off``: ``[smp, r, c]`` for batched arrays,
        ``[r, c]`` for shared ones.

        Parameters
        ----------
        array : str
            The array's name.
        off : tuple of int
            The ``(row, column)`` offset.
        clamp : bool, optional
            Clamp the indices into the map (bounds-checked code).

        Returns
        -------
        str
            The indexing expression.

        Examples
        --------
        >>> b = BatchBackend({"a0"})
        >>> b.read("a0", (0, 1))
        'a0[np.uint64(smp), np.uint64(r), np.uint64(c + 1)]'
        >>> b.read("a1", (0, 1))
        'a1[np.uint64(r), np.uint64(c + 1)]'
        """
        if array in self.batched or array.startswith("o"):
            r, c = index("r", off[0], "nr", clamp), index("c", off[1], "nc", clamp)
            return f"{array}[np.uint64(smp), {r}, {c}]"
        return super().read(array, off, clamp)

    def cell(self, op: str, array: str, off) -> str:
        """Start of the call of focal cell function ``op`` on sample ``smp``'s map.

        Parameters
        ----------
        op : str
            The cell function without ``cell_``.
        array : str
            The array it reads.
        off : tuple of int
            The ``(row, column)`` offset.

        Returns
        -------
        str
            The call's source up to its constants.

        Examples
        --------
        >>> BatchBackend({"a0"}).cell("slope", "a0", (0, 0))
        'cell_slope(a0[smp], r, c, nr, nc'
        """
        a = f"{array}[smp]" if array in self.batched else array
        return super().cell(op, a, off)

    def stage_loop(self, row: str, args) -> list[str]:
        """Body of a batch stage kernel: one ``prange`` over (sample, row) pairs, skipping
        inactive samples.

        Parameters
        ----------
        row : str
            The row function's name.
        args : list of str
            Its arguments after the sample and row indices.

        Returns
        -------
        list of str
            Source lines.

        Examples
        --------
        >>> for line in BatchBackend(set()).stage_loop("row_0", ["nr", "nc"]):
        ...     print(line)
        nrow = er1 - er0
        for q in prange(active.shape[0] * nrow):
            smp = q // nrow
            if active[smp]:
                row_0(smp, er0 + q % nrow, nr, nc)
        """
        return [
            "nrow = er1 - er0",
            "for q in prange(active.shape[0] * nrow):",
            "    smp = q // nrow",
            "    if active[smp]:",
            f"        {row}(smp, er0 + q % nrow, {', '.join(args)})",
        ]


def _idx(var: str, d: int) -> str:
    return var if d == 0 else f"{var} + {d}" if d > 0 else f"{var} - {-d}"


def batched_names(plan, batched_inputs: set) -> set:
    """Array names that carry the sample axis: batched inputs, every scratch and eager result.

    Parameters
    ----------
    plan : Plan
        The kernel plan (:func:`maplang.compile.plan.build_plan`).
    batched_inputs : set of int
        Indices of the Field arguments that are FieldBatches.

    Returns
    -------
    set of str
        Generated-code array names (``a<node id>``) indexed ``[smp, r, c]``.

    Examples
    --------
    >>> from maplang import Field, Grid
    >>> from maplang.compile.plan import build_plan
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
    ...                           {"a": ("F", 0), "b": ("N", 0)})
    >>> plan = build_plan(graph, outputs, 1, 1)
    >>> batched_names(plan, {0}), batched_names(plan, set())
    ({'a0'}, set())
    """
    names = set()
    for n in plan.nodes:
        if n.kind == "input" and n.attrs["index"] in batched_inputs:
            names.add(f"a{n.id}")
        elif n.id in plan.scratch or n.kind == "eager":
            names.add(f"a{n.id}")
    return names


class BatchExecutable(Executable):
    """Runs a plan on S samples at once (see the module docstring).

    The step loop is :class:`~maplang.compile.runtime.Executable`'s; this class supplies the
    sample axis: (S, ...) buffers and outputs, per-sample numbers, the per-sample partials
    of reductions and eager operators run sample by sample.

    Parameters
    ----------
    plan : Plan
        The plan.
    module : module
        The generated module of :class:`BatchBackend` source.
    meta : dict
        Stage index -> ``(argument names, margin, array reads)``.
    grid : Grid
        The grid shared by the samples.
    input_scales : list of ValueScale
        Value scales of the Field arguments.

    Examples
    --------
    ``@fused`` builds one when called with FieldBatch arguments; by hand (compiles a small
    kernel on the first run):

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> from maplang.compile.cache import load
    >>> from maplang.compile.codegen import generate
    >>> from maplang.compile.plan import build_plan
    >>> from maplang.compile.trace import trace
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> x = Field.full(1.0, g)
    >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
    ...                           {"a": ("F", 0), "b": ("N", 0)})
    >>> plan = build_plan(graph, outputs, 1, 1)
    >>> source, meta = generate(plan, BatchBackend(batched_names(plan, {0})))
    >>> exe = BatchExecutable(plan, load(source)[0], meta, g, [x.scale])
    >>> xb = FieldBatch(np.stack([np.ones((3, 3)), np.full((3, 3), 2.0)]), g, "scalar")
    >>> exe.run_batch([xb._data], [np.array([2.0, 3.0])], 2, None)[0].sample(1).values[0, 0]
    np.float64(7.0)
    """

    def run_batch(self, arrays, numbers, S, active, out=None, region=None):
        """Perform the plan's steps for S samples (regions and in place as
        :meth:`~maplang.compile.runtime.Executable.run`).

        Parameters
        ----------
        arrays : list of numpy.ndarray
            The Field arguments' arrays: (S, rows, cols) for FieldBatches, (rows, cols) for
            shared Fields.
        numbers : list
            The number arguments: numbers (shared) or length-S arrays (per sample).
        S : int
            Number of samples.
        active : array_like of bool or None
            Length S: samples to compute (None: all); the others' outputs are left as they
            are.
        out : list of FieldBatch, optional
            Batches the field outputs are written into.
        region : tuple, optional
            ``(r0, r1, c0, c1)`` or ``(r0, r1, jlo, jhi)`` (default all cells), the same for
            every sample; or ``(r0, r1, jlo, jhi)`` with (S, rows) arrays: sample s computes
            columns ``jlo[s, r] <= c < jhi[s, r]`` of row r (an empty span outside its rows).

        Returns
        -------
        list
            One item per output: a FieldBatch (``out[j]`` when given), a length-S array of
            numbers, or a plain value.

        Raises
        ------
        ValueError
            ``active`` of the wrong length, or a bad region.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> from maplang.compile.cache import load
        >>> from maplang.compile.codegen import generate
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
        >>> x = Field.full(1.0, g)
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> source, meta = generate(plan, BatchBackend(batched_names(plan, {0})))
        >>> exe = BatchExecutable(plan, load(source)[0], meta, g, [x.scale])
        >>> xb = FieldBatch(np.stack([np.ones((3, 3)), np.full((3, 3), 2.0)]), g, "scalar")
        >>> out = FieldBatch(np.zeros((2, 3, 3)), g, "scalar")
        >>> _ = exe.run_batch([xb._data], [np.array([2.0, 3.0])], 2, [True, False], out=[out])
        >>> out._data[:, 0, 0].tolist()  # a * b + 1 for sample 0; sample 1 left untouched
        [3.0, 0.0]
        """
        active = (
            np.ones(S, np.uint8) if active is None else np.ascontiguousarray(active, dtype=np.uint8)
        )
        if active.shape != (S,):
            raise ValueError(f"fused: active= must have one flag per sample ({S})")
        call = _Call(self, _one_region(region), lead=(S,))
        if _per_sample(region):  # rows checked by _Call; the spans are not one box
            call.box, call.full = None, False
        tiles = self.__dict__.setdefault("_tiles", {})
        call.jlo, call.jhi = _sample_spans(region, call, S, tiles)
        call.active = active
        call.samples = np.flatnonzero(active)  # what the per-sample steps and copy-back run
        call.env["active"] = active
        return self._drive(call, arrays, numbers, out)

    def _extent(self, call, margin):
        """``(er0, er1, ejlo, ejhi)`` of a stage with halo ``margin``: each sample's spans
        grown (:func:`~maplang.compile.runtime._extent` per sample), rows their union."""
        if margin == (0, 0, 0, 0):
            return call.r0, call.r1, call.jlo, call.jhi
        key = (call.box, margin, call.lead, call.nr, call.nc)
        ext = None if call.box is None else self._extents.get(key)
        if ext is None:
            top, bot, left, right = (min(m, FULL) for m in margin)
            nr, nc = call.nr, call.nc
            if top >= nr or bot >= nr or left >= nc or right >= nc:
                S = call.lead[0]
                ext = 0, nr, np.zeros((S, nr), np.int64), np.full((S, nr), nc, np.int64)
            else:
                ext = _grown_samples(
                    call.r0, call.r1, call.jlo, call.jhi, top, bot, left, right, nr, nc
                )
            if call.box is not None:
                self._remember(self._extents, key, ext)
        return ext

    def _copy_back(self, call):
        for buf, dst in call.copy_back:  # one call per output for all active samples
            _copy_sample_spans(buf, dst, call.samples, call.r0, call.r1, call.jlo, call.jhi)

    def _constants(self, call):
        """The plan's constants as length-S arrays (made once per S; never written)."""
        S = call.lead[0]
        cache = getattr(self._local, "consts", None)
        if cache is None or cache[0] != S:
            arrays = {nid: np.full(S, v) for nid, v in self._consts.items()}
            cache = self._local.consts = (S, arrays)
        return cache[1]

    def _number_arg(self, call, value):
        return value if isinstance(value, np.ndarray) else np.full(call.lead[0], value)

    def _number(self, call, n, fn, ids):
        args = [call.vals[i] for i in ids]
        if fn in _ELEMENTWISE:  # the same IEEE operation on every sample at once
            with np.errstate(all="ignore"):
                return _ELEMENTWISE[fn](*args)
        on = call.samples
        got = _vectorised(fn, args, on)
        if got is not None:
            return got
        args = [a.tuples() if isinstance(a, _Pairs) else a for a in args]
        res = np.empty(call.lead[0], dtype=object)
        for s in on:
            res[s] = fn(*[a[s] for a in args])
        return _typed(res, on, n.dtype)

    def _reduce(self, call, n):
        pv, pn = call.env[f"pv{n.id}"], call.env[f"pn{n.id}"]
        op, r0, r1 = n.attrs["op"], call.r0, call.r1
        if op in ("sum", "count"):
            pair = _combine_sum_batch(pv.astype(np.float64), pn, r0, r1, call.active)
        else:
            pair = _combine_extreme_batch(pv, pn, r0, r1, call.active, op == "max")
        return _Pairs(*pair)

    def _eager(self, call, n):
        env, vals = call.env, call.vals
        res = env.get(f"a{n.id}")
        if res is None:
            res = env[f"a{n.id}"] = np.empty((*call.lead, call.nr, call.nc), dtype=n.dtype)

        def array(i, s):  # a shared Field's array has no sample axis
            a = env[f"a{i}"]
            return a[s] if a.ndim == 3 else a

        def number(nid, s):
            v = vals[nid]
            return v.tuples()[s] if isinstance(v, _Pairs) else v[s]

        for s in call.samples:
            res[s] = _eager_result(n, lambda i, s=s: array(i, s), lambda i, s=s: number(i, s))

    def _field(self, array, o):
        return FieldBatch(array, self.grid, o.scale)

    def _number_result(self, value):
        return value.tuples() if isinstance(value, _Pairs) else np.array(value)


_ELEMENTWISE = {
    float: lambda a: np.asarray(a, dtype=np.float64),
    operator.add: np.add,
    operator.sub: np.subtract,
    operator.mul: np.multiply,
    operator.neg: np.negative,
    abs: np.abs,
}


class _Pairs:
    """Per-sample results of a map reduction: (S,) values and (S,) counts of defined cells
    (what one-sample code holds as a ``(value, count)`` tuple)."""

    def __init__(self, value, count):
        self.value, self.count = value, count

    def tuples(self):
        out = np.empty(len(self.count), dtype=object)
        for s in range(len(self.count)):
            out[s] = (self.value[s], self.count[s])
        return out


def _per_sample(region) -> bool:
    """Whether ``region`` gives each sample its own (S, rows) spans."""
    return region is not None and len(region) == 4 and np.ndim(region[2]) == 2


def _one_region(region):
    """The region as one-sample code checks it: (S, rows) spans by their row range only."""
    return (region[0], region[1], 0, 0) if _per_sample(region) else region


def _sample_spans(region, call, S, tiles):
    """(S, rows) column spans of each sample: the region's own, or the shared ones tiled.
    ValueError naming ``region`` when (S, rows) spans have the wrong shape or lie off the
    map."""
    nr, nc = call.nr, call.nc
    if not _per_sample(region):
        key = (call.box, S, nr, nc)
        tiled = None if call.box is None else tiles.get(key)
        if tiled is None:
            tiled = (
                np.ascontiguousarray(np.broadcast_to(call.jlo, (S, nr))),
                np.ascontiguousarray(np.broadcast_to(call.jhi, (S, nr))),
            )
            if call.box is not None:
                if len(tiles) > 256:
                    tiles.clear()
                tiles[key] = tiled
        return tiled
    jlo = np.ascontiguousarray(region[2], dtype=np.int64)
    jhi = np.ascontiguousarray(region[3], dtype=np.int64)
    if jlo.shape != (S, nr) or jhi.shape != (S, nr):
        raise ValueError(f"fused: per-sample region spans must be ({S}, {nr}) arrays")
    if (jlo < 0).any() or (jhi > nc).any():
        raise ValueError(f"fused: region spans outside the map's columns 0..{nc}")
    rows = np.zeros(nr, bool)
    rows[call.r0 : call.r1] = True
    return np.where(rows, jlo, 0), np.where(rows, np.maximum(jhi, jlo), 0)


@njit(cache=True)
def _grown_samples(r0, r1, jlo, jhi, top, bot, left, right, nr, nc):
    """Each sample's spans grown by the halo margin (runtime._grown per sample); the rows
    of the union."""
    S = jlo.shape[0]
    lo = np.zeros((S, nr), np.int64)
    hi = np.zeros((S, nr), np.int64)
    er0, er1 = max(0, r0 - top), min(nr, r1 + bot)
    for s in range(S):
        for q in range(er0, er1):
            a, b = nc, 0
            for t in range(max(r0, q - bot), min(r1, q + top + 1)):
                if jhi[s, t] > jlo[s, t]:
                    a, b = min(a, jlo[s, t]), max(b, jhi[s, t])
            if b > a:
                lo[s, q], hi[s, q] = max(a - left, 0), min(b + right, nc)
    return er0, er1, lo, hi


@njit(cache=True)
def _copy_sample_spans(src, dst, samples, r0, r1, jlo, jhi):
    """``dst[s, r, c] = src[s, r, c]`` for the samples ``samples`` and their spans' cells."""
    for s in samples:
        for r in range(r0, r1):
            for c in range(jlo[s, r], jhi[s, r]):
                dst[s, r, c] = src[s, r, c]


@njit(cache=True)
def _combine_sum_batch(pv, pn, r0, r1, active):
    """Per active sample, the row-order sum of the per-row partials (runtime._combine_sum)."""
    S = pv.shape[0]
    total = np.zeros(S)
    count = np.zeros(S, np.int64)
    for s in range(S):
        if not active[s]:
            continue
        t = 0.0
        n = 0
        for r in range(r0, r1):
            if pn[s, r]:
                t += pv[s, r]
                n += pn[s, r]
        total[s], count[s] = t, n
    return total, count


@njit(cache=True)
def _combine_extreme_batch(pv, pn, r0, r1, active, want_max):
    """Per active sample, the extreme of the per-row partials (runtime._combine_extreme)."""
    S = pv.shape[0]
    best = np.zeros(S, pv.dtype)
    count = np.zeros(S, np.int64)
    for s in range(S):
        if not active[s]:
            continue
        b = pv[s, r0] if r1 > r0 else pv[s, 0]
        n = 0
        for r in range(r0, r1):
            if pn[s, r] == 0:
                continue
            v = pv[s, r]
            if n == 0 or (v > b if want_max else v < b):
                b = v
            n += pn[s, r]
        best[s], count[s] = b, n
    return best, count


def _vectorised(fn, args, on):
    """``fn`` on every sample at once where that is the one-sample operation exactly:
    the results of reductions (``maptotal``, ``mapmaximum``/``mapminimum`` of a scalar,
    ``mapnrcells``) and a float division with no zero denominator among the active samples
    (Python raises there: those go one by one). None where it does not apply."""
    with np.errstate(all="ignore"):
        if fn is zonal._total_of and isinstance(args[0], _Pairs):
            p = args[0]
            return np.where((p.count > 0) & np.isfinite(p.value), p.value, np.nan)
        if fn is zonal._count_of and isinstance(args[0], _Pairs):
            return args[0].count.copy()
        if (
            fn is zonal._extreme_of
            and isinstance(args[0], _Pairs)
            and np.all(args[1])
            and args[0].value.dtype == np.float64
        ):
            p = args[0]
            return np.where(p.count > 0, p.value, np.nan)
        if fn is operator.truediv and all(
            isinstance(a, np.ndarray) and a.dtype == np.float64 for a in args
        ):
            if np.all(args[1][on] != 0.0):
                return np.true_divide(args[0], args[1])
    return None


def _typed(res, on, dtype):
    """Per-sample Python results as a typed array (NaN / 0 for inactive samples)."""
    if dtype is not None:
        out = np.zeros(len(res), dtype=dtype)
    else:
        sample = res[on[0]] if len(on) else 0.0
        if isinstance(sample, tuple):
            return res
        out = np.zeros(len(res), dtype=np.float64 if isinstance(sample, float) else np.int64)
    out[on] = [res[s] for s in on]
    return out
