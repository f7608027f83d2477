"""Python source for the kernels of a :class:`~maplang.compile.plan.Plan` (CPU backend).

One ``@njit(parallel=True)`` function per non-empty stage. Its loop nest is::

    for r in prange(er0, er1):            # rows of the stage's extent
        for c in <checked columns>:        # map edges: neighbour reads bounds-checked
        for c in <interior columns>:       # unchecked straight-line code, vectorises
        for c in <checked columns>:
        <per-row reduction partials>

Cell code is produced by :class:`CellCode` as straight-line assignments ``tN = ...``: the
scalar kernels of :mod:`maplang.ops.local` inlined from their source (:mod:`.inline`), so
eager and fused evaluation share one implementation of each law. The
``Backend`` class owns everything that is specific to the loop nest and the target
(decorator, loop headers, array indexing), so a batch axis (a leading sample index) or a
``numba.cuda`` backend (one thread per cell) subclasses it and reuses :class:`CellCode`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .branchless import branchless
from .cells import REACH
from .inline import inline_lines
from .plan import FULL, Plan

__all__ = ["HASH", "Backend", "CellCode", "generate", "index"]

HASH = "@@HASH@@"  # replaced by the source hash (unique function names)
_NP = {"float64": "np.float64", "int32": "np.int32", "uint8": "np.uint8", "int64": "np.int64"}


def literal(value, dtype) -> str:
    """Source text of a constant of ``dtype`` (exact: floats by repr).

    Parameters
    ----------
    value : number
        The constant.
    dtype : numpy.dtype
        Its dtype.

    Returns
    -------
    str
        ``repr`` of a float (``np.nan``, ``np.inf``, ``-np.inf`` for those), else
        ``np.<dtype>(<int>)``.

    Examples
    --------
    >>> literal(0.1, "float64"), literal(float("-inf"), "float64"), literal(3, "int32")
    ('0.1', '-np.inf', 'np.int32(3)')
    """
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        v = float(value)
        if math.isnan(v):
            return "np.nan"
        if math.isinf(v):
            return "np.inf" if v > 0 else "-np.inf"
        return repr(v)
    return f"{_NP[dtype.name]}({int(value)})"


def _idx(var: str, d: int) -> str:
    return var if d == 0 else f"{var} + {d}" if d > 0 else f"{var} - {-d}"


def index(var: str, d: int, n: str, clamp: bool) -> str:
    """Unsigned index source of ``var + d``; clamped into ``[0, n)`` when ``clamp``.

    Unsigned, because Numba adds negative-index wraparound to signed indices, which keeps
    LLVM from vectorising the interior loop.

    Parameters
    ----------
    var : str
        The index variable (``"r"`` or ``"c"``).
    d : int
        The offset.
    n : str
        The axis length's name (``"nr"`` or ``"nc"``).
    clamp : bool
        Clamp into the map (bounds-checked code reads an off-map neighbour at the edge).

    Returns
    -------
    str
        Source of the index expression.

    Examples
    --------
    >>> index("c", 2, "nc", False), index("r", -1, "nr", True)
    ('np.uint64(c + 2)', 'np.uint64(min(max(r - 1, 0), nr - 1))')
    """
    if clamp and d:
        return f"np.uint64(min(max({_idx(var, d)}, 0), {n} - 1))"
    return f"np.uint64({_idx(var, d)})"


class CellCode:
    """Straight-line code computing plan roots at one cell (r, c) of one stage.

    Each node's value is a temporary ``tN`` (or an array read, a literal, a scalar
    argument), memoised per (node, offset); :attr:`lines` collects the assignments.
    Arithmetic whose result may be infinite is *deferred*: its "non-finite -> MV" test is
    emitted once, where an operator or a store needs the eager value (:meth:`val`).

    Parameters
    ----------
    backend : Backend
        Array reads, focal cell calls and scalar names of the target.
    plan : Plan
        The plan.
    stage : int
        The stage whose code this is.
    checked : bool
        Neighbour reads are bounds-checked (edge columns) or not (interior).

    Examples
    --------
    >>> from maplang import Field, Grid
    >>> from maplang.compile.plan import build_plan
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
    ...                           {"a": ("F", 0), "b": ("N", 0)})
    >>> plan = build_plan(graph, outputs, 1, 1)
    >>> cc = CellCode(Backend(), plan, 0, checked=False)
    >>> cc.val(outputs[0].node)
    't4'
    >>> cc.lines[:3], cc.reads
    (['t3 = a0[np.uint64(r), np.uint64(c)]', 't2 = t3 * s2', 't1 = t2 + 1.0'], {(0, (0, 0))})
    """

    def __init__(self, backend: Backend, plan: Plan, stage: int, checked: bool):
        self.b, self.plan, self.stage, self.checked = backend, plan, stage, checked
        self.lines: list[str] = []
        self.depth = 0
        self.memo: list[dict] = [{}]
        self.n = 0
        self.reads: set = set()  # (node id, offset) array reads
        self.guards: set = set()  # offsets whose in-map test a shift needs
        self.deferred: set = set()  # temporaries whose "non-finite -> MV" test is deferred
        self.conds: dict = {}  # uint8 temporaries of comparisons and boolean ops -> _Cond
        self.finite_vals: set = set()  # results of "non-finite -> MV" tests: finite or NaN
        self._implied: dict = {}
        # the finite mode (docs/fused.md): no MV anywhere, plain IEEE-754 arithmetic, 0/1
        # booleans; no value is tested for MV
        self.assume_finite = bool(getattr(backend, "finite", False))

    def emit(self, line: str) -> None:
        """Append ``line`` at the current nesting depth.

        Parameters
        ----------
        line : str
            One line of source.

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> cc.emit("t1 = 0.0")
        >>> cc.lines
        ['t1 = 0.0']
        """
        self.lines.append("    " * self.depth + line)

    def tmp(self) -> str:
        """A fresh temporary name.

        Returns
        -------
        str
            ``t1``, ``t2``, ... in order.

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> cc.tmp(), cc.tmp()
        ('t1', 't2')
        """
        self.n += 1
        return f"t{self.n}"

    def _lookup(self, key):
        for m in reversed(self.memo):
            if key in m:
                return m[key]
        return None

    def raw(self, n, off=(0, 0)) -> str:
        """The value of node ``n`` at offset ``off``; a deferred arithmetic result may be ±inf.

        Parameters
        ----------
        n : Node
            A node of the plan.
        off : tuple of int, optional
            The ``(row, column)`` offset of the cell.

        Returns
        -------
        str
            A temporary, array read, literal or scalar name holding the value.

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> v = cc.raw(outputs[0].node)
        >>> v, v in cc.deferred  # t1 = t2 + 1.0, not yet tested for overflow
        ('t1', True)
        """
        key = (n.id, off)
        v = self._lookup(key)
        if v is None:
            v = self._val(n, off)
            self.memo[-1][key] = v
        return v

    def val(self, n, off=(0, 0)) -> str:
        """The value of node ``n`` at offset ``off``, exactly as the eager operator gives it.

        Parameters
        ----------
        n : Node
            A node of the plan.
        off : tuple of int, optional
            The ``(row, column)`` offset of the cell.

        Returns
        -------
        str
            A name holding the value (a deferred result after its "non-finite -> MV" test).

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> cc.val(outputs[0].node), cc.lines[-1]
        ('t4', 't4 = t1 if ft5 else np.nan')
        """
        v = self.raw(n, off)
        if v not in self.deferred or self.assume_finite:
            return v
        key = ("finite", v)
        t = self._lookup(key)
        if t is None:
            t = self.tmp()
            self.emit(f"{t} = {v} if {self.finite(v)} else np.nan")
            self.memo[-1][key] = t
            self.finite_vals.add(t)
        return t

    def finite(self, v: str) -> str:
        """Name of the bool "v is finite" (shared by every test of v).

        Parameters
        ----------
        v : str
            A float value's name.

        Returns
        -------
        str
            The name of the test's temporary (emitted on first use).

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> cc.finite("t9"), cc.finite("t9"), cc.lines
        ('ft1', 'ft1', ['ft1 = math.fabs(t9) < np.inf'])
        """
        key = ("isfinite", v)
        f = self._lookup(key)
        if f is None:
            f = f"f{self.tmp()}"
            # fabs(v) < inf is isfinite(v) (False for NaN) in fewer vector instructions
            self.emit(f"{f} = math.fabs({v}) < np.inf")
            self.memo[-1][key] = f
        return f

    def mv_of(self, v: str, dtype) -> str:
        """Bool source "v is MV" (a deferred v is MV where it is not finite).

        Parameters
        ----------
        v : str
            A value's name or literal.
        dtype : numpy.dtype
            Its dtype.

        Returns
        -------
        str
            The test's source; ``""`` when ``v`` can never be MV (a finite literal).

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> cc.mv_of("t3", "float64"), cc.mv_of("t3", "uint8"), cc.mv_of("2.0", "float64")
        ('(t3 != t3)', '(t3 == np.uint8(255))', '')
        """
        if _never_mv(v) or self.assume_finite:
            return ""
        if v in self.deferred:
            return f"(not {self.finite(v)})"
        return f"({mv_test(v, dtype)})"

    def _val(self, n, off) -> str:
        plan = self.plan
        if not n.is_field:
            if n.kind == "const":
                return literal(n.attrs["value"], n.dtype)
            return self.b.scalar(f"s{n.id}")
        if plan.is_array(n, self.stage, off):
            self.reads.add((n.id, off))
            t = self.tmp()
            self.emit(f"{t} = {self.b.read(f'a{n.id}', off, clamp=self.checked)}")
            if _is_boolean(n) and not self.assume_finite:
                # its 0/1/255 cells as the bools "is MV" and "is true", tested once per
                # read: & | ^ ~ and ifthenelse then work on bools, as on comparisons
                m, b = f"m{t}", f"b{t}"
                self.emit(f"{m} = {t} == np.uint8(255)")
                self.emit(f"{b} = {t} == np.uint8(1)")
                self.conds[t] = _Cond(m, b, [_Leaf(n, off, False, m)])
            return t
        kind = n.kind
        kern = n.attrs.get("kernel")
        if kind == "call" and kern in _DEFERRED:
            return self._deferred(n, off)
        if kind == "call" and kern in _CMP and _same_dtypes(n):
            return self._compare(n, off)
        if kind == "call" and kern in _BOOL:
            t = self._boolop(n, off)
            if t is not None:
                return t
        if kind == "call" and kern == "_k_ifthenelse":
            t = self._ifthenelse(n, off)
            if t is not None:
                return t
        if kind == "call" and kern in ("_k_sqrt", "_k_abs") and _same_dtypes(n):
            # non-finite in, non-finite out (sqrt(inf) = inf, sqrt(-inf) = NaN): a deferred
            # argument stays deferred
            a = self.raw(n.args[0], off)
            t = self.tmp()
            for line in inline_lines(kern, [a], n.attrs["in_dtypes"], t, t):
                self.emit(line)
            if a in self.deferred:
                self.deferred.add(t)
            return t
        if kind == "call":
            args = []
            for d, want in zip(n.args, n.attrs["in_dtypes"], strict=True):
                v = self.val(d, off)
                args.append(v if d.dtype == want else f"{_NP[want.name]}({v})")
            t = self.tmp()
            fin = self.assume_finite
            for line in inline_lines(n.attrs["kernel"], args, n.attrs["in_dtypes"], t, t, fin):
                self.emit(line)
            if n.attrs["kernel"] == "_k_ifthenelse" and not fin:  # MV condition -> MV
                mv = literal(np.nan if n.dtype.kind == "f" else _int_mv(n.dtype), n.dtype)
                self.emit(f"{t} = {mv} if {args[0]} == np.uint8(255) else {t}")
            return t
        if kind == "full":
            t = self.tmp()
            self.emit(f"{t} = {_NP[n.dtype.name]}({self.val(n.args[0], off)})")
            return t
        if kind == "shift":
            dr, dc = n.attrs["offset"]
            o2 = (off[0] + dr, off[1] + dc)
            fill = literal(n.attrs["fill"], n.dtype)
            mv0 = n.attrs["mv_to_fill"]
            # a deferred value passes through a shift (fills are 0 or MV, never ±inf)
            get = self.val if mv0 else self.raw
            self.guards.add(o2)
            if self.checked and o2 != (0, 0):
                t = self.tmp()
                self.emit(f"if {self.b.inmap(o2)}:")
                self.depth += 1
                self.memo.append({})
                v = get(n.args[0], o2)
                self._shifted(t, v, fill, mv0, n.dtype)
                self.memo.pop()
                self.depth -= 1
                self.emit("else:")
                self.emit(f"    {t} = {fill}")
            else:
                v = get(n.args[0], o2)
                if not mv0:
                    return v
                t = self.tmp()
                self._shifted(t, v, fill, mv0, n.dtype)
            if v in self.deferred:
                self.deferred.add(t)
            return t
        if kind == "focal":
            a = n.args[0]
            reach = REACH[n.attrs["op"]]
            for dr in (-reach, reach):
                for dc in (-reach, reach):
                    self.reads.add((a.id, (off[0] + dr, off[1] + dc)))
            consts = "".join(  # runconst nodes (cell sizes) are kernel arguments
                f", {self.b.scalar(f's{c.id}') if hasattr(c, 'kind') else literal(c, np.float64)}"
                for c in n.attrs["consts"]
            )
            t = self.tmp()
            cell = self.b.cell(n.attrs["op"], f"a{a.id}", off)
            self.emit(f"{t} = {cell}{consts})")
            return t
        raise AssertionError(f"no code for node kind {kind}")

    def _deferred(self, n, off) -> str:
        # _k_add/_k_sub/_k_mul/_k_div/_k_neg/_k_sqr with the "non-finite result -> NaN (MV)"
        # test moved to where a value leaves a chain of these operators. Exact: a non-finite
        # operand gives a non-finite result of + - * and of the numerator of /, and NaN
        # stays NaN, so the test at the end of the chain maps to MV exactly the cells the
        # eager per-operator tests do; a denominator is always tested first (x / inf = 0).
        # _k_div's "x / 0 -> MV" needs no test of its own: x / ±0 is ±inf or NaN, which
        # that deferred test maps to MV.
        k = n.attrs["kernel"]
        t = self.tmp()
        if k in ("_k_neg", "_k_sqr"):
            a = self.raw(n.args[0], off)
            if k == "_k_neg":
                self.emit(f"{t} = -{a}")
                if a in self.deferred:
                    self.deferred.add(t)
                return t
            self.emit(f"{t} = {a} * {a}")
            self.deferred.add(t)
            return t
        x, y = n.args
        if k == "_k_div":
            b = self.val(y, off)
            a = self._operand(x, y, off)
            self.emit(f"{t} = {a} / {b}")
        else:
            # at most one operand without its MV test: the other must make the result MV
            b = self._operand(y, x, off)
            nomv = b == self._lookup(("nomv", y.id, off))
            a = self.raw(x, off) if nomv else self._operand(x, y, off)
            self.emit(f"{t} = {a} {_DEFERRED[k]} {b}")
        self.deferred.add(t)
        return t

    def _operand(self, b, a, off) -> str:
        """Raw value of operand ``b`` of a deferred ``+ - *`` (or numerator of ``/``) whose
        other operand is ``a``. An ``ifthenelse`` whose condition can be MV only where
        ``a`` is MV skips its MV test: where it would apply, ``a`` makes the result MV."""
        if not (b.kind == "call" and b.attrs["kernel"] == "_k_ifthenelse" and a.is_field):
            return self.raw(b, off)
        key = ("nomv", b.id, off)
        v = self._lookup(key) or self._lookup((b.id, off))  # computed already: no gain
        if v is not None:
            return v
        cond = self._bools(b.args[0], off)
        if cond is None or not _same_dtypes(b):
            return self.raw(b, off)
        if not all(self.implies(lf, (a, off)) for lf in cond.leaves):
            return self.raw(b, off)
        v = self._ifthenelse(b, off, nomv=True)
        self.memo[-1][key] = v
        return v

    def _cond_tmp(self, mv: str, true: str, leaves: list, cmp=None) -> str:
        """A boolean (uint8 0/1/255) temporary from its "is MV" and "is true" bools."""
        t = self.tmp()
        m = f"m{t}" if mv else "False"
        if mv:
            self.emit(f"{m} = {mv}")
        b = f"b{t}"
        self.emit(f"{b} = {true}")
        if self.assume_finite:
            self.emit(f"{t} = np.uint8({b})")
        else:
            self.emit(f"{t} = np.uint8(255) if {m} else np.uint8({b})")
        self.conds[t] = _Cond(m, b, leaves, cmp)
        return t

    def _bools(self, d, off):
        """The bools of boolean operand ``d`` at ``off`` (:class:`_Cond`), or None where it is
        not a comparison or boolean op. In the finite mode every boolean (0 or 1) has them:
        a read, a shift or a conversion gets ``v == 1`` on first use."""
        v = self.raw(d, off)
        c = self.conds.get(v)
        if c is None and self.assume_finite and d.dtype == np.uint8:
            key = ("cond", v)  # memoised in the current scope, like the value itself
            c = self._lookup(key)
            if c is None:
                b = f"b{self.tmp()}"
                self.emit(f"{b} = {v} == np.uint8(1)")
                c = self.memo[-1][key] = _Cond("False", b, [])
        return c

    def _compare(self, n, off) -> str:
        # _k_lt & co. as two bools: MV (an operand is MV) and the comparison; a deferred
        # float operand is MV where it is not finite, and compares exactly where finite
        kern = n.attrs["kernel"]
        dt = n.attrs["in_dtypes"][0]
        vals, mvs, leaves = [], [], []
        for d in n.args:
            v = self.raw(d, off) if dt.kind == "f" else self.val(d, off)
            vals.append(v)
            m = self.mv_of(v, dt)
            if m:
                mvs.append(m)
                leaves.append(_Leaf(d, off if d.is_field else (0, 0), v in self.deferred, m))
        a, b = vals
        cmp = (kern, a, b) if dt.kind == "f" and kern in _COMPLEMENT else None
        return self._cond_tmp(" | ".join(mvs), f"{a} {_CMP[kern]} {b}", leaves, cmp)

    def _boolop(self, n, off) -> str | None:
        # & | ^ ~ of booleans that are themselves comparisons or boolean ops: on the bools
        conds = [self._bools(d, off) for d in n.args]
        if any(c is None for c in conds):
            return None
        kern = n.attrs["kernel"]
        mv = " | ".join(c.mv for c in conds if c.mv != "False")
        if kern == "_k_not":
            true = f"not {conds[0].true}"
        else:
            true = f" {_BOOL[kern]} ".join(c.true for c in conds)
        return self._cond_tmp(mv, true, [lf for c in conds for lf in c.leaves])

    def _ifthenelse(self, n, off, nomv: bool = False) -> str | None:
        """``ifthenelse`` on a comparison or boolean op, choosing on its bools.

        MV where the condition is MV, except that a condition operand that is MV only
        where the chosen branch is MV anyway needs no test (``ifthenelse(h > hmin, q / h,
        0)``: where h is MV, an unordered-true comparison picks q / h, which is MV). With
        ``nomv`` no MV test at all (see :meth:`_operand`). Deferred branches stay deferred
        when the other branch is deferred or finite/NaN. None: not this form."""
        c, x, y = n.args
        cond = self._bools(c, off)
        if cond is None or not _same_dtypes(n):
            return None
        fl = n.dtype.kind == "f"
        xr, yr = self.raw(x, off), self.raw(y, off)
        keep = (
            fl
            and (xr in self.deferred or yr in self.deferred)
            and all(v in self.deferred or self._fin(v) for v in (xr, yr))
        )
        if not keep:
            xr, yr = self.val(x, off), self.val(y, off)
        true, leaves = cond.true, cond.leaves
        if nomv:
            leaves = []
        elif fl and cond.cmp is not None:
            kern, a, b = cond.cmp
            exact = [lf for lf in leaves if not lf.deferred]
            dx = [lf for lf in exact if self.implies(lf, (x, off))]
            dy = [lf for lf in exact if self.implies(lf, (y, off))]
            if dx and len(dx) >= len(dy):
                true = f"not ({a} {_COMPLEMENT[kern]} {b})"  # true also where a or b is NaN
                leaves = [lf for lf in leaves if lf not in dx]
            elif dy:  # an ordered comparison is false where a or b is NaN
                leaves = [lf for lf in leaves if lf not in dy]
        t = self.tmp()
        choose = f"({xr} if {true} else {yr})"
        if leaves:
            mv = literal(np.nan if fl else _int_mv(n.dtype), n.dtype)
            mvs = " | ".join(lf.mv for lf in leaves)
            self.emit(f"{t} = {mv} if {mvs} else {choose}")
        else:
            self.emit(f"{t} = {choose}")
        if keep:
            self.deferred.add(t)
        return t

    def _fin(self, v: str) -> bool:
        """Is v known to be finite or NaN (never ±inf)?"""
        return v in self.finite_vals or _finite_literal(v) or v == "np.nan"

    def implies(self, leaf, target, budget: int = 4096) -> bool:
        """Is ``target`` (node, offset) MV wherever ``leaf`` is MV?

        Searches the operands through which eager MV propagation is certain (arithmetic,
        comparisons, boolean ops, the condition of ``ifthenelse``, ``shift``).

        Parameters
        ----------
        leaf : _Leaf
            An operand of a condition (its node and offset).
        target : tuple
            ``(node, offset)``.
        budget : int, optional
            Most (node, offset) pairs visited before giving up.

        Returns
        -------
        bool
            True when found; False when not (or the budget ran out).

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> cc = CellCode(Backend(), plan, 0, checked=False)
        >>> a, root = graph.nodes[0], outputs[0].node
        >>> cc.implies(_Leaf(a, (0, 0), False, ""), (root, (0, 0)))
        True
        >>> cc.implies(_Leaf(a, (0, 1), False, ""), (root, (0, 0)))  # another cell
        False
        """
        key = (leaf.node.id, leaf.off, target[0].id, target[1])
        got = self._implied.get(key)
        if got is not None:
            return got
        want = (leaf.node.id, leaf.off)
        stack, seen = [target], set()
        found = False
        while stack and len(seen) < budget:
            m, o = stack.pop()
            if (m.id, o) == want:
                found = True
                break
            if (m.id, o) in seen:
                continue
            seen.add((m.id, o))
            if m.kind == "call":
                k = m.attrs["kernel"]
                if k == "_k_ifthenelse":
                    stack.append((m.args[0], o))
                elif k in _STRICT:
                    stack.extend((d, o if d.is_field else (0, 0)) for d in m.args)
            elif m.kind == "shift" and not m.attrs["mv_to_fill"]:
                dr, dc = m.attrs["offset"]
                stack.append((m.args[0], (o[0] + dr, o[1] + dc)))
        self._implied[key] = found
        return found

    def _shifted(self, t, v, fill, mv_to_fill, dtype):
        if mv_to_fill and not self.assume_finite:
            self.emit(f"{t} = {fill} if {mv_test(v, dtype)} else {v}")
        else:
            self.emit(f"{t} = {v}")


_DEFERRED = {
    "_k_add": "+",
    "_k_sub": "-",
    "_k_mul": "*",
    "_k_div": "/",
    "_k_neg": "-",
    "_k_sqr": "*",
}
_CMP = {"_k_lt": "<", "_k_le": "<=", "_k_eq": "==", "_k_ne": "!="}
_COMPLEMENT = {"_k_lt": ">=", "_k_le": ">"}  # not (a >= b): a < b, or a or b NaN
_BOOL = {"_k_and": "&", "_k_or": "|", "_k_xor": "^", "_k_not": "not"}
# kernels whose result is MV wherever an argument is MV (eager semantics)
_STRICT = {*_DEFERRED, *_CMP, *_BOOL, "_k_sqrt", "_k_abs", "_k_exp", "_k_ln", "_k_log10"}


@dataclass(frozen=True, eq=False)
class _Leaf:
    """An operand of a comparison that can be MV: node, offset, deferred?, MV test."""

    node: object
    off: tuple
    deferred: bool
    mv: str


@dataclass
class _Cond:
    """A boolean as bools: ``mv`` (name or "False"), ``true``; the operands that can make
    it MV; for a float ``<``/``<=``, (kernel, a, b)."""

    mv: str
    true: str
    leaves: list
    cmp: tuple | None = None


def _is_boolean(n) -> bool:
    """Does array node ``n`` hold a boolean map (0, 1, 255 = MV)? A boolean argument, or a
    materialised comparison or boolean operator."""
    if n.dtype != np.uint8:
        return False
    if n.kind == "input":
        return bool(n.attrs.get("boolean"))
    return n.kind == "call" and (n.attrs.get("kernel") in _CMP or n.attrs.get("kernel") in _BOOL)


def _same_dtypes(n) -> bool:
    return all(d.dtype == w for d, w in zip(n.args, n.attrs["in_dtypes"], strict=True))


_LITERAL = re.compile(r"-?\d+\.\d*(e[-+]?\d+)?|-?\d+e[-+]?\d+")


def _finite_literal(v: str) -> bool:
    return bool(_LITERAL.fullmatch(v))


def _never_mv(v: str) -> bool:
    """Is v a literal that is not MV (a finite or infinite float, an int not a sentinel)?"""
    if _finite_literal(v) or v in ("np.inf", "-np.inf"):
        return True
    m = re.fullmatch(r"np\.(int32|uint8|int64)\((-?\d+)\)", v)
    return bool(m) and int(m.group(2)) not in (255 if m.group(1) == "uint8" else -(2**31),)


def _int_mv(dtype) -> int:
    return 255 if np.dtype(dtype) == np.uint8 else -(2**31)


class Backend:
    """CPU backend: rows in ``prange``, columns in three runs (checked, interior, checked).

    Subclasses (:class:`~maplang.compile.batch.BatchBackend`,
    :class:`~maplang.compile.cuda.CudaBackend`) override the class attributes and methods
    that are specific to the loop nest and the target.

    Examples
    --------
    >>> b = Backend()
    >>> b.branch_free, b.row_index, b.extra_args
    (True, 'r', [])
    """

    decorator = '@njit(parallel=True, cache=True, error_model="numpy", nogil=True)'
    row_decorator = '@njit(cache=True, error_model="numpy", nogil=True)'
    header = (
        "import math\n\n"
        "import numpy as np\n"
        "from numba import njit, prange\n\n"
        "from maplang.compile.cells import (cell_aspect, cell_grad, cell_laplacian, cell_slope,\n"
        "                                   cell_wext, cell_wsum)\n"
        "from maplang.ops._kernel import is_mv, mv_of  # noqa: F401 - used by inlined code\n"
        "from maplang.compile.branchless import select as _sel  # noqa: F401\n"
    )

    row_index = "r"  # the row function's leading parameters
    span_index = "r"  # how a row function indexes the column spans (ejlo, jlo, ...)
    branch_free = True  # cell functions through maplang.compile.branchless
    extra_args: list = []  # kernel arguments the backend adds
    finite = False  # the finite mode (no MV tests); set on an instance by ``@fused(finite=True)``

    def scalar(self, name: str) -> str:
        """Source of the scalar argument ``name`` at the current cell (the name itself here).

        Parameters
        ----------
        name : str
            The argument (``"s2"``).

        Returns
        -------
        str
            Its source (a batch backend indexes a per-sample vector).

        Examples
        --------
        >>> Backend().scalar("s2")
        's2'
        """
        return name

    def stage_loop(self, row: str, args) -> list[str]:
        """Body of a stage kernel: the ``prange`` over rows calling the row function.

        Parameters
        ----------
        row : str
            The row function's name.
        args : list of str
            Its arguments after the row index.

        Returns
        -------
        list of str
            Source lines.

        Examples
        --------
        >>> Backend().stage_loop("row_0", ["nr", "nc"])
        ['for r in prange(er0, er1):', '    row_0(r, nr, nc)']
        """
        return ["for r in prange(er0, er1):", f"    {row}(r, {', '.join(args)})"]

    def read(self, array: str, off, clamp: bool = False) -> str:
        """Source reading ``array`` at offset ``off`` of the current cell.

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
        >>> Backend().read("a0", (1, -1))
        'a0[np.uint64(r + 1), np.uint64(c - 1)]'
        """
        # unsigned indices: Numba adds negative-index wraparound to signed ones, which keeps
        # LLVM from vectorising the interior loop (4x slower); reads are always in the map
        # (``clamp``: bounds-checked code reads an off-map neighbour at the nearest edge cell,
        # and the shift's select discards the value)
        r, c = index("r", off[0], "nr", clamp), index("c", off[1], "nc", clamp)
        return f"{array}[{r}, {c}]"

    def inmap(self, off) -> str:
        """Bool source "the cell at offset ``off`` is on the map".

        Parameters
        ----------
        off : tuple of int
            The ``(row, column)`` offset.

        Returns
        -------
        str
            The test; ``""`` for offset (0, 0).

        Examples
        --------
        >>> Backend().inmap((1, -1)), Backend().inmap((0, 0))
        ('0 <= r + 1 < nr and 0 <= c - 1 < nc', '')
        """
        tests = []
        if off[0]:
            tests.append(f"0 <= {_idx('r', off[0])} < nr")
        if off[1]:
            tests.append(f"0 <= {_idx('c', off[1])} < nc")
        return " and ".join(tests)

    def cell(self, op: str, array: str, off) -> str:
        """Start of the call of focal cell function ``op`` at offset ``off`` (the caller
        appends its constants and the closing parenthesis).

        Parameters
        ----------
        op : str
            The cell function without ``cell_`` (``"slope"``, ...).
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
        >>> Backend().cell("slope", "a0", (0, 1))
        'cell_slope(a0, r, c + 1, nr, nc'
        """
        return f"cell_{op}({array}, {_idx('r', off[0])}, {_idx('c', off[1])}, nr, nc"

    def stage_source(self, plan: Plan, k: int, guarded: bool):
        """Source of stage ``k``'s kernel, its argument names, and its array reads.

        Parameters
        ----------
        plan : Plan
            The plan.
        k : int
            The stage.
        guarded : bool
            Stores are limited to the region (the stage computes a halo around it).

        Returns
        -------
        source : str
            The row function(s) and the ``stage_<HASH>_<k>`` kernel.
        args : list of str
            The kernel's parameters, in order.
        reads : set
            ``(node id, offset)`` of the arrays it reads.

        Examples
        --------
        >>> from maplang import Field, Grid
        >>> from maplang.compile.plan import build_plan
        >>> from maplang.compile.trace import trace
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> graph, outputs, _ = trace(lambda a, b: a * b + 1.0, [x], [2.0],
        ...                           {"a": ("F", 0), "b": ("N", 0)})
        >>> plan = build_plan(graph, outputs, 1, 1)
        >>> source, args, reads = Backend().stage_source(plan, 0, False)
        >>> [line for line in source.splitlines() if line.startswith("def")][1][:22]
        'def stage_@@HASH@@_0(n'
        >>> args[-3:], reads
        (['a0', 'o0', 's2'], {(0, (0, 0))})
        """
        st = plan.stages[k]
        bodies = {}
        for checked in (False, True):
            cc = CellCode(self, plan, k, checked)
            stores = []
            for j, n in st.outputs:
                stores.append(f"{self.read(f'o{j}', (0, 0))} = {cc.val(n)}")
            red_lines = []
            for red in st.reductions:
                v = cc.val(red.args[0])
                if checked:
                    red_lines += _reduce_lines(red, v, cc.assume_finite)
                else:  # a row buffer: an in-order sum in the loop would keep it scalar
                    red_lines.append(f"rb{red.id}[np.uint64(c - ca)] = {v}")
            scratch = [f"{self.read(f'a{n.id}', (0, 0))} = {cc.val(n)}" for n in st.scratch]
            lines = cc.lines + scratch
            if guarded and checked and (stores or red_lines):
                lines.append("if rowin and g0 <= c < g1:")
                lines += ["    " + s for s in stores + red_lines]
            else:  # the interior columns lie inside the region (see the row function)
                lines += stores + red_lines
            bodies[checked] = (lines, cc)
        unchecked, cu = bodies[False]
        checked_lines, ck = bodies[True]
        guards = ck.guards | cu.guards
        reads = ck.reads | cu.reads
        rlo = max([0] + [-o[0] for o in guards])
        rhi = max([0] + [o[0] for o in guards])
        clo = max([0] + [-o[1] for o in guards])
        chi = max([0] + [o[1] for o in guards])
        scal = sorted(
            {int(t[1:]) for lines in (unchecked, checked_lines) for t in _names(lines, "s")}
        )
        arrays = sorted({i for i, _ in reads} | {n.id for n in st.scratch})
        args = ["nr", "nc", "er0", "er1", "ejlo", "ejhi", "rr0", "rr1", "jlo", "jhi"]
        args += [f"a{i}" for i in arrays] + [f"o{j}" for j, _ in st.outputs]
        for red in st.reductions:
            args += [f"pv{red.id}", f"pn{red.id}"]
        args += [f"s{i}" for i in scal] + self.extra_args
        ri = self.row_index
        # the cell code lives in serial per-row functions; the parallel kernel only loops
        # over rows (Numba's parfor passes on a large loop body cost minutes of compile
        # time), and the bounds-checked edge columns have their own function (in the same
        # function as the interior loop they slow it down by a third)
        si = self.span_index
        row_head = [f"c0 = ejlo[{si}]", f"c1 = ejhi[{si}]"]
        if guarded:
            row_head += [f"g0 = jlo[{si}]", f"g1 = jhi[{si}]", "rowin = rr0 <= r < rr1"]
        init = []
        for red in st.reductions:
            init += [f"b{red.id} = {literal(0, red.dtype)}", f"n{red.id} = 0"]
        accs = ", ".join(f"b{red.id}, n{red.id}" for red in st.reductions)
        src = []
        body = list(row_head)
        if guards or guarded:
            edge = (
                row_head
                + init
                + [
                    "na = ca - c0",
                    "for q in range(na + c1 - cb):",
                    "    c = c0 + q if q < na else cb + q - na",
                    *["    " + s for s in checked_lines],
                    f"return ({accs},)" if accs else "return 0",
                ]
            )
            src += [self.row_decorator, f"def edge_{HASH}_{k}({ri}, ca, cb, {', '.join(args)}):"]
            src += ["    " + s for s in edge] + ["", ""]
            body += [
                f"if {rlo} <= r < nr - {rhi}:",
                f"    ca = min(max(c0, {clo}), c1)",
                f"    cb = max(min(c1, nc - {chi}), ca)",
                "else:",
                "    ca = c1",
                "    cb = c1",
            ]
            if guarded:  # interior: region columns only (no store guard in the loop)
                body += [
                    "if rowin:",
                    "    ca = min(max(ca, g0), cb)",
                    "    cb = max(min(cb, g1), ca)",
                    "else:",
                    "    ca = c1",
                    "    cb = c1",
                ]
            body.append(
                f"e = edge_{HASH}_{k}({ri}, ca, cb, {', '.join(args)})  # edge columns, checked"
            )
            for i, red in enumerate(st.reductions):
                body += [f"b{red.id} = e[{2 * i}]", f"n{red.id} = e[{2 * i + 1}]"]
        else:
            body += init + ["ca = c0", "cb = c1"]
        for red in st.reductions:
            body.append(f"rb{red.id} = np.empty(cb - ca, {_NP[red.dtype.name]})")
        body += ["for c in range(ca, cb):  # interior columns", *["    " + s for s in unchecked]]
        for red in st.reductions:  # in column order, after the edge columns
            v = f"rb{red.id}[np.uint64(c - ca)]"
            fin = cu.assume_finite
            body += ["for c in range(ca, cb):", *["    " + s for s in _reduce_lines(red, v, fin)]]
            body += [f"pv{red.id}[{ri}] = b{red.id}", f"pn{red.id}[{ri}] = n{red.id}"]
        src += [self.row_decorator, f"def row_{HASH}_{k}({ri}, {', '.join(args)}):"]
        src += ["    " + s for s in body]
        src += ["", "", self.decorator, f"def stage_{HASH}_{k}({', '.join(args)}):"]
        src += ["    " + s for s in self.stage_loop(f"row_{HASH}_{k}", args)]
        return "\n".join(src) + "\n", args, reads


def _names(lines, prefix):
    import re

    out = set()
    for line in lines:
        out.update(re.findall(rf"\b{prefix}\d+\b", line))
    return out


def mv_test(v: str, dtype) -> str:
    """Source of "v is MV" for a value of ``dtype`` (as maplang.ops._kernel.is_mv).

    Parameters
    ----------
    v : str
        The value's name.
    dtype : numpy.dtype
        Its dtype (NaN for floats, the scale's sentinel for integers).

    Returns
    -------
    str
        The test's source.

    Examples
    --------
    >>> mv_test("t1", "float64"), mv_test("t1", "uint8")
    ('t1 != t1', 't1 == np.uint8(255)')
    """
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return f"{v} != {v}"
    return f"{v} == {literal(_int_mv(dtype), dtype)}"


def _reduce_lines(red, v, assume_finite=False):
    op, i = red.attrs["op"], red.id
    # the finite mode counts every cell (a NaN from arithmetic joins a sum; a max or min
    # keeps the first value of the row, then only values that compare greater or smaller)
    if op == "count":
        lines = [f"n{i} += 1"]
    elif op == "sum":
        lines = [f"b{i} += {v}", f"n{i} += 1"]
    else:
        cmp = ">" if op == "max" else "<"
        lines = [f"if n{i} == 0 or {v} {cmp} b{i}:", f"    b{i} = {v}", f"n{i} += 1"]
    if assume_finite:
        return lines
    return [f"if not ({mv_test(v, red.args[0].dtype)}):", *["    " + s for s in lines]]


def margins(plan: Plan, stage_reads: dict) -> dict:
    """Extent margins (top, bottom, left, right) per stage: how far beyond the region each
    stage must compute so that later stages can read its scratch buffers at their offsets.

    Parameters
    ----------
    plan : Plan
        The plan.
    stage_reads : dict
        Kernel stage -> set of ``(node id, offset)`` array reads of its source.

    Returns
    -------
    dict
        Stage -> ``(top, bottom, left, right)`` in cells (``FULL``: the whole map).

    Examples
    --------
    >>> from maplang import Field, Grid, slope
    >>> from maplang.compile.plan import build_plan
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, _ = trace(lambda a: slope(a * 2.0), [x], [], {"a": ("F", 0)})
    >>> plan = build_plan(graph, outputs, 1, 0)
    >>> reads = {k: Backend().stage_source(plan, k, False)[2] for k in (0, 1)}
    >>> margins(plan, reads)  # the slope reads stage 0's scratch 2 cells around
    {1: (0, 0, 0, 0), 0: (2, 2, 2, 2)}
    """
    need = {}  # scratch node id -> margin
    for nid in plan.full_margin:
        need[nid] = (FULL,) * 4
    stage_margin = {}
    for k in sorted(stage_reads, reverse=True):
        st = plan.stages[k]
        m = (0, 0, 0, 0)
        for n in st.scratch:
            nm = need.get(n.id, (0, 0, 0, 0))
            m = tuple(max(a, b) for a, b in zip(m, nm, strict=True))
        stage_margin[k] = m
        for nid, (dr, dc) in stage_reads[k]:
            if nid in plan.scratch and plan.nodes[nid].kind not in ("input", "eager"):
                cur = need.get(nid, (0, 0, 0, 0))
                want = (
                    m[0] + max(-dr, 0),
                    m[1] + max(dr, 0),
                    m[2] + max(-dc, 0),
                    m[3] + max(dc, 0),
                )
                need[nid] = tuple(max(a, b) for a, b in zip(cur, want, strict=True))
    return stage_margin


def generate(plan: Plan, backend: Backend | None = None):
    """Source of the plan's module and, per kernel stage, (argument names, margin, reads).

    Stages whose scratch buffers later stages read at neighbour offsets compute a halo
    around the region (their margin), with stores guarded to the region; with a
    branch-free backend the cell functions go through
    :func:`~maplang.compile.branchless.branchless`.

    Parameters
    ----------
    plan : Plan
        The plan (:func:`~maplang.compile.plan.build_plan`).
    backend : Backend, optional
        The target (default the CPU backend).

    Returns
    -------
    source : str
        The module, with ``HASH`` where :func:`~maplang.compile.cache.load` puts the key.
    meta : dict
        Kernel stage -> ``(argument names, margin (top, bottom, left, right), reads)``.

    Examples
    --------
    The slope's argument is stored in stage 0 over a 2-cell halo that stage 1 reads:

    >>> from maplang import Field, Grid, slope
    >>> from maplang.compile.plan import build_plan
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, _ = trace(lambda a: slope(a * 2.0), [x], [], {"a": ("F", 0)})
    >>> source, meta = generate(build_plan(graph, outputs, 1, 0))
    >>> {k: margin for k, (_, margin, _) in meta.items()}
    {0: (2, 2, 2, 2), 1: (0, 0, 0, 0)}
    >>> "def stage_@@HASH@@_1(" in source
    True
    """
    backend = backend or Backend()
    ks = [k for what, k in plan.steps if what == "kernel"]
    # margins need the reads of later stages first: generate unguarded, then regenerate
    # the stages that turn out to need a halo with the region guard
    info = {}
    for k in ks:
        info[k] = backend.stage_source(plan, k, guarded=False)
    marg = margins(plan, {k: info[k][2] for k in ks})
    parts = [backend.header]
    if backend.finite:  # a statement (the branch-free pass drops comments): its own hash
        parts.append("FINITE_MODE = True  # no missing-value tests (docs/fused.md)\n")
    meta = {}
    for k in ks:
        guarded = marg[k] != (0, 0, 0, 0)
        src, args, reads = backend.stage_source(plan, k, guarded) if guarded else info[k]
        parts.append("\n\n" + src)
        meta[k] = (args, marg[k], reads)
    source = "".join(parts)
    if backend.branch_free:  # ast cannot parse the "@@HASH@@" marker: swap in an identifier
        token = "mlfhashtoken"
        source = branchless(source.replace(HASH, token)).replace(token, HASH)
    return source, meta
