"""Running a compiled plan: buffers, regions, in-place outputs, reductions, eager operators.

:class:`Executable` holds the one loop over a plan's steps that every backend shares
(``_drive``): numbers computed in Python (exactly as eager code computes them), kernels with
the rows and columns they cover, the row-order combination of reduction partials (so a sum
does not depend on the thread count), operators with no fused form, the copy-back of
in-place outputs and the results. A backend (:class:`~maplang.compile.batch.BatchExecutable`,
:class:`~maplang.compile.cuda.CudaExecutable`) overrides only the hooks that differ: how a
number step is evaluated (``_number``), how a kernel is launched (``_launch``), how partials
are combined (``_reduce``), how an eager operator runs (``_eager``), and what its arguments,
constants and results look like.

Regions: ``region=(r0, r1, c0, c1)`` computes rows r0..r1-1 and columns c0..c1-1 only;
``region=(r0, r1, jlo, jhi)`` with integer arrays of length nrows (or r1 - r0) computes
columns ``jlo[r] <= c < jhi[r]`` of each row r. Outputs outside the region are untouched
(new outputs are MV there); reductions cover the region only. Stages whose scratch buffers
are read at neighbour offsets compute a halo around the region as far as those reads reach.
The spans of a box region and of its halos are computed once and remembered (a time loop
calls the same box many times).

In-place: an output Field in ``out=`` may be an argument (or share memory with one). Such an
output is written into a reused buffer and copied back (inside the region) at the end: the
kernels never write an array they read, which is what lets LLVM vectorise their column loops
(:mod:`.llvm_options`), and an argument read after it is overwritten keeps its old values.
"""

from __future__ import annotations

import threading
import weakref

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


def _combine(pv, pn, r0, r1, op):
    """``(value, count)`` of a map reduction ``op`` from its per-row partials, in row order."""
    if op in ("sum", "count"):
        return _combine_sum(pv.astype(np.float64, copy=False), pn, r0, r1)
    return _combine_extreme(pv, pn, r0, r1, op == "max")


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


@njit(cache=True)
def _grown(r0, r1, jlo, jhi, top, bot, left, right, nr, nc):
    # scratch row q serves region rows q - bot .. q + top; rows it serves none of get 0, 0
    lo = np.zeros(nr, np.int64)
    hi = np.zeros(nr, np.int64)
    er0, er1 = max(0, r0 - top), min(nr, r1 + bot)
    for q in range(er0, er1):
        a, b = nc, 0
        for s in range(max(r0, q - bot), min(r1, q + top + 1)):
            if jhi[s] > jlo[s]:
                a, b = min(a, jlo[s]), max(b, jhi[s])
        if b > a:
            lo[q], hi[q] = max(a - left, 0), min(b + right, nc)
    return er0, er1, lo, hi


def _extent(r0, r1, jlo, jhi, margin, nr, nc):
    """Rows and column spans of the region grown by ``margin`` (top, bottom, left, right).

    Row q of the result covers the columns of every region row within ``top`` rows below
    and ``bottom`` rows above it (the rows whose neighbour reads reach row q), widened by
    ``left`` and ``right`` columns and clipped to the map; a margin of the map's size or
    more (``FULL``) gives the whole map.
    """
    top, bot, left, right = (min(m, FULL) for m in margin)
    if top >= nr or bot >= nr or left >= nc or right >= nc:
        return 0, nr, np.zeros(nr, np.int64), np.full(nr, nc, np.int64)
    return _grown(r0, r1, jlo, jhi, top, bot, left, right, nr, nc)


def _box_extent(box, margin, nr, nc):
    """:func:`_extent` of the box ``(r0, r1, c0, c1)``: each grown row spans the grown
    columns (every row from r0 - top to r1 + bottom serves at least one region row)."""
    top, bot, left, right = (min(m, FULL) for m in margin)
    if top >= nr or bot >= nr or left >= nc or right >= nc:
        return 0, nr, np.zeros(nr, np.int64), np.full(nr, nc, np.int64)
    r0, r1, c0, c1 = box
    er0, er1 = max(0, r0 - top), min(nr, r1 + bot)
    lo = np.zeros(nr, np.int64)
    hi = np.zeros(nr, np.int64)
    if r1 > r0 and c1 > c0:
        lo[er0:er1] = max(c0 - left, 0)
        hi[er0:er1] = min(c1 + right, nc)
    return er0, er1, lo, hi


def _box_key(region):
    """A hashable key of a box region (or None for the whole map); None for span arrays."""
    if region is None:
        return ()
    if len(region) == 4 and all(type(x) is int or np.ndim(x) == 0 for x in region):
        return tuple(int(x) for x in region)
    return None


# generated kernel arguments that describe the cells a stage covers: their positions in the
# (er0, er1, ejlo, ejhi, r0, r1, jlo, jhi) tuple that _drive passes on
_SPAN_ARGS = {"er0": 0, "er1": 1, "ejlo": 2, "ejhi": 3, "rr0": 4, "rr1": 5, "jlo": 6, "jhi": 7}


class _Call:
    """The state of one run: the region, arrays by generated name, numbers by node id."""

    def __init__(self, exe, region, lead=()):
        self.nr, self.nc = nr, nc = exe.grid.shape
        self.lead = lead  # (S,) for a sample axis
        self.box = _box_key(region)
        spans = None if self.box is None else exe._regions.get((self.box, nr, nc))
        if spans is None:
            spans = _spans(region, nr, nc)
            if self.box is not None:
                exe._remember(exe._regions, (self.box, nr, nc), spans)
        self.r0, self.r1, self.jlo, self.jhi, self.full = spans
        self.env, self.vals, self.copy_back = {}, {}, []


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
        self._field_outs = [(j, o) for j, o in enumerate(plan.outputs) if o.kind == "field"]
        # per kernel argument after nr, nc: (0, index into the spans), (1, array name) or
        # (2, number node id)
        fetch = {
            k: [
                (0, _SPAN_ARGS[a])
                if a in _SPAN_ARGS
                else (2, int(a[1:]))
                if a.startswith("s")
                else (1, a)
                for a in args[2:]
            ]
            for k, (args, _, _) in meta.items()
        }
        # the plan's steps with what each needs looked up once (a call runs 50-100 of
        # them): (kind, node, a, b) with a, b = the function and its argument node ids for
        # a number, the halo margin and argument sources for a kernel, else None
        self._steps = []
        for what, n in plan.steps:
            if what == "number":
                self._steps.append((what, n, n.attrs["fn"], [d.id for d in n.args]))
            elif what == "kernel":
                self._steps.append((what, n, meta[n][1], fetch[n]))
            else:
                self._steps.append((what, n, None, None))
        # spans of box regions and of their halos (read-only once made; shared by threads)
        self._regions, self._extents = {}, {}

    @staticmethod
    def _remember(cache, key, value):
        if len(cache) > 256:  # a model whose box moves every call: keep the cache small
            cache.clear()
        cache[key] = value
        return value

    # -- the driver --------------------------------------------------------------------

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
        return self._drive(_Call(self, region), arrays, numbers, out)

    def _drive(self, call, arrays, numbers, out):
        """The plan's steps on ``call`` (a :class:`_Call`), through the backend's hooks."""
        env, vals = call.env, call.vals
        env.update(self._buffers(call))
        for name, i in self._inputs:
            env[name] = arrays[i]
        vals.update(self._constants(call))
        for nid, i in self._params:
            vals[nid] = self._number_arg(call, numbers[i])
        shape = (*call.lead, call.nr, call.nc)
        direct = None if out is None else self._direct_outputs(out, arrays)
        for j, o in self._field_outs:
            if out is None:
                dt = o.node.dtype
                env[f"o{j}"] = np.empty(shape, dt) if call.full else np.full(shape, o.scale.mv, dt)
            elif direct[j]:
                env[f"o{j}"] = out[j]._data
            else:
                dst = out[j]._data
                env[f"o{j}"] = buf = self._copy_buffer(j, dst)
                call.copy_back.append((buf, dst))
        steps = self._driver()
        if steps is not None:  # the plain CPU executable: the steps as one generated function
            steps(self, call, env, vals)
        else:
            self._run_steps(call, env, vals)
        self._copy_back(call)
        results = []
        for j, o in enumerate(self.plan.outputs):
            if o.kind == "field":
                results.append(out[j] if out is not None else self._field(env[f"o{j}"], o))
            elif o.kind == "number":
                results.append(self._number_result(vals[o.node.id]))
            else:
                results.append(o.value)
        return results

    def _run_steps(self, call, env, vals):
        """The plan's steps through the backend's hooks."""
        for what, n, a, b in self._steps:
            if what == "number":
                vals[n.id] = self._number(call, n, a, b)
            elif what == "kernel":
                ext = self._extent(call, a)
                src = ((*ext, call.r0, call.r1, call.jlo, call.jhi), env, vals)
                self._launch(call, n, [call.nr, call.nc] + [src[w][k] for w, k in b], ext)
            elif what == "reduce":
                vals[n.id] = self._reduce(call, n)
            elif what == "eager":
                self._eager(call, n)

    def _driver(self):
        """The plan's steps as one generated Python function (made once), for the CPU
        executable whose hooks are :class:`Executable`'s own: the same calls in the same
        order as :meth:`_run_steps`, with every argument lookup written out (a plan of many
        number steps spends most of its Python on those lookups). None for a backend that
        overrides ``_number`` or ``_launch``."""
        fn = self.__dict__.get("_steps_fn", False)
        if fn is not False:
            return fn
        cls = type(self)
        if cls._number is not Executable._number or cls._launch is not Executable._launch:
            self._steps_fn = None
            return None
        spans = ("e0", "e1", "e2", "e3", "r0", "r1", "jlo", "jhi")
        lines = [
            "def steps(exe, call, env, vals):",
            "    nr, nc, r0, r1, jlo, jhi = call.nr, call.nc, call.r0, call.r1, call.jlo, call.jhi",
        ]
        consts = {}
        for i, (what, n, a, b) in enumerate(self._steps):
            if what == "number":
                consts[f"f{i}"] = a
                lines.append(f"    vals[{n.id}] = f{i}({', '.join(f'vals[{d}]' for d in b)})")
            elif what == "kernel":
                consts[f"k{i}"] = self.kernels[n]
                if a == (0, 0, 0, 0):
                    lines.append("    e0, e1, e2, e3 = r0, r1, jlo, jhi")
                else:
                    consts[f"m{i}"] = a
                    lines.append(f"    e0, e1, e2, e3 = exe._extent(call, m{i})")
                args = [
                    spans[k] if w == 0 else f"env[{k!r}]" if w == 1 else f"vals[{k}]" for w, k in b
                ]
                lines.append(f"    k{i}(nr, nc, {', '.join(args)})")
            elif what in ("reduce", "eager"):
                consts[f"n{i}"] = n
                target = f"vals[{n.id}] = " if what == "reduce" else ""
                lines.append(f"    {target}exe._{what}(call, n{i})")
        scope = dict(consts)
        exec(compile("\n".join(lines) + "\n", f"<steps of {self.module.__name__}>", "exec"), scope)
        self._steps_fn = scope["steps"]
        return self._steps_fn

    def _direct_outputs(self, out, arrays):
        """Output index -> may the kernels write ``out[j]`` itself (:meth:`_writes_directly`).

        Remembered for the arrays of recent calls, keyed by their ids and checked through
        weak references (a time loop passes the same arrays, or two sets in turn, every
        step; a dead reference is a miss, so a freed array's id cannot be mistaken).
        """
        dsts = [None if t is None else t._data for t in out]
        key = (tuple(map(id, dsts)), tuple(map(id, arrays)))
        seen = self._local.__dict__.setdefault("direct", {})
        hit = seen.get(key)
        if hit is not None and all(w() is a for w, a in zip(hit[0], arrays, strict=True)):
            if all(w is None or w() is d for w, d in zip(hit[1], dsts, strict=True)):
                return hit[2]
        direct = {j: self._writes_directly(dsts[j], arrays) for j, _ in self._field_outs}
        if len(seen) >= 8:
            seen.clear()
        refs = [None if d is None else weakref.ref(d) for d in dsts]
        seen[key] = ([weakref.ref(a) for a in arrays], refs, direct)
        return direct

    def _extent(self, call, margin):
        """``(er0, er1, ejlo, ejhi)``: the cells a stage with halo ``margin`` covers."""
        if margin == (0, 0, 0, 0):
            return call.r0, call.r1, call.jlo, call.jhi
        key = (call.box, margin, call.nr, call.nc)
        ext = None if call.box is None else self._extents.get(key)
        if ext is None:
            if call.box is None:
                ext = _extent(call.r0, call.r1, call.jlo, call.jhi, margin, call.nr, call.nc)
            else:
                box = call.box or (0, call.nr, 0, call.nc)
                ext = self._remember(self._extents, key, _box_extent(box, margin, *key[2:]))
        return ext

    # -- buffers -----------------------------------------------------------------------

    def _buffers(self, call):
        """This thread's scratch arrays and reduction partials for the call's shape."""
        key = (call.lead, call.nr, call.nc)
        pool = getattr(self._local, "pool", None)
        if pool is None or pool[0] != key:
            pool = self._local.pool = (key, self._make_buffers(call))
        return pool[1]

    def _make_buffers(self, call):
        lead, nr, nc = call.lead, call.nr, call.nc
        bufs = {}
        for n in self.plan.nodes:
            if n.id in self.plan.scratch and n.id in self.plan.live:
                bufs[f"a{n.id}"] = np.empty((*lead, nr, nc), dtype=n.dtype)
            if n.kind == "reduce" and n.id in self.plan.live:
                bufs[f"pv{n.id}"] = np.zeros((*lead, nr), dtype=n.dtype)
                bufs[f"pn{n.id}"] = np.zeros((*lead, nr), dtype=np.int64)
        return bufs

    def _copy_buffer(self, j, dst):
        """A reused buffer for output j written out of place (only its region is written and
        copied back, so old contents elsewhere do not matter; a fresh one each call costs a
        page fault per page touched, which dominates on large grids)."""
        bufs = self._local.__dict__.setdefault("copybufs", {})
        buf = bufs.get(j)
        if buf is None or buf.shape != dst.shape or buf.dtype != dst.dtype:
            buf = bufs[j] = np.empty_like(dst)
        return buf

    # -- backend hooks (the CPU backend's) ---------------------------------------------

    def _copy_back(self, call):
        """Copy the region of each out-of-place output buffer into its ``out=`` array."""
        for buf, dst in call.copy_back:
            if call.full:
                dst[...] = buf
            else:
                _copy_spans(buf, dst, call.r0, call.r1, call.jlo, call.jhi)

    def _writes_directly(self, dst, arrays):
        """Whether the kernels may write output array ``dst`` itself (it overlaps no
        argument); otherwise it goes through a reused buffer that is copied back."""
        return not any(np.may_share_memory(dst, a) for a in arrays)

    def _constants(self, call):
        """Node id -> value of the plan's constants."""
        return self._consts

    def _number_arg(self, call, value):
        """A number argument as the kernels take it."""
        return value

    def _number(self, call, n, fn, ids):
        """The value of number node ``n``: ``fn`` of the numbers of nodes ``ids`` (Python
        arithmetic, as eager code does it)."""
        vals = call.vals
        return fn(*[vals[i] for i in ids])

    def _launch(self, call, k, args, ext):
        """Run stage ``k``'s kernel on ``args`` (``ext``: the rows and spans it covers)."""
        self.kernels[k](*args)

    def _reduce(self, call, n):
        """The ``(value, count)`` of reduction node ``n`` from its per-row partials."""
        env = call.env
        return _combine(env[f"pv{n.id}"], env[f"pn{n.id}"], call.r0, call.r1, n.attrs["op"])

    def _eager(self, call, n):
        """Run eager node ``n``'s operator on whole maps; its result becomes array a<id>."""
        call.env[f"a{n.id}"] = _eager_result(n, lambda i: call.env[f"a{i}"], call.vals.__getitem__)

    def _field(self, array, o):
        """The result Field of output ``o`` (array ``array``)."""
        return Field(array, self.grid, o.scale)

    def _number_result(self, value):
        """A number output as the caller gets it."""
        return value


def _eager_result(n, array, number):
    """The data of eager node ``n``'s operator applied to its call arguments: a traced Field
    argument becomes a Field on ``array(node id)``, a traced number ``number(node id)``."""
    call = []
    for a in n.attrs["call_args"]:
        if isinstance(a, Field) and not isinstance(a._data, np.ndarray):
            call.append(Field(array(a._data.id), a.grid, a.scale))
        elif hasattr(a, "node"):
            call.append(number(a.node.id))
        else:
            call.append(a)
    return n.attrs["fn"](*call)._data
