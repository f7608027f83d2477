"""Python source for the kernels of a :class:`~maplang.compile.plan.Plan` (CPU backend).

One ``@njit(parallel=True)`` function per non-empty stage. Its loop nest is::

    for r in prange(er0, er1):            # rows of the stage's extent
        for c in <checked columns>:        # map edges: neighbour reads bounds-checked
        for c in <interior columns>:       # unchecked straight-line code, vectorises
        for c in <checked columns>:
        <per-row reduction partials>

Cell code is produced by :class:`CellCode` as straight-line assignments ``tN = ...`` calling
the scalar kernels of :mod:`maplang.compile.kernels` (shared with eager evaluation). The
``Backend`` class owns everything that is specific to the loop nest and the target
(decorator, loop headers, array indexing), so a batch axis (a leading sample index) or a
``numba.cuda`` backend (one thread per cell) subclasses it and reuses :class:`CellCode`.
"""

from __future__ import annotations

import math

import numpy as np

from .cells import REACH
from .plan import FULL, Plan

HASH = "@@HASH@@"  # replaced by the source hash (unique function names)
_NP = {"float64": "np.float64", "int32": "np.int32", "uint8": "np.uint8", "int64": "np.int64"}


def literal(value, dtype) -> str:
    """Source text of a constant of ``dtype`` (exact: floats by repr)."""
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


class CellCode:
    """Straight-line code computing plan roots at one cell (r, c) of one stage."""

    def __init__(self, backend: Backend, plan: Plan, stage: int, checked: bool):
        self.b, self.plan, self.stage, self.checked = backend, plan, stage, checked
        self.lines: list[str] = []
        self.depth = 0
        self.memo: list[dict] = [{}]
        self.n = 0
        self.reads: set = set()  # (node id, offset) array reads
        self.guards: set = set()  # offsets whose in-map test a shift needs

    def emit(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def tmp(self) -> str:
        self.n += 1
        return f"t{self.n}"

    def val(self, n, off=(0, 0)) -> str:
        key = (n.id, off)
        for m in reversed(self.memo):
            if key in m:
                return m[key]
        v = self._val(n, off)
        self.memo[-1][key] = v
        return v

    def _val(self, n, off) -> str:
        plan = self.plan
        if not n.is_field:
            if n.kind == "const":
                return literal(n.attrs["value"], n.dtype)
            return f"s{n.id}"
        if plan.is_array(n, self.stage, off):
            self.reads.add((n.id, off))
            t = self.tmp()
            self.emit(f"{t} = {self.b.read(f'a{n.id}', off)}")
            return t
        kind = n.kind
        if kind == "call":
            args = []
            for d, want in zip(n.args, n.attrs["in_dtypes"], strict=True):
                v = self.val(d, off)
                args.append(v if d.dtype == want else f"{_NP[want.name]}({v})")
            t = self.tmp()
            self.emit(f"{t} = K.{n.attrs['kernel']}({', '.join(args)})")
            if n.attrs["kernel"] == "_k_ifthenelse":  # the wrapper's rule: MV condition -> MV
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
            t = self.tmp()
            if self.checked and o2 != (0, 0):
                self.guards.add(o2)
                self.emit(f"if {self.b.inmap(o2)}:")
                self.depth += 1
                self.memo.append({})
                v = self.val(n.args[0], o2)
                self._shifted(t, v, fill, n.attrs["mv_to_fill"])
                self.memo.pop()
                self.depth -= 1
                self.emit("else:")
                self.emit(f"    {t} = {fill}")
            else:
                self.guards.add(o2)
                v = self.val(n.args[0], o2)
                self._shifted(t, v, fill, n.attrs["mv_to_fill"])
            return t
        if kind == "focal":
            a = n.args[0]
            reach = REACH[n.attrs["op"]]
            for dr in (-reach, reach):
                for dc in (-reach, reach):
                    self.reads.add((a.id, (off[0] + dr, off[1] + dc)))
            consts = "".join(f", {literal(c, np.float64)}" for c in n.attrs["consts"])
            t = self.tmp()
            cell = self.b.cell(n.attrs["op"], f"a{a.id}", off)
            self.emit(f"{t} = {cell}{consts})")
            return t
        raise AssertionError(f"no code for node kind {kind}")

    def _shifted(self, t, v, fill, mv_to_fill):
        if mv_to_fill:
            self.emit(f"{t} = {fill} if is_mv({v}) else {v}")
        else:
            self.emit(f"{t} = {v}")


def _int_mv(dtype) -> int:
    return 255 if np.dtype(dtype) == np.uint8 else -(2**31)


class Backend:
    """CPU backend: rows in ``prange``, columns in three runs (checked, interior, checked)."""

    decorator = '@njit(parallel=True, cache=True, error_model="numpy", nogil=True)'
    header = (
        "import numpy as np\n"
        "from numba import njit, prange\n\n"
        "from maplang.compile.cells import (cell_aspect, cell_grad, cell_laplacian, cell_slope,\n"
        "                                   cell_wext, cell_wsum)\n"
        "from maplang.compile import kernels as K\n"
        "from maplang.ops._kernel import is_mv\n"
    )

    def read(self, array: str, off) -> str:
        return f"{array}[{_idx('r', off[0])}, {_idx('c', off[1])}]"

    def inmap(self, off) -> str:
        tests = []
        if off[0]:
            tests.append(f"0 <= {_idx('r', off[0])} < nr")
        if off[1]:
            tests.append(f"0 <= {_idx('c', off[1])} < nc")
        return " and ".join(tests)

    def cell(self, op: str, array: str, off) -> str:
        return f"cell_{op}({array}, {_idx('r', off[0])}, {_idx('c', off[1])}, nr, nc"

    def stage_source(self, plan: Plan, k: int, guarded: bool):
        """Source of stage k's kernel, its argument names, and its array reads."""
        st = plan.stages[k]
        bodies = {}
        for checked in (False, True):
            cc = CellCode(self, plan, k, checked)
            stores = []
            for j, n in st.outputs:
                stores.append(f"o{j}[r, c] = {cc.val(n)}")
            red_lines = []
            for red in st.reductions:
                v = cc.val(red.args[0])
                red_lines += _reduce_lines(red, v)
            scratch = [f"a{n.id}[r, c] = {cc.val(n)}" for n in st.scratch]
            lines = cc.lines + scratch
            if guarded and (stores or red_lines):
                lines.append("if rowin and g0 <= c < g1:")
                lines += ["    " + s for s in stores + red_lines]
            else:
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
        scal = sorted({int(t[1:]) for lines in (unchecked, checked_lines)
                       for t in _names(lines, "s")})
        arrays = sorted({i for i, _ in reads} | {n.id for n in st.scratch})
        args = ["nr", "nc", "er0", "er1", "ejlo", "ejhi", "rr0", "rr1", "jlo", "jhi"]
        args += [f"a{i}" for i in arrays] + [f"o{j}" for j, _ in st.outputs]
        for red in st.reductions:
            args += [f"pv{red.id}", f"pn{red.id}"]
        args += [f"s{i}" for i in scal]
        src = [self.decorator, f"def stage_{HASH}_{k}({', '.join(args)}):"]
        src.append("    for r in prange(er0, er1):")
        body = ["c0 = ejlo[r]", "c1 = ejhi[r]"]
        if guarded:
            body += ["g0 = jlo[r]", "g1 = jhi[r]", "rowin = rr0 <= r < rr1"]
        for red in st.reductions:
            zero = literal(0, red.dtype)
            body += [f"b{red.id} = {zero}", f"n{red.id} = 0"]
        if guards:
            body += [
                f"if {rlo} <= r < nr - {rhi}:",
                f"    ca = min(max(c0, {clo}), c1)",
                f"    cb = max(min(c1, nc - {chi}), ca)",
                "else:",
                "    ca = c1",
                "    cb = c1",
                "for c in range(c0, ca):",
                *["    " + s for s in checked_lines],
                "for c in range(ca, cb):",
                *["    " + s for s in unchecked],
                "for c in range(cb, c1):",
                *["    " + s for s in checked_lines],
            ]
        else:
            body += ["for c in range(c0, c1):", *["    " + s for s in unchecked]]
        for red in st.reductions:
            body += [f"pv{red.id}[r] = b{red.id}", f"pn{red.id}[r] = n{red.id}"]
        src += ["        " + s for s in body]
        return "\n".join(src) + "\n", args, reads


def _names(lines, prefix):
    import re

    out = set()
    for line in lines:
        out.update(re.findall(rf"\b{prefix}\d+\b", line))
    return out


def _reduce_lines(red, v):
    op, i = red.attrs["op"], red.id
    if op == "count":
        return [f"if not is_mv({v}):", f"    n{i} += 1"]
    if op == "sum":
        return [f"if not is_mv({v}):", f"    b{i} += {v}", f"    n{i} += 1"]
    cmp = ">" if op == "max" else "<"
    return [
        f"if not is_mv({v}):",
        f"    if n{i} == 0 or {v} {cmp} b{i}:",
        f"        b{i} = {v}",
        f"    n{i} += 1",
    ]


def margins(plan: Plan, stage_reads: dict) -> dict:
    """Extent margins (top, bottom, left, right) per stage: how far beyond the region each
    stage must compute so that later stages can read its scratch buffers at their offsets."""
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
                want = (m[0] + max(-dr, 0), m[1] + max(dr, 0), m[2] + max(-dc, 0),
                        m[3] + max(dc, 0))
                need[nid] = tuple(max(a, b) for a, b in zip(cur, want, strict=True))
    return stage_margin


def generate(plan: Plan, backend: Backend | None = None):
    """Source of the plan's module and, per kernel stage, (argument names, margin, reads)."""
    backend = backend or Backend()
    ks = [k for what, k in plan.steps if what == "kernel"]
    # margins need the reads of later stages first: generate unguarded, then regenerate
    # the stages that turn out to need a halo with the region guard
    info = {}
    for k in ks:
        info[k] = backend.stage_source(plan, k, guarded=False)
    marg = margins(plan, {k: info[k][2] for k in ks})
    parts = [backend.header]
    meta = {}
    for k in ks:
        guarded = marg[k] != (0, 0, 0, 0)
        src, args, reads = backend.stage_source(plan, k, guarded) if guarded else info[k]
        parts.append("\n\n" + src)
        meta[k] = (args, marg[k], reads)
    return "".join(parts), meta
