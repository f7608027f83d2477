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

from ..field import Field, ValueScale, as_scale
from .codegen import Backend
from .runtime import Executable, _combine_extreme, _combine_sum, _copy_spans, _extent, _spans


class FieldBatch:
    """S Fields of one value scale on one grid, stored as one (S, rows, cols) array."""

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
        grid = like.grid if hasattr(like, "grid") else like
        vs = as_scale(scale)
        return cls(np.full((samples, *grid.shape), value, dtype=vs.dtype), grid, vs)

    @property
    def samples(self) -> int:
        return self._data.shape[0]

    @property
    def dtype(self):
        return self._data.dtype

    def sample(self, i: int) -> Field:
        """Sample i as a Field (a view: writes go to the batch)."""
        return Field(self._data[i], self.grid, self.scale)

    def copy(self) -> FieldBatch:
        return FieldBatch(self._data.copy(), self.grid, self.scale)

    def __repr__(self) -> str:
        return f"FieldBatch({self.samples} x {self.scale}, {self.grid})"


class BatchBackend(Backend):
    """CPU backend with a leading sample index ``smp`` on batched arrays and numbers."""

    row_index = "smp, r"
    extra_args = ["active"]

    def __init__(self, batched: set):
        self.batched = batched  # names of (S, rows, cols) arrays

    def scalar(self, name: str) -> str:
        return f"{name}[smp]"

    def read(self, array: str, off) -> str:
        if array in self.batched or array.startswith("o"):
            r = f"np.uint64({_idx('r', off[0])})"
            c = f"np.uint64({_idx('c', off[1])})"
            return f"{array}[smp, {r}, {c}]"
        return super().read(array, off)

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
    """Array names that carry the sample axis: batched inputs, every scratch and eager result."""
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
        active = (np.ones(S, np.uint8) if active is None
                  else np.ascontiguousarray(active, dtype=np.uint8))
        if active.shape != (S,):
            raise ValueError(f"fused: active= must have one flag per sample ({S})")
        on = np.flatnonzero(active)
        env = dict(self._bbuffers(S, nr, nc))
        env["active"] = active
        for name, i in self._inputs:
            env[name] = arrays[i]
        vals = {nid: np.full(S, v) for nid, v in self._consts.items()}
        for nid, i in self._params:
            v = numbers[i]
            vals[nid] = v if isinstance(v, np.ndarray) else np.full(S, v)
        field_outs = [(j, o) for j, o in enumerate(plan.outputs) if o.kind == "field"]
        copy_back = []
        for j, o in field_outs:
            if out is not None:
                dst = out[j]._data
                buf = dst
                if any(np.may_share_memory(dst, a) and not self._direct_ok(j, i)
                       for i, a in enumerate(arrays)):
                    buf = np.empty_like(dst)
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
                res = np.empty(S, dtype=object)
                for s in on:
                    res[s] = fn(*[a[s] for a in args])
                vals[n.id] = _typed(res, on, n.dtype)
            elif what == "kernel":
                args, margin, _ = self.meta[n]
                ext = ((r0, r1, jlo, jhi) if margin == (0, 0, 0, 0)
                       else _extent(r0, r1, jlo, jhi, margin, nr, nc))
                env.update(er0=ext[0], er1=ext[1], ejlo=ext[2], ejhi=ext[3],
                           rr0=r0, rr1=r1, jlo=jlo, jhi=jhi)
                call = base + [env[a] if e else vals[a] for e, a in self._fetch[n]]
                self.kernels[n](*call)
            elif what == "reduce":
                pv, pn = env[f"pv{n.id}"], env[f"pn{n.id}"]
                op = n.attrs["op"]
                res = np.empty(S, dtype=object)
                for s in on:
                    if op in ("sum", "count"):
                        res[s] = _combine_sum(pv[s].astype(np.float64), pn[s], r0, r1)
                    else:
                        res[s] = _combine_extreme(pv[s], pn[s], r0, r1, op == "max")
                vals[n.id] = res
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
                            call.append(vals[a.node.id][s])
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
                results.append(out[j] if out is not None
                               else FieldBatch(env[f"o{j}"], grid, o.scale))
            elif o.kind == "number":
                results.append(vals[o.node.id])
            else:
                results.append(o.value)
        return results


_ELEMENTWISE = {
    float: lambda a: np.asarray(a, dtype=np.float64),
    operator.add: np.add, operator.sub: np.subtract, operator.mul: np.multiply,
    operator.neg: np.negative, abs: np.abs,
}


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
