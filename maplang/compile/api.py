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
import importlib
import inspect
import os
import sys

import numpy as np

from ..field import Field
from ..ops.local import _is_number
from .batch import BatchBackend, BatchExecutable, FieldBatch, batched_names
from .cache import load
from .codegen import Backend, generate
from .finite import check_inputs
from .gencache import generated, graph_key
from .node import SymNumber
from .plan import FULL, build_plan
from .runtime import Executable
from .trace import trace

__all__ = ["FusedFunction", "current_device", "fused", "set_device"]

DEVICES = ("cpu", "cuda")
#: the device of ``@fused`` functions that do not name one (``MAPLANG_DEVICE``, else cpu)
_device = os.environ.get("MAPLANG_DEVICE", "cpu")


def set_device(device: str) -> None:
    """Run every ``@fused`` function that names no device on ``device`` from now on (what
    ``python -m maplang --device`` sets; also ``MAPLANG_DEVICE`` for worker processes).

    Parameters
    ----------
    device : {"cpu", "cuda"}

    Raises
    ------
    ValueError
        Another device name.

    Examples
    --------
    >>> set_device("cpu"); current_device()
    'cpu'
    >>> set_device("tpu")
    Traceback (most recent call last):
    ...
    ValueError: fused: device must be 'cpu' or 'cuda', got 'tpu'
    """
    global _device
    if device not in DEVICES:
        raise ValueError(f"fused: device must be 'cpu' or 'cuda', got {device!r}")
    _device = device


def current_device() -> str:
    """The device of ``@fused`` functions that name none (:func:`set_device`).

    Returns
    -------
    str
        ``"cpu"`` or ``"cuda"``.

    Examples
    --------
    >>> current_device() in ("cpu", "cuda")
    True
    """
    return _device


def _generated(graph, outputs, plan, backend):
    """Source and metadata of ``plan`` for ``backend``, remembered on disk by the traced graph
    (:mod:`.gencache`): a later process with the same graph skips code generation."""
    key = graph_key(graph.nodes, outputs, backend, (plan.n_inputs, plan.n_params))
    return generated(key, lambda: generate(plan, backend))


class FusedFunction:
    """A ``@fused`` function: call it like the original (plus ``out=`` and ``region=``).

    Made by :func:`fused`; traces ``fn`` once per signature (value scale and grid of each
    Field argument, Python type of each number) and keeps the compiled kernels.

    Parameters
    ----------
    fn : callable
        Function of maplang operators on Fields and numbers, returning a Field, a number or a
        tuple of them.
    device : {"cpu", "cuda"} or None, optional
        Where the kernels run; None (default): the current device (:func:`set_device`,
        ``"cpu"`` unless set), looked up at each call.
    finite : bool, optional
        The finite mode (default False): the function promises that its Field arguments
        and numbers hold no MV (and no infinity), and its kernels do plain IEEE-754
        arithmetic with no MV test (``x / 0`` is ±inf or NaN, a comparison with NaN is
        false, booleans are 0/1). Each call checks the promise where the kernels read
        (:mod:`.finite`) and raises :class:`~maplang.compile.finite.MissingValueError`.
    check : bool, optional
        Finite mode only: check the inputs on every call (default True). False leaves the
        promise to the caller (a time loop whose state is the function's own output, where
        the scan of every input would cost more than a few percent of the call).

    Returns
    -------
    FusedFunction
        Callable with ``fn``'s signature plus ``out=``, ``region=`` and ``active=``.

    Attributes
    ----------
    n_traces : int
        Signatures traced so far.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> def scale_by(a, k):
    ...     return a * k
    >>> f = FusedFunction(scale_by)
    >>> f.__name__, f.n_traces
    ('scale_by', 0)
    """

    def __init__(self, fn, device: str | None = None, finite: bool = False, check: bool = True):
        if device is not None and device not in DEVICES:
            raise ValueError(f"fused: device must be 'cpu' or 'cuda', got {device!r}")
        self.fn = fn
        self._device = device
        self.finite = bool(finite)
        self.check = self.finite and bool(check)
        self._sig = inspect.signature(fn)
        plain = inspect.Parameter.POSITIONAL_OR_KEYWORD
        params = list(self._sig.parameters.values())
        self._simple = [p.name for p in params] if all(p.kind is plain for p in params) else []
        self._exes: dict = {}
        self._last = None
        self._last_args = None  # what the last positional call passed (_fast_args)
        self._checked_out = None  # the executable and out= objects last checked
        self.n_traces = 0
        functools.update_wrapper(self, fn)

    @property
    def device(self) -> str:
        """Where the kernels run now: the declared device, else :func:`current_device`.

        Returns
        -------
        str
            ``"cpu"`` or ``"cuda"``.

        Examples
        --------
        >>> FusedFunction(lambda a: a).device, FusedFunction(lambda a: a, "cuda").device
        ('cpu', 'cuda')
        """
        return self._device or _device

    def __call__(self, *args, out=None, region=None, active=None, **kwargs):
        """Run the compiled kernels (tracing and compiling first for a new signature).

        With :class:`~maplang.compile.batch.FieldBatch` arguments (and 1-D arrays as
        per-sample numbers) every sample runs in the same kernels; see
        :mod:`maplang.compile.batch`.

        Parameters
        ----------
        *args, **kwargs
            The arguments of the decorated function: Fields (or FieldBatches), numbers (or
            1-D per-sample arrays with FieldBatch arguments). At least one must be a Field.
        out : Field or tuple of Field, optional
            Where to write the Field results, one entry per result (``None`` for a number
            result); any may be an argument (in place). Each must have the result's grid and
            value scale.
        region : tuple of int, optional
            ``(r0, r1, c0, c1)`` box, or ``(r0, r1, jlo, jhi)`` with per-row column-span
            arrays: only those cells are computed (see :mod:`maplang.compile.runtime`).
        active : array_like of bool, optional
            One flag per sample (FieldBatch calls only): samples whose flag is false are
            skipped and their outputs left untouched.

        Returns
        -------
        Field, FieldBatch, number or tuple
            What the decorated function returns (Field results as FieldBatch and number
            results as length-S arrays in a batch call); with ``out=``, the ``out`` Fields.

        Raises
        ------
        TypeError
            An argument is neither a Field nor a number, or no argument is a Field.
        ValueError
            ``out=`` does not match the results, or batch arguments disagree on S.
        MissingValueError
            Finite mode only: an argument holds MV or an infinity where the kernels read.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> from maplang.compile.api import fused
        >>> @fused
        ... def scale_by(a, k):
        ...     return a * k
        >>> a = Field.from_numpy(np.array([[1.0, 2.0], [np.nan, 4.0]]),
        ...                      like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
        >>> scale_by(a, 2.0).values.tolist()
        [[2.0, 4.0], [nan, 8.0]]
        >>> _ = scale_by(a, 3.0, out=a)  # in place; k is a runtime number: no retrace
        >>> a.values.tolist(), scale_by.n_traces
        ([[3.0, 6.0], [nan, 12.0]], 1)
        """
        fast = self._fast_args(args) if not kwargs else None
        if fast is not None:  # the objects of the last call again: checked then
            exe, names, fields, numbers, grid, samples = fast
            return self._run(exe, names, fields, numbers, grid, samples, out, region, active)
        if not kwargs and len(args) == len(self._simple):  # positional call: no bind()
            items = zip(self._simple, args, strict=True)
        else:
            try:
                bound = self._sig.bind(*args, **kwargs)
            except TypeError as exc:
                raise TypeError(f"{self.__name__}: {exc}") from None
            bound.apply_defaults()
            items = bound.arguments.items()
        fields, numbers, names, key = [], [], {}, []
        grid = None
        samples = None
        for name, v in items:
            if isinstance(v, FieldBatch | np.ndarray):
                n = v.samples if isinstance(v, FieldBatch) else len(v)
                if isinstance(v, np.ndarray) and v.ndim != 1:
                    raise TypeError(
                        f"{self.__name__}: argument {name}: per-sample numbers must be a 1-D array"
                    )
                if samples is not None and n != samples:
                    raise ValueError(
                        f"{self.__name__}: argument {name} has {n} samples, others {samples}"
                    )
                samples = n
            if isinstance(v, Field | FieldBatch):
                if isinstance(v._data, SymNumber) or not hasattr(v._data, "shape"):
                    raise TypeError(f"{self.__name__}: argument {name} is a traced Field")
                if grid is None:
                    grid = v.grid
                elif v.grid is not grid:  # (the message is formatted only for another grid)
                    grid.check_same(v.grid, f"{self.__name__} arguments {name} and others")
                names[name] = ("F", len(fields))
                fields.append(v)
                key.append((name, "F", v.scale, v.grid, isinstance(v, FieldBatch)))
            elif isinstance(v, np.ndarray):
                names[name] = ("N", len(numbers))
                numbers.append(v)
                key.append((name, "A", v.dtype))
            elif type(v) in (float, int) or (_is_number(v) and not isinstance(v, SymNumber)):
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
        key = (self.device, *key)
        exe = self._exes.get(key)
        if exe is None:
            exe = self._exes[key] = self._build(fields, numbers, names, grid, samples)
        self._last = exe
        if not kwargs and len(args) == len(self._simple):
            self._remember_args(args, exe, names, fields, grid, samples)
        return self._run(exe, names, fields, numbers, grid, samples, out, region, active)

    def _fast_args(self, args):
        """``(exe, names, fields, numbers, grid, samples)`` when ``args`` are the last
        positional call's Fields (the same objects, holding the same arrays) and numbers of
        the same types, else None: a time loop calls with the same state every step, and
        the argument checks and the signature key then hold as they did."""
        last = self._last_args
        if last is None or len(args) != len(last[0]) or last[6] != self.device:
            return None
        kinds, exe, names, fields, grid, samples, _ = last
        numbers = []
        for v, k in zip(args, kinds, strict=True):
            if type(k) is tuple:  # (Field, its array)
                if v is not k[0] or v._data is not k[1]:
                    return None
            elif type(v) is not k:
                return None
            else:
                numbers.append(v)
        return exe, names, fields, numbers, grid, samples

    def _remember_args(self, args, exe, names, fields, grid, samples):
        kinds = []
        for v in args:
            if isinstance(v, Field | FieldBatch):
                kinds.append((v, v._data))
            elif type(v) in (float, int):
                kinds.append(type(v))
            else:  # per-sample arrays and numpy numbers: the full path every call
                self._last_args = None
                return
        self._last_args = (kinds, exe, names, fields, grid, samples, self.device)

    def _run(self, exe, names, fields, numbers, grid, samples, out, region, active):
        single = exe.single
        if self.check:
            check_inputs(self.__name__, names, fields, numbers, region, exe.reach, grid.shape)
        if out is not None:
            out = (out,) if isinstance(out, Field | FieldBatch) else tuple(out)
            seen = self._checked_out  # (exe, out, arrays) of the last check: the same again?
            arrays = tuple(None if t is None else t._data for t in out)
            if not (
                seen is not None
                and seen[0] is exe
                and len(seen[1]) == len(out)
                and all(a is b for a, b in zip(seen[1], out, strict=True))
                and all(a is b for a, b in zip(seen[2], arrays, strict=True))
            ):
                self._check_out(exe, out, grid, samples)
                self._checked_out = (exe, out, arrays)
        if samples is None:
            if active is not None:
                raise ValueError(f"{self.__name__}: active= needs FieldBatch arguments")
            results = exe.run([f._data for f in fields], numbers, out, region)
        else:
            numbers = [
                np.asarray(v, dtype=np.float64)
                if isinstance(v, np.ndarray) and v.dtype.kind != "f" and v.dtype.kind != "i"
                else v
                for v in numbers
            ]
            results = exe.run_batch(
                [f._data for f in fields], numbers, samples, active, out, region
            )
        return results[0] if single else tuple(results)

    def _check_out(self, exe, out, grid, samples=None):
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
            want = Field if samples is None else FieldBatch
            if not isinstance(t, want):
                raise TypeError(f"{self.__name__}: out[{j}] must be a {want.__name__}")
            if samples is not None and t.samples != samples:
                raise ValueError(
                    f"{self.__name__}: out[{j}] has {t.samples} samples, not {samples}"
                )
            if t.grid is not grid:
                grid.check_same(t.grid, f"{self.__name__} out[{j}] and the arguments")
            if t.scale is not o.scale or t.dtype != o.node.dtype:
                raise ValueError(
                    f"{self.__name__}: out[{j}] has value scale {t.scale}; result {j} is {o.scale}"
                )
            if any(t._data is s for s in seen):
                raise ValueError(f"{self.__name__}: out[{j}] is also another entry of out=")
            seen.append(t._data)

    def _build(self, fields, numbers, names, grid, samples=None):
        graph, outputs, single = trace(self.fn, fields, numbers, names)
        self.n_traces += 1
        plan = build_plan(graph, outputs, len(fields), len(numbers))
        if self.device == "cuda" and samples is None:
            from .cuda import CudaBackend, CudaExecutable

            source, meta = _generated(graph, outputs, plan, self._backend(CudaBackend()))
            module, path = load(source)
            exe = CudaExecutable(plan, module, meta, grid, [f.scale for f in fields])
        elif self.device == "cuda":
            from .cuda import CudaBatchBackend, CudaBatchExecutable

            batched = {i for i, f in enumerate(fields) if isinstance(f, FieldBatch)}
            backend = self._backend(CudaBatchBackend(batched_names(plan, batched)))
            source, meta = _generated(graph, outputs, plan, backend)
            module, path = load(source)
            exe = CudaBatchExecutable(plan, module, meta, grid, [f.scale for f in fields])
        elif samples is None:
            source, meta = _generated(graph, outputs, plan, self._backend(Backend()))
            module, path = load(source)
            exe = Executable(plan, module, meta, grid, [f.scale for f in fields])
        else:
            batched = {i for i, f in enumerate(fields) if isinstance(f, FieldBatch)}
            backend = self._backend(BatchBackend(batched_names(plan, batched)))
            source, meta = _generated(graph, outputs, plan, backend)
            module, path = load(source)
            exe = BatchExecutable(plan, module, meta, grid, [f.scale for f in fields])
        exe.single = single
        exe.finite = self.finite
        exe.source_path = path
        # how far beyond the region the kernels read (the finite mode's input check)
        exe.reach = max(
            [0]
            + [
                min(max(margin), FULL) + max([0] + [max(abs(o[0]), abs(o[1])) for _, o in reads])
                for _, margin, reads in meta.values()
            ]
        )
        if os.environ.get("MAPLANG_FUSED_DEBUG"):
            print(f"fused {self.__name__}: generated {path}", file=sys.stderr)
        return exe

    def _backend(self, backend):
        if self.finite:  # an instance attribute: part of the generated-source key
            backend.finite = True
        return backend

    def __reduce__(self):
        # pickled by name (process pools): the worker imports the module and gets its own
        # FusedFunction, with its own traces and (disk-cached) kernels
        return _by_name, (self.__module__, self.__qualname__)

    @property
    def source(self) -> str:
        """Generated source of the most recently called signature.

        Returns
        -------
        str
            Python/Numba source of the kernels and driver.

        Raises
        ------
        RuntimeError
            The function has not been called yet.

        Examples
        --------
        >>> from maplang.compile.api import fused
        >>> @fused
        ... def twice(a):
        ...     return a + a
        >>> twice.source
        Traceback (most recent call last):
        ...
        RuntimeError: twice has not been called yet (nothing traced)
        """
        if self._last is None:
            raise RuntimeError(f"{self.__name__} has not been called yet (nothing traced)")
        return self._last.source_path.read_text()

    @property
    def source_path(self):
        """File of the generated source of the most recently called signature.

        Returns
        -------
        pathlib.Path or None
            ``None`` before the first call.

        Examples
        --------
        >>> from maplang.compile.api import fused
        >>> @fused
        ... def twice(a):
        ...     return a + a
        >>> twice.source_path is None
        True
        """
        return None if self._last is None else self._last.source_path

    @property
    def n_compiles(self) -> int:
        """Kernel compilations (or Numba disk-cache loads) over all signatures.

        Returns
        -------
        int
            Compiled kernel signatures summed over the traces; unchanged by calls that reuse
            a trace (what tests of "no recompilation" check).

        Examples
        --------
        >>> from maplang.compile.api import fused
        >>> @fused
        ... def twice(a):
        ...     return a + a
        >>> twice.n_compiles
        0
        """
        # traces of two grids share the kernels of one generated module: count each once
        kernels = {id(k): k for e in self._exes.values() for k in e.kernels.values()}
        return sum(
            len(getattr(k, "signatures", getattr(k, "overloads", ()))) for k in kernels.values()
        )


def _by_name(module: str, qualname: str):
    obj = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def fused(fn=None, *, device: str | None = None, finite: bool = False, check: bool = True):
    """Decorator: compile ``fn`` (maplang operators on Fields and numbers) into fused kernels.

    ``@fused``, ``@fused(device="cuda")`` (numba.cuda, see :mod:`maplang.compile.cuda`) or
    ``@fused(finite=True)`` (the finite mode: no MV tests in the kernels; docs/fused.md).
    Tracing and compilation happen on the first call of each signature; later calls run the
    kernels. See :mod:`maplang.compile.api` and docs/fused.md.

    Parameters
    ----------
    fn : callable, optional
        The function to compile; omitted when the decorator is called with options
        (``@fused(device=...)``).
    device : {"cpu", "cuda"} or None, optional
        Where the kernels run; None (default): the current device at each call
        (:func:`set_device`, ``"cpu"`` unless set).
    finite : bool, optional
        The finite mode (see :class:`FusedFunction`; default False).
    check : bool, optional
        Finite mode: check the inputs on every call (default True; see
        :class:`FusedFunction`).

    Returns
    -------
    FusedFunction or callable
        The compiled function, or (without ``fn``) a decorator that makes one.

    Raises
    ------
    ValueError
        ``device`` is neither ``"cpu"`` nor ``"cuda"``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> @fused
    ... def wet(h, threshold):
    ...     return h > threshold
    >>> h = Field.from_numpy(np.array([[0.0, 0.5], [np.nan, 2.0]]),
    ...                      like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
    >>> w = wet(h, 0.1)
    >>> w.scale.name, w.values.tolist()  # 255: the boolean missing value
    ('BOOLEAN', [[0, 1], [255, 1]])
    """
    if fn is None:
        return lambda f: FusedFunction(f, device, finite, check)
    return FusedFunction(fn, device, finite, check)
