"""A leading sample axis for ``@fused``: S samples on one grid in one kernel call.

A :class:`FieldBatch` holds S maps of one value scale on one grid as an (S, rows, cols)
array. A ``@fused`` function called with FieldBatch arguments runs the same traced graph for
every sample: FieldBatch arguments are per sample, Field arguments shared by all samples,
numbers shared, and 1-D arrays of length S per-sample numbers. Field results come back as
FieldBatch, number results as length-S arrays (map reductions are per sample). ``active=``
(boolean, length S) skips samples: their outputs are left untouched (in ``out=``) and cost
only the test of the flag.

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
from .runtime import Executable, _copy_spans, _extent, _spans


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
    """CPU backend with a leading sample index ``smp`` on batched arrays and numbers."""

    row_index = "smp, r"
    extra_args = ["active"]

    def __init__(self, batched: set):
        self.batched = batched  # names of (S, rows, cols) arrays

    # the sample index is unsigned like the row and column ones: Numba adds negative-index
    # wraparound to a signed index, which keeps LLVM from vectorising the column loop
    def scalar(self, name: str) -> str:
        return f"{name}[np.uint64(smp)]"

    def read(self, array: str, off, clamp: bool = False) -> str:
        if array in self.batched or array.startswith("o"):
            r, c = index("r", off[0], "nr", clamp), index("c", off[1], "nc", clamp)
            return f"{array}[np.uint64(smp), {r}, {c}]"
        return super().read(array, off, clamp)

    def cell(self, op: str, array: str, off) -> str:
        a = f"{array}[smp]" if array in self.batched else array
        return super().cell(op, a, off)

    def stage_loop(self, row: str, args) -> list[str]:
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
    """
    names = set()
    for n in plan.nodes:
        if n.kind == "input" and n.attrs["index"] in batched_inputs:
            names.add(f"a{n.id}")
        elif n.id in plan.scratch or n.kind == "eager":
            names.add(f"a{n.id}")
    return names


class BatchExecutable(Executable):
    """Runs a plan on S samples at once (see the module docstring)."""

    def _bbuffers(self, S, nr, nc):
        pool = getattr(self._local, "bpool", None)
        if pool is None or pool[0] != (S, nr, nc):
            bufs = {}
            for n in self.plan.nodes:
                if n.id in self.plan.scratch and n.id in self.plan.live:
                    bufs[f"a{n.id}"] = np.empty((S, nr, nc), dtype=n.dtype)
                if n.kind == "reduce" and n.id in self.plan.live:
                    bufs[f"pv{n.id}"] = np.zeros((S, nr), dtype=n.dtype)
                    bufs[f"pn{n.id}"] = np.zeros((S, nr), dtype=np.int64)
            pool = self._local.bpool = ((S, nr, nc), bufs)
        return pool[1]

    def run_batch(self, arrays, numbers, S, active, out=None, region=None):
        plan, grid = self.plan, self.grid
        nr, nc = grid.shape
        r0, r1, jlo, jhi, full = _spans(region, nr, nc)
        active = (
            np.ones(S, np.uint8) if active is None else np.ascontiguousarray(active, dtype=np.uint8)
        )
        if active.shape != (S,):
            raise ValueError(f"fused: active= must have one flag per sample ({S})")
        on = np.flatnonzero(active)
        env = dict(self._bbuffers(S, nr, nc))
        env["active"] = active
        for name, i in self._inputs:
            env[name] = arrays[i]
        vals = dict(self._const_arrays(S))
        for nid, i in self._params:
            v = numbers[i]
            vals[nid] = v if isinstance(v, np.ndarray) else np.full(S, v)
        field_outs = [(j, o) for j, o in enumerate(plan.outputs) if o.kind == "field"]
        copy_back = []
        for j, o in field_outs:
            if out is not None:
                dst = out[j]._data
                buf = dst
                if any(
                    np.may_share_memory(dst, a) and not self._direct_ok(j, i)
                    for i, a in enumerate(arrays)
                ):
                    buf = self._copy_buffer(j, dst)
                    copy_back.append((buf, dst))
                env[f"o{j}"] = buf
            else:
                shape, dt = (S, nr, nc), o.node.dtype
                env[f"o{j}"] = np.empty(shape, dt) if full else np.full(shape, o.scale.mv, dt)
        base = [nr, nc]
        for what, n in plan.steps:
            if what == "number":
                fn, args = n.attrs["fn"], [vals[d.id] for d in n.args]
                if fn in _ELEMENTWISE:  # the same IEEE operation on every sample at once
                    with np.errstate(all="ignore"):
                        vals[n.id] = _ELEMENTWISE[fn](*args)
                    continue
                got = _vectorised(fn, args, on)
                if got is not None:
                    vals[n.id] = got
                    continue
                args = [a.tuples() if isinstance(a, _Pairs) else a for a in args]
                res = np.empty(S, dtype=object)
                for s in on:
                    res[s] = fn(*[a[s] for a in args])
                vals[n.id] = _typed(res, on, n.dtype)
            elif what == "kernel":
                args, margin, _ = self.meta[n]
                ext = (
                    (r0, r1, jlo, jhi)
                    if margin == (0, 0, 0, 0)
                    else self._extent(region, margin, r0, r1, jlo, jhi, nr, nc)
                )
                env.update(
                    er0=ext[0],
                    er1=ext[1],
                    ejlo=ext[2],
                    ejhi=ext[3],
                    rr0=r0,
                    rr1=r1,
                    jlo=jlo,
                    jhi=jhi,
                )
                call = base + [env[a] if e else vals[a] for e, a in self._fetch[n]]
                self.kernels[n](*call)
            elif what == "reduce":
                pv, pn = env[f"pv{n.id}"], env[f"pn{n.id}"]
                op = n.attrs["op"]
                if op in ("sum", "count"):
                    pair = _combine_sum_batch(pv.astype(np.float64), pn, r0, r1, active)
                else:
                    pair = _combine_extreme_batch(pv, pn, r0, r1, active, op == "max")
                vals[n.id] = _Pairs(*pair)
            elif what == "eager":
                res = env.get(f"a{n.id}")
                if res is None:
                    res = env[f"a{n.id}"] = np.empty((S, nr, nc), dtype=n.dtype)
                for s in on:
                    call = []
                    for a in n.attrs["call_args"]:
                        if isinstance(a, Field) and not isinstance(a._data, np.ndarray):
                            src = env[f"a{a._data.id}"]
                            call.append(Field(src[s] if src.ndim == 3 else src, a.grid, a.scale))
                        elif hasattr(a, "node"):
                            v = vals[a.node.id]
                            call.append(v.tuples()[s] if isinstance(v, _Pairs) else v[s])
                        else:
                            call.append(a)
                    res[s] = n.attrs["fn"](*call)._data
        for buf, dst in copy_back:
            for s in on:
                if full:
                    dst[s] = buf[s]
                else:
                    _copy_spans(buf[s], dst[s], r0, r1, jlo, jhi)
        results = []
        for j, o in enumerate(plan.outputs):
            if o.kind == "field":
                results.append(
                    out[j] if out is not None else FieldBatch(env[f"o{j}"], grid, o.scale)
                )
            elif o.kind == "number":
                v = vals[o.node.id]
                results.append(v.tuples() if isinstance(v, _Pairs) else np.array(v))
            else:
                results.append(o.value)
        return results

    def _copy_buffer(self, j, dst):
        """A reused buffer for output j written out of place (only its region is written and
        copied back, so old contents elsewhere do not matter; a fresh one each call costs a
        page fault per page touched, which dominates on large grids)."""
        bufs = self._local.__dict__.setdefault("copybufs", {})
        buf = bufs.get(j)
        if buf is None or buf.shape != dst.shape or buf.dtype != dst.dtype:
            buf = bufs[j] = np.empty_like(dst)
        return buf

    def _const_arrays(self, S):
        """The plan's constants as length-S arrays (made once per S; never written)."""
        cache = getattr(self._local, "consts", None)
        if cache is None or cache[0] != S:
            arrays = {nid: np.full(S, v) for nid, v in self._consts.items()}
            cache = self._local.consts = (S, arrays)
        return cache[1]

    def _extent(self, region, margin, r0, r1, jlo, jhi, nr, nc):
        """:func:`~maplang.compile.runtime._extent`, remembered for box regions (a batch
        steps many times on the same box)."""
        if region is None or not all(np.ndim(x) == 0 for x in region):
            return _extent(r0, r1, jlo, jhi, margin, nr, nc)
        cache = self._local.__dict__.setdefault("extents", {})
        key = (tuple(int(x) for x in region), margin)
        ext = cache.get(key)
        if ext is None:
            if len(cache) > 256:
                cache.clear()
            ext = cache[key] = _extent(r0, r1, jlo, jhi, margin, nr, nc)
        return ext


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
