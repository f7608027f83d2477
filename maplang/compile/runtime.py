"""Running a compiled plan: buffers, regions, in-place outputs, reductions, eager operators.

``Executable.run`` takes the argument arrays and numbers of one call and performs the plan's
steps in order: numbers computed in Python (exactly as eager code computes them), operators
with no fused form, kernels, and the row-order combination of reduction partials (so a sum
does not depend on the thread count).

Regions: ``region=(r0, r1, c0, c1)`` computes rows r0..r1-1 and columns c0..c1-1 only;
``region=(r0, r1, jlo, jhi)`` with integer arrays of length nrows (or r1 - r0) computes
columns ``jlo[r] <= c < jhi[r]`` of each row r. Outputs outside the region are untouched
(new outputs are MV there); reductions cover the region only. Stages whose scratch buffers
are read at neighbour offsets compute a halo around the region as far as those reads reach.

In-place: an output Field in ``out=`` may be an argument (or share memory with one). Such an
output is written into a reused buffer and copied back (inside the region) at the end: the
kernels never write an array they read, which is what lets LLVM vectorise their column loops
(:mod:`.llvm_options`), and an argument read after it is overwritten keeps its old values.
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit

from ..field import Field
from .plan import FULL

__all__ = ["Executable"]


@njit(cache=True)
def _combine_sum(pv, pn, r0, r1):
    total = 0.0
    n = 0
    for r in range(r0, r1):
        if pn[r]:
            total += pv[r]
            n += pn[r]
    return total, n


@njit(cache=True)
def _combine_extreme(pv, pn, r0, r1, want_max):
    best = pv[r0] if r1 > r0 else pv[0]
    n = 0
    for r in range(r0, r1):
        if pn[r] == 0:
            continue
        v = pv[r]
        if n == 0 or (v > best if want_max else v < best):
            best = v
        n += pn[r]
    return best, n


@njit(cache=True)
def _copy_spans(src, dst, r0, r1, jlo, jhi):
    for r in range(r0, r1):
        for c in range(jlo[r], jhi[r]):
            dst[r, c] = src[r, c]


def _spans(region, nr, nc):
    """(r0, r1, jlo, jhi, is_full) for a region argument; ValueError naming it when bad."""
    if region is None:
        return 0, nr, np.zeros(nr, np.int64), np.full(nr, nc, np.int64), True
    if len(region) != 4:
        raise ValueError("fused: region must be (r0, r1, c0, c1) or (r0, r1, jlo, jhi)")
    r0, r1, a, b = region
    r0, r1 = int(r0), int(r1)
    if not 0 <= r0 <= r1 <= nr:
        raise ValueError(f"fused: region rows {r0}..{r1} outside the map's 0..{nr}")
    if np.ndim(a) == 0 and np.ndim(b) == 0:
        c0, c1 = int(a), int(b)
        if not 0 <= c0 <= c1 <= nc:
            raise ValueError(f"fused: region columns {c0}..{c1} outside the map's 0..{nc}")
        full = (r0, r1, c0, c1) == (0, nr, 0, nc)
        return r0, r1, np.full(nr, c0, np.int64), np.full(nr, c1, np.int64), full
    jlo = np.asarray(a, dtype=np.int64)
    jhi = np.asarray(b, dtype=np.int64)
    if jlo.shape != jhi.shape or jlo.ndim != 1 or len(jlo) not in (nr, r1 - r0):
        raise ValueError("fused: region spans jlo, jhi must be 1-D, of length nrows or r1 - r0")
    if len(jlo) != nr:
        lo = np.zeros(nr, np.int64)
        hi = np.zeros(nr, np.int64)
        lo[r0:r1], hi[r0:r1] = jlo, jhi
        jlo, jhi = lo, hi
    rows = slice(r0, r1)
    if (jlo[rows] < 0).any() or (jhi[rows] > nc).any():
        raise ValueError(f"fused: region spans outside the map's columns 0..{nc}")
    jhi = np.maximum(jhi, jlo)
    return r0, r1, jlo, jhi, False


def _extent(r0, r1, jlo, jhi, margin, nr, nc):
    """Rows and column spans of the region grown by ``margin`` (top, bottom, left, right)."""
    top, bot, left, right = (min(m, FULL) for m in margin)
    if top >= nr or bot >= nr or left >= nc or right >= nc:
        return 0, nr, np.zeros(nr, np.int64), np.full(nr, nc, np.int64)
    er0, er1 = max(0, r0 - top), min(nr, r1 + bot)
    lo = np.full(nr, nc, np.int64)
    hi = np.zeros(nr, np.int64)
    empty = jhi <= jlo
    big = np.where(empty, nc, jlo)
    small = np.where(empty, 0, jhi)
    for d in range(-top, bot + 1):  # scratch row q serves region rows q - d
        src = np.arange(er0, er1) - d
        ok = (src >= r0) & (src < r1)
        q = np.arange(er0, er1)[ok]
        lo[q] = np.minimum(lo[q], big[src[ok]])
        hi[q] = np.maximum(hi[q], small[src[ok]])
    has = hi > lo
    lo = np.where(has, np.maximum(lo - left, 0), 0)
    hi = np.where(has, np.minimum(hi + right, nc), 0)
    return er0, er1, lo, hi


_ENV_NAMES = {"er0", "er1", "ejlo", "ejhi", "rr0", "rr1", "jlo", "jhi"}


class Executable:
    """One traced signature: the plan, its kernels and reusable scratch buffers.

    Scratch buffers are kept per thread and per grid shape, so one executable can run in
    several threads at once.

    Parameters
    ----------
    plan : Plan
        The plan (:func:`~maplang.compile.plan.build_plan`).
    module : module
        The imported generated module (:func:`~maplang.compile.cache.load`), holding one
        ``stage_<key>_<k>`` kernel per entry of ``meta``.
    meta : dict
        Stage index -> ``(argument names, margin, array reads)``, as
        :func:`~maplang.compile.codegen.generate` returns it.
    grid : Grid
        The grid the function was traced on.
    input_scales : list of ValueScale
        Value scales of the Field arguments.

    Examples
    --------
    The whole pipeline of ``@fused`` by hand (the first run compiles a small kernel, later
    runs load it from the cache):

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> from maplang.compile.cache import load
    >>> from maplang.compile.codegen import generate
    >>> from maplang.compile.plan import build_plan
    >>> from maplang.compile.trace import trace
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> x = Field.from_numpy(np.arange(9.0).reshape(3, 3), like=g)
    >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
    ...                           {"a": ("F", 0), "b": ("N", 0)})
    >>> plan = build_plan(graph, outputs, 1, 1)
    >>> source, meta = generate(plan)
    >>> exe = Executable(plan, load(source)[0], meta, g, [x.scale])
    >>> exe.run([x._data], [2.0])[0].values.tolist()
    [[1.0, 3.0, 5.0], [7.0, 9.0, 11.0], [13.0, 15.0, 17.0]]
    """

    def __init__(self, plan, module, meta, grid, input_scales):
        self.plan, self.module, self.grid = plan, module, grid
        self.input_scales = input_scales
        self.kernels = {k: getattr(module, f"stage_{module.__name__[14:]}_{k}") for k in meta}
        self.meta = meta
        self._local = threading.local()
        self._inputs = [(f"a{n.id}", n.attrs["index"]) for n in plan.nodes if n.kind == "input"]
        self._params = [(n.id, n.attrs["index"]) for n in plan.nodes if n.kind == "param"]
        self._consts = {
            n.id: n.attrs["value"] for n in plan.nodes if n.kind in ("const", "runconst")
        }
        self._fetch = {
            k: [
                (a in _ENV_NAMES or not a.startswith("s"), a if a[0] != "s" else int(a[1:]))
                for a in args[2:]
            ]
            for k, (args, _, _) in meta.items()
        }

    def _buffers(self, nr, nc):
        pool = getattr(self._local, "pool", None)
        if pool is None or pool[0] != (nr, nc):
            bufs = {}
            for n in self.plan.nodes:
                if n.id in self.plan.scratch and n.id in self.plan.live:
                    bufs[f"a{n.id}"] = np.empty((nr, nc), dtype=n.dtype)
                if n.kind == "reduce" and n.id in self.plan.live:
                    bufs[f"pv{n.id}"] = np.zeros(nr, dtype=n.dtype)
                    bufs[f"pn{n.id}"] = np.zeros(nr, dtype=np.int64)
            pool = self._local.pool = ((nr, nc), bufs)
        return pool[1]

    def _copy_buffer(self, j, dst):
        """A reused buffer for output j written out of place (only its region is written and
        copied back, so old contents elsewhere do not matter; a fresh one each call costs a
        page fault per page touched, which dominates on large grids)."""
        bufs = self._local.__dict__.setdefault("copybufs", {})
        buf = bufs.get(j)
        if buf is None or buf.shape != dst.shape or buf.dtype != dst.dtype:
            buf = bufs[j] = np.empty_like(dst)
        return buf

    def run(self, arrays, numbers, out=None, region=None):
        """Perform the plan's steps for one call (module docstring: regions, in place).

        Parameters
        ----------
        arrays : list of numpy.ndarray
            The Field arguments' arrays, in the order of the traced inputs.
        numbers : list
            The number arguments.
        out : list of Field, optional
            Fields the field outputs are written into (by output position); they may be
            arguments.
        region : tuple, optional
            ``(r0, r1, c0, c1)`` or ``(r0, r1, jlo, jhi)``: the cells to compute (default
            all).

        Returns
        -------
        list
            One item per output: a Field (``out[j]`` when given), a number or a plain value.

        Raises
        ------
        ValueError
            A region outside the map or of the wrong form.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> from maplang.compile.cache import load
        >>> from maplang.compile.codegen import generate
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
        >>> x = Field.from_numpy(np.arange(9.0).reshape(3, 3), like=g)
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> source, meta = generate(plan)
        >>> exe = Executable(plan, load(source)[0], meta, g, [x.scale])
        >>> exe.run([x._data], [2.0], region=(0, 1, 0, 3))[0].values[:2].tolist()
        [[1.0, 3.0, 5.0], [nan, nan, nan]]
        """
        plan, grid = self.plan, self.grid
        nr, nc = grid.shape
        r0, r1, jlo, jhi, full = _spans(region, nr, nc)
        env = dict(self._buffers(nr, nc))
        for name, i in self._inputs:
            env[name] = arrays[i]
        vals = dict(self._consts)
        for nid, i in self._params:
            vals[nid] = numbers[i]
        # outputs
        field_outs = [(j, o) for j, o in enumerate(plan.outputs) if o.kind == "field"]
        copy_back = []
        if out is not None:
            for j, _ in field_outs:
                target = out[j]
                dst = target._data
                buf = dst
                if any(np.may_share_memory(dst, a) for a in arrays):
                    buf = self._copy_buffer(j, dst)
                    copy_back.append((buf, dst))
                env[f"o{j}"] = buf
        else:
            for j, o in field_outs:
                dt = o.node.dtype
                env[f"o{j}"] = np.empty((nr, nc), dt) if full else np.full((nr, nc), o.scale.mv, dt)
        base = [nr, nc]
        for what, n in plan.steps:
            if what == "number":
                vals[n.id] = n.attrs["fn"](*[vals[d.id] for d in n.args])
            elif what == "kernel":
                args, margin, _ = self.meta[n]
                if margin == (0, 0, 0, 0):
                    ext = (r0, r1, jlo, jhi)
                else:
                    ext = _extent(r0, r1, jlo, jhi, margin, nr, nc)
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
                call = base + [env[a] if from_env else vals[a] for from_env, a in self._fetch[n]]
                self.kernels[n](*call)
            elif what == "reduce":
                pv, pn = env[f"pv{n.id}"], env[f"pn{n.id}"]
                op = n.attrs["op"]
                if op in ("sum", "count"):
                    vals[n.id] = _combine_sum(pv.astype(np.float64, copy=False), pn, r0, r1)
                else:
                    vals[n.id] = _combine_extreme(pv, pn, r0, r1, op == "max")
            elif what == "eager":
                call = []
                for a in n.attrs["call_args"]:
                    if isinstance(a, Field) and not isinstance(a._data, np.ndarray):
                        d = a._data
                        call.append(Field(env[f"a{d.id}"], a.grid, a.scale))
                    elif hasattr(a, "node"):
                        call.append(vals[a.node.id])
                    else:
                        call.append(a)
                env[f"a{n.id}"] = n.attrs["fn"](*call)._data
        for buf, dst in copy_back:
            if full:
                dst[...] = buf
            else:
                _copy_spans(buf, dst, r0, r1, jlo, jhi)
        results = []
        for j, o in enumerate(plan.outputs):
            if o.kind == "field":
                if out is not None:
                    results.append(out[j])
                else:
                    results.append(Field(env[f"o{j}"], grid, o.scale))
            elif o.kind == "number":
                results.append(vals[o.node.id])
            else:
                results.append(o.value)
        return results
