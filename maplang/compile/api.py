"""``@fused``: compile a function of maplang operators into Numba kernels on its first call.

::

    @fused
    def step(h, hu, z, dt):
        ...                                # ordinary maplang operators
        return h_new, hu_new

    h, hu = step(h, hu, z, 0.1)            # first call: trace, generate, compile
    step(h, hu, z, 0.05, out=(h, hu))      # in place, no recompilation (dt is a runtime number)
    step(h, hu, z, 0.05, region=(1, nr - 1, 1, nc - 1))   # only the cells of a box

A trace is kept per *signature*: for each argument, Field (its value scale and grid) or
number (its Python type). ``step.source`` is the generated source of the last call's
signature, ``step.source_path`` its file; ``MAPLANG_FUSED_DEBUG=1`` prints the path when a
trace is compiled. ``step.n_traces`` counts traces, ``step.n_compiles`` kernel compilations
(or loads from Numba's disk cache), for tests of "no recompilation".
"""

from __future__ import annotations

import functools
import inspect
import os
import sys

from ..field import Field
from ..ops.local import _is_number
from .cache import load
from .codegen import generate
from .node import SymNumber
from .plan import build_plan
from .runtime import Executable
from .trace import trace


class FusedFunction:
    """A ``@fused`` function: call it like the original (plus ``out=`` and ``region=``)."""

    def __init__(self, fn):
        self.fn = fn
        self._sig = inspect.signature(fn)
        self._exes: dict = {}
        self._last = None
        self.n_traces = 0
        functools.update_wrapper(self, fn)

    def __call__(self, *args, out=None, region=None, **kwargs):
        """Run the compiled kernels; ``out``: Field or tuple of Fields to write the Field
        results into (any may be an argument: in place); ``region``: (r0, r1, c0, c1) box or
        (r0, r1, jlo, jhi) per-row column spans (see maplang.compile.runtime)."""
        try:
            bound = self._sig.bind(*args, **kwargs)
        except TypeError as exc:
            raise TypeError(f"{self.__name__}: {exc}") from None
        bound.apply_defaults()
        fields, numbers, names, key = [], [], {}, []
        grid = None
        for name, v in bound.arguments.items():
            if isinstance(v, Field):
                if isinstance(v._data, SymNumber) or not hasattr(v._data, "shape"):
                    raise TypeError(f"{self.__name__}: argument {name} is a traced Field")
                if grid is None:
                    grid = v.grid
                else:
                    grid.check_same(v.grid, f"{self.__name__} arguments {name} and others")
                names[name] = ("F", len(fields))
                fields.append(v)
                key.append((name, "F", v.scale, v.grid))
            elif _is_number(v) and not isinstance(v, SymNumber):
                names[name] = ("N", len(numbers))
                numbers.append(v)
                key.append((name, "N", type(v)))
            else:
                raise TypeError(
                    f"{self.__name__}: argument {name} must be a Field or a number, got "
                    f"{type(v).__name__}"
                )
        if grid is None:
            raise TypeError(f"{self.__name__}: at least one argument must be a Field")
        key = tuple(key)
        exe = self._exes.get(key)
        if exe is None:
            exe = self._exes[key] = self._build(fields, numbers, names, grid)
        self._last = exe
        single = exe.single
        if out is not None:
            out = (out,) if isinstance(out, Field) else tuple(out)
            self._check_out(exe, out, grid)
        results = exe.run([f._data for f in fields], numbers, out, region)
        return results[0] if single else tuple(results)

    def _check_out(self, exe, out, grid):
        outs = exe.plan.outputs
        if len(out) != len(outs):
            raise ValueError(
                f"{self.__name__}: out= has {len(out)} entries; the function returns {len(outs)}"
            )
        seen = []
        for j, (o, t) in enumerate(zip(outs, out, strict=True)):
            if o.kind != "field":
                if t is not None:
                    raise ValueError(f"{self.__name__}: out[{j}] must be None (a number result)")
                continue
            if not isinstance(t, Field):
                raise TypeError(f"{self.__name__}: out[{j}] must be a Field")
            grid.check_same(t.grid, f"{self.__name__} out[{j}] and the arguments")
            if t.scale is not o.scale or t.dtype != o.node.dtype:
                raise ValueError(
                    f"{self.__name__}: out[{j}] has value scale {t.scale}; result {j} is {o.scale}"
                )
            if any(t._data is s for s in seen):
                raise ValueError(f"{self.__name__}: out[{j}] is also another entry of out=")
            seen.append(t._data)

    def _build(self, fields, numbers, names, grid):
        graph, outputs, single = trace(self.fn, fields, numbers, names)
        self.n_traces += 1
        plan = build_plan(graph, outputs, len(fields), len(numbers))
        source, meta = generate(plan)
        module, path = load(source)
        exe = Executable(plan, module, meta, grid, [f.scale for f in fields])
        exe.single = single
        exe.source_path = path
        if os.environ.get("MAPLANG_FUSED_DEBUG"):
            print(f"fused {self.__name__}: generated {path}", file=sys.stderr)
        return exe

    @property
    def source(self) -> str:
        """Generated source of the most recently called signature."""
        if self._last is None:
            raise RuntimeError(f"{self.__name__} has not been called yet (nothing traced)")
        return self._last.source_path.read_text()

    @property
    def source_path(self):
        return None if self._last is None else self._last.source_path

    @property
    def n_compiles(self) -> int:
        """Kernel compilations (or Numba disk-cache loads) over all signatures."""
        return sum(len(k.signatures) for e in self._exes.values() for k in e.kernels.values())


def fused(fn=None):
    """Decorator: compile ``fn`` (maplang operators on Fields and numbers) into fused kernels.

    See :mod:`maplang.compile.api` and docs/fused.md.
    """
    if fn is None:
        return fused
    return FusedFunction(fn)
