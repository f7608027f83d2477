"""``numba.cuda`` backend of the fused graph: ``@fused(device="cuda")``, one thread per cell.

The planner and the cell code (:class:`~maplang.compile.codegen.CellCode`) are the CPU
backend's; only the loop nest differs: each stage is a ``@cuda.jit`` kernel on a 2-D grid
of threads over the stage's extent (every cell takes the bounds-checked path). A map
reduction stores its argument inside the region into a buffer, and the per-row partials
are summed on the host in row and column order, so results do not depend on the launch
configuration (they can differ from the CPU path in the last bits: 1e-12 relative).

With FieldBatch arguments (:mod:`~maplang.compile.batch`) the kernels run on a 3-D grid of
threads, one per cell and sample (:class:`CudaBatchBackend`): the sample is the grid's third
axis, each with its own numbers, region spans and ``active`` flag, and reductions give one
value per sample (summed on the host in row and column order, as above).

Limits: arrays are copied to the device before and back after each
kernel (correct, not fast); 3x3 focal operators and operators with no fused form are
CPU-only (a clear error when traced for CUDA). Tested under Numba's CUDA simulator
(``NUMBA_ENABLE_CUDASIM=1``) against the CPU path.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .batch import (
    BatchBackend,
    BatchExecutable,
    _combine_extreme_batch,
    _combine_sum_batch,
    _Pairs,
)
from .codegen import HASH, Backend, CellCode, _names
from .node import FusedTraceError
from .runtime import Executable, _combine

__all__ = ["CudaBackend", "CudaBatchBackend", "CudaBatchExecutable", "CudaExecutable"]

BLOCK = (16, 16)
BLOCK3 = (16, 16, 1)  # rows, columns, samples: a sample per grid layer


class CudaBackend(Backend):
    """Code generation for ``numba.cuda``: one ``@cuda.jit`` kernel per stage, a thread per cell.

    The cell code is the CPU backend's (:class:`~maplang.compile.codegen.CellCode`), with its
    branches kept; every cell takes the bounds-checked path.

    Examples
    --------
    >>> CudaBackend().decorator, CudaBackend.branch_free
    ('@cuda.jit', False)
    """

    branch_free = False  # numba.cuda kernels keep their branches (the simulator runs Python)
    decorator = "@cuda.jit"
    header = "import math\n\nimport numpy as np\nfrom numba import cuda\n"

    def thread_head(self) -> list[str]:
        """Source lines that give the thread its cell ``r`` (before adding ``er0``), ``c``.

        Returns
        -------
        list of str

        Examples
        --------
        >>> CudaBackend().thread_head()
        ['r, c = cuda.grid(2)']
        """
        return ["r, c = cuda.grid(2)"]

    def cell(self, op, array, off):
        """3x3 focal operators are CPU-only: always raises.

        Parameters
        ----------
        op : str
            The focal cell function (``"slope"``, ...).
        array : str
            Name of the array it reads.
        off : tuple of int
            The cell offset.

        Raises
        ------
        FusedTraceError
            Naming the operator.

        Examples
        --------
        >>> CudaBackend().cell("slope", "a0", (0, 0))  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        maplang.compile.node.FusedTraceError: fused(device='cuda'): the focal operator slope ...
        """
        raise FusedTraceError(f"fused(device='cuda'): the focal operator {op} is CPU-only")

    def stage_source(self, plan, k: int, guarded: bool):
        """Source of stage ``k``'s CUDA kernel, its argument names and its array reads.

        Parameters
        ----------
        plan : Plan
            The plan (:func:`~maplang.compile.plan.build_plan`).
        k : int
            The stage.
        guarded : bool
            Stores are limited to the region (the stage's extent is larger than it).

        Returns
        -------
        source : str
            The kernel, named ``stage_<HASH>_<k>``.
        args : list of str
            Its parameters, in order.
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
        >>> source, args, reads = CudaBackend().stage_source(build_plan(graph, outputs, 1, 1),
        ...                                                  0, False)
        >>> print(source.splitlines()[0]); print(source.splitlines()[2])
        @cuda.jit
            r, c = cuda.grid(2)
        >>> args[-3:], reads
        (['a0', 'o0', 's2'], {(0, (0, 0))})
        """
        st = plan.stages[k]
        cc = CellCode(self, plan, k, checked=True)
        si = self.span_index
        stores = [f"{self.read(f'o{j}', (0, 0))} = {cc.val(n)}" for j, n in st.outputs]
        stores += [f"rb{red.id}[{si}, c] = {cc.val(red.args[0])}" for red in st.reductions]
        scratch = [f"{self.read(f'a{n.id}', (0, 0))} = {cc.val(n)}" for n in st.scratch]
        lines = cc.lines + scratch
        if guarded and stores:
            lines.append(f"if rr0 <= r < rr1 and jlo[{si}] <= c < jhi[{si}]:")
            lines += ["    " + s for s in stores]
        else:
            lines += stores
        scal = sorted({int(t[1:]) for t in _names(lines, "s")})
        arrays = sorted({i for i, _ in cc.reads} | {n.id for n in st.scratch})
        args = ["nr", "nc", "er0", "er1", "ejlo", "ejhi", "rr0", "rr1", "jlo", "jhi"]
        args += [f"a{i}" for i in arrays] + [f"o{j}" for j, _ in st.outputs]
        args += [f"rb{red.id}" for red in st.reductions] + [f"s{i}" for i in scal]
        args += self.extra_args
        src = [self.decorator, f"def stage_{HASH}_{k}({', '.join(args)}):"]
        body = [
            *self.thread_head(),
            "r += er0",
            "if r >= er1:",
            "    return",
            f"if c < ejlo[{si}] or c >= ejhi[{si}]:",
            "    return",
            *lines,
        ]
        src += ["    " + s for s in body]
        return "\n".join(src) + "\n", args, cc.reads


@njit(cache=True)
def _row_partials(buf, r0, r1, jlo, jhi, op, pv, pn, skip_mv=True):
    """Per-row (value, count) of the non-MV cells of ``buf`` in the region, in column order;
    op 0 sum/count, 1 max, 2 min; ``skip_mv`` False (the finite mode): of every cell, as the
    CPU kernels do there."""
    for r in range(r0, r1):
        b = 0.0
        n = 0
        for c in range(jlo[r], jhi[r]):
            v = buf[r, c]
            if skip_mv and v != v:
                continue
            if op == 0:
                b += v
            elif n == 0 or (v > b if op == 1 else v < b):
                b = v
            n += 1
        pv[r] = b
        pn[r] = n


class CudaExecutable(Executable):
    """Runs a plan's stages as CUDA kernels (see the module docstring).

    The step loop is :class:`~maplang.compile.runtime.Executable`'s; this class launches
    the kernels (copying their arrays to and from the device), sums reductions from their
    buffers on the host, and writes ``out=`` results through a buffer copied in at the end.

    Parameters
    ----------
    plan : Plan
        The plan.
    module : module
        The generated module of :class:`CudaBackend` source.
    meta : dict
        Stage index -> ``(argument names, margin, array reads)``.
    grid : Grid
        The grid the function was traced on.
    input_scales : list of ValueScale
        Value scales of the Field arguments.

    Examples
    --------
    ``@fused(device="cuda")`` builds one; running it needs a CUDA device or Numba's
    simulator (``NUMBA_ENABLE_CUDASIM=1`` before Numba is imported):

    >>> from maplang import Field, Grid
    >>> from maplang.compile import fused
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> twice = fused(device="cuda")(lambda a: a * 2.0)
    >>> twice(x).values  # doctest: +SKIP
    array([[2., 2., 2.],
           [2., 2., 2.],
           [2., 2., 2.]])
    """

    def run(self, arrays, numbers, out=None, region=None):
        """Perform the plan's steps for one call, copying arrays to and from the device.

        Parameters
        ----------
        arrays : list of numpy.ndarray
            The Field arguments' arrays.
        numbers : list
            The number arguments.
        out : list of Field, optional
            Fields the field outputs are copied into.
        region : tuple, optional
            ``(r0, r1, c0, c1)`` or ``(r0, r1, jlo, jhi)`` (default all cells).

        Returns
        -------
        list
            One item per output: a Field, a number or a plain value.

        Raises
        ------
        FusedTraceError
            A reduction of a non-scalar map, or an operator with no fused form (CPU-only).

        Examples
        --------
        Through ``@fused(device="cuda")`` (a device or the simulator is needed):

        >>> from maplang import Field, Grid
        >>> from maplang.compile import fused
        >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
        >>> fused(device="cuda")(lambda a: a + 1.0)(x).values.tolist()  # doctest: +SKIP
        [[2.0, 2.0, 2.0], [2.0, 2.0, 2.0], [2.0, 2.0, 2.0]]
        """
        self._check_reductions()
        return super().run(arrays, numbers, out, region)

    def _check_reductions(self):
        for n in self.plan.nodes:
            if n.kind == "reduce" and n.id in self.plan.live and n.args[0].dtype.kind != "f":
                raise FusedTraceError("fused(device='cuda'): reductions need scalar maps")

    def _make_buffers(self, call):
        bufs = super()._make_buffers(call)
        for n in self.plan.nodes:  # a reduction's argument inside the region, per cell
            if n.kind == "reduce" and n.id in self.plan.live:
                bufs[f"rb{n.id}"] = np.empty((*call.lead, call.nr, call.nc), dtype=n.dtype)
        return bufs

    def _writes_directly(self, dst, arrays):
        return False  # out= gets the results at the end: arguments stay intact meanwhile

    def _launch(self, call, k, args, ext):
        from numba import cuda

        dev = [
            cuda.to_device(np.ascontiguousarray(a)) if isinstance(a, np.ndarray) else a
            for a in args
        ]
        blocks = (max(1, -(-(ext[1] - ext[0]) // BLOCK[0])), max(1, -(-call.nc // BLOCK[1])))
        if call.lead:  # one grid layer per sample
            self.kernels[k][(*blocks, call.lead[0]), BLOCK3](*dev)
        else:
            self.kernels[k][blocks, BLOCK](*dev)
        scratch = self.plan.scratch
        for name, h, d in zip(self.meta[k][0][2:], args[2:], dev[2:], strict=True):
            if isinstance(h, np.ndarray) and (
                name.startswith(("o", "rb"))
                or (name[0] == "a" and name[1:].isdigit() and int(name[1:]) in scratch)
            ):
                h[...] = d.copy_to_host()

    def _reduce(self, call, n):
        pv = np.zeros(call.nr, dtype=n.dtype)
        pn = np.zeros(call.nr, dtype=np.int64)
        op = n.attrs["op"]
        code = {"sum": 0, "count": 0, "max": 1, "min": 2}[op]
        skip = not getattr(self, "finite", False)
        rb = call.env[f"rb{n.id}"]
        _row_partials(rb, call.r0, call.r1, call.jlo, call.jhi, code, pv, pn, skip)
        return _combine(pv, pn, call.r0, call.r1, op)

    def _eager(self, call, n):
        raise FusedTraceError("fused(device='cuda'): operators with no fused form are CPU-only")


class CudaBatchBackend(CudaBackend, BatchBackend):
    """CUDA kernels with a sample axis: a thread per cell and sample (the grid's third axis),
    batched arrays read at ``[smp, r, c]``, per-sample numbers, spans and ``active`` flags
    (:class:`~maplang.compile.batch.BatchBackend`'s indexing, :class:`CudaBackend`'s
    kernels).

    Parameters
    ----------
    batched : set of str
        Names of the (S, rows, cols) arrays.

    Examples
    --------
    >>> b = CudaBatchBackend({"a0"})
    >>> b.read("a0", (0, 1)), b.scalar("s2"), b.span_index
    ('a0[np.uint64(smp), np.uint64(r), np.uint64(c + 1)]', 's2[np.uint64(smp)]', 'smp, r')
    >>> b.thread_head()
    ['r, c, smp = cuda.grid(3)', 'if not active[smp]:', '    return']
    """

    def thread_head(self) -> list[str]:
        """Source lines giving the thread its cell and sample; inactive samples return.

        Returns
        -------
        list of str

        Examples
        --------
        >>> CudaBatchBackend(set()).thread_head()[0]
        'r, c, smp = cuda.grid(3)'
        """
        return ["r, c, smp = cuda.grid(3)", "if not active[smp]:", "    return"]


class CudaBatchExecutable(CudaExecutable, BatchExecutable):
    """Runs a plan for S samples at once as CUDA kernels: the step loop and per-sample
    numbers, regions and results of :class:`~maplang.compile.batch.BatchExecutable`, the
    launches of :class:`CudaExecutable` on a (rows, columns, samples) grid of threads, and
    per-sample reductions summed on the host.

    Parameters
    ----------
    plan : Plan
        The plan.
    module : module
        The generated module of :class:`CudaBatchBackend` source.
    meta : dict
        Stage index -> ``(argument names, margin, array reads)``.
    grid : Grid
        The grid the samples share.
    input_scales : list of ValueScale
        Value scales of the Field arguments.

    Examples
    --------
    ``@fused(device="cuda")`` builds one when called with FieldBatch arguments (a device or
    the simulator is needed):

    >>> import numpy as np
    >>> from maplang import Grid
    >>> from maplang.compile import fused
    >>> from maplang.compile.batch import FieldBatch
    >>> b = FieldBatch.full(1.0, Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), samples=2)
    >>> fused(device="cuda")(lambda a, k: a * k)(b, np.array([2.0, 3.0])).sample(1).values
    ... # doctest: +SKIP
    array([[3., 3.],
           [3., 3.]])
    """

    def run_batch(self, arrays, numbers, S, active, out=None, region=None):
        """:meth:`~maplang.compile.batch.BatchExecutable.run_batch` on the device.

        Parameters
        ----------
        arrays : list of numpy.ndarray
            The Field arguments' arrays: (S, rows, cols) or shared (rows, cols).
        numbers : list
            Numbers (shared) or length-S arrays (per sample).
        S : int
            Number of samples.
        active : array_like of bool or None
            Length S: samples to compute (None: all).
        out : list of FieldBatch, optional
            Batches the field outputs are written into.
        region : tuple, optional
            As :meth:`~maplang.compile.batch.BatchExecutable.run_batch`.

        Returns
        -------
        list
            FieldBatch results, length-S arrays of numbers, or plain values.

        Raises
        ------
        FusedTraceError
            A reduction of a non-scalar map.

        Examples
        --------
        Through ``@fused(device="cuda")`` with FieldBatch arguments (a device or the
        simulator is needed):

        >>> import numpy as np
        >>> from maplang import Grid
        >>> from maplang.compile import FieldBatch, fused
        >>> b = FieldBatch.full(1.0, Grid.from_origin(0.0, 20.0, 10.0, (2, 2)), samples=2)
        >>> fused(device="cuda")(lambda a: a + 1.0)(b).sample(0).values.tolist()
        ... # doctest: +SKIP
        [[2.0, 2.0], [2.0, 2.0]]
        """
        self._check_reductions()
        return BatchExecutable.run_batch(self, arrays, numbers, S, active, out, region)

    def _reduce(self, call, n):
        S = call.lead[0]
        pv = np.zeros((S, call.nr), dtype=n.dtype)
        pn = np.zeros((S, call.nr), dtype=np.int64)
        op = n.attrs["op"]
        code = {"sum": 0, "count": 0, "max": 1, "min": 2}[op]
        skip = not getattr(self, "finite", False)
        rb = call.env[f"rb{n.id}"]
        for s in call.samples:
            _row_partials(
                rb[s], call.r0, call.r1, call.jlo[s], call.jhi[s], code, pv[s], pn[s], skip
            )
        if op in ("sum", "count"):
            pair = _combine_sum_batch(pv.astype(np.float64), pn, call.r0, call.r1, call.active)
        else:
            pair = _combine_extreme_batch(pv, pn, call.r0, call.r1, call.active, op == "max")
        return _Pairs(*pair)
