"""Symbolic values recorded while a ``@fused`` function is traced.

A traced Field is an ordinary :class:`~maplang.field.Field` whose ``_data`` is a :class:`Node`
instead of an array, so every operator runs its usual scale and grid checks and only the last
step (running the kernel) is replaced by recording a node. A traced Python number is a
:class:`SymNumber`; arithmetic on it records a node evaluated in Python at run time, exactly
as the eager code would.

Node kinds (``Node.kind``); field nodes have ``is_field`` True:

==========  ======  ==================================================================
kind        field?  meaning / ``attrs``
==========  ======  ==================================================================
input       yes     argument Field ``attrs['index']``
call        yes     scalar kernel ``attrs['kernel']`` of maplang.ops.local on ``args``
shift       yes     ``args[0]`` read at (row + dr, col + dc); off map: ``fill``
focal       yes     3x3 focal cell function ``attrs['op']`` on ``args[0]``
full        yes     one value everywhere (``args[0]`` scalar or constant)
eager       yes     an operator with no fused form, run as today between kernels
param       no      argument number ``attrs['index']``
const       no      literal ``attrs['value']`` of ``dtype``
runconst    no      number ``attrs['value']`` known at trace time but passed to the kernels
                    at run time (a cell size), so that their source is grid-independent
pyfn        no      ``attrs['fn'](*values of args)``, run in Python between kernels
reduce      no      map reduction ``attrs['op']`` of ``args[0]`` (per-row partials)
==========  ======  ==================================================================

This module imports nothing from maplang, so :mod:`maplang.field` and the operator modules
can import it for their tracing hooks.
"""

from __future__ import annotations

import operator
import sys
import threading

import numpy as np

__all__ = [
    "FusedTraceError",
    "Graph",
    "Node",
    "SymNumber",
    "call_node",
    "eager_node",
    "focal_node",
    "full_node",
    "reduce_node",
    "runconst",
    "shift_node",
    "symcall",
    "tracing_graph",
]


class FusedTraceError(TypeError):
    """An operation inside a ``@fused`` function that has no fused form.

    Parameters
    ----------
    message : str
        What was called, and where.

    Examples
    --------
    >>> raise FusedTraceError("fused: readmap has no fused form")
    Traceback (most recent call last):
    ...
    maplang.compile.node.FusedTraceError: fused: readmap has no fused form
    """


_STATE = threading.local()


def tracing_graph():
    """The graph being traced in this thread, or None.

    Returns
    -------
    Graph or None
        The graph :func:`~maplang.compile.trace.trace` records into; None outside a trace.

    Examples
    --------
    >>> tracing_graph() is None
    True
    """
    return getattr(_STATE, "graph", None)


def _caller_op() -> str:
    """Name of the outermost maplang function on the stack below user code (the operator)."""
    f = sys._getframe(1)
    name = None
    while f is not None:
        mod = f.f_globals.get("__name__", "")
        if mod.startswith("maplang.") and not mod.startswith("maplang.compile"):
            name = f.f_code.co_qualname
        elif name is not None and not mod.startswith("maplang"):
            break  # reached the user's code
        f = f.f_back
    return name or "an operation"


def trace_error(what: str) -> FusedTraceError:
    """The error for ``what`` (an operator name) used on a traced value as an array.

    Parameters
    ----------
    what : str
        The operator's name.

    Returns
    -------
    FusedTraceError
        The error to raise.

    Examples
    --------
    >>> str(trace_error("readmap"))
    'fused: readmap has no fused form (inside a @fused function)'
    """
    return FusedTraceError(f"fused: {what} has no fused form (inside a @fused function)")


class Graph:
    """The nodes of one trace, in creation (= topological) order.

    ``pyfn`` maps ``(fn, argument ids)`` to the node computing that number, so that a number
    computed twice from the same traced numbers is computed once.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> n = Node("input", (), "float64", index=0)  # a Node adds itself to the graph
    >>> tracing_graph().nodes == [n], n.id
    (True, 0)
    >>> _STATE.graph = None
    """

    def __init__(self):
        self.nodes: list[Node] = []
        self.pyfn: dict = {}  # (fn, argument ids) -> node, to compute a number once

    def add(self, node: Node) -> Node:
        """Append ``node``, giving it the next id (every :class:`Node` adds itself).

        Parameters
        ----------
        node : Node
            The node to record.

        Returns
        -------
        Node
            ``node``, its ``id`` set to its position.

        Examples
        --------
        >>> _STATE.graph = Graph()  # what trace() does around the user's function
        >>> n = Node("input", (), "float64", index=0)
        >>> g = Graph()
        >>> g.add(n) is n, n.id, len(g.nodes)
        (True, 0, 1)
        >>> _STATE.graph = None
        """
        node.id = len(self.nodes)
        self.nodes.append(node)
        return node


def _graph() -> Graph:
    g = tracing_graph()
    if g is None:
        raise FusedTraceError(
            "fused: a traced value was used outside its @fused function (do not keep "
            "Fields or numbers from inside the trace)"
        )
    return g


class Node:
    """One operation of a traced graph (see the module docstring for the kinds).

    Creating a node records it in the graph being traced (:func:`tracing_graph`). Anything
    that uses a node as an array (indexing, ``len``, NumPy, comparisons, arithmetic) raises
    a :class:`FusedTraceError` naming the operator that did it.

    Parameters
    ----------
    kind : str
        The node kind (module docstring).
    args : tuple of Node, optional
        The operands.
    dtype : numpy.dtype or str, optional
        The value's dtype.
    is_field : bool, optional
        A map (True) or a number (False).
    **attrs
        Kind-specific attributes (``index``, ``kernel``, ``offset``, ...).

    Raises
    ------
    FusedTraceError
        No graph is being traced (a traced value kept after its ``@fused`` function).

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> x = Node("input", (), "float64", index=0)
    >>> x, x.is_field, x.attrs
    (<traced input #0 float64>, True, {'index': 0})
    >>> x[0]  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.compile.node.FusedTraceError: fused: an operation has no fused form ...
    >>> _STATE.graph = None
    """

    _maplang_node = True
    __array_priority__ = 2000

    def __init__(self, kind: str, args=(), dtype=None, is_field=True, **attrs):
        self.kind = kind
        self.args = tuple(args)
        self.dtype = None if dtype is None else np.dtype(dtype)
        self.is_field = is_field
        self.attrs = attrs
        self.id = -1
        _graph().add(self)

    # -- used by operator hooks ---------------------------------------------------------------
    @property
    def ndim(self) -> int:
        """2 for a field node, 0 for a number (what operator hooks ask of an array).

        Returns
        -------
        int
            The number of dimensions the value has at run time.

        Examples
        --------
        >>> _STATE.graph = Graph()  # what trace() does around the user's function
        >>> Node("input", (), "float64", index=0).ndim, Node("param", (), "int64", False).ndim
        (2, 0)
        >>> _STATE.graph = None
        """
        return 2 if self.is_field else 0

    def copy(self) -> Node:
        """The node itself: nodes are immutable values, so ``Field.copy`` in a trace is free.

        Returns
        -------
        Node
            ``self``.

        Examples
        --------
        >>> _STATE.graph = Graph()  # what trace() does around the user's function
        >>> x = Node("input", (), "float64", index=0)
        >>> x.copy() is x
        True
        >>> _STATE.graph = None
        """
        return self  # nodes are immutable values

    def __repr__(self) -> str:
        return f"<traced {self.kind} #{self.id} {self.dtype}>"

    # -- anything that treats the node as an array is an error naming the operator ------------
    def __array__(self, *args, **kwargs):
        raise trace_error(_caller_op())

    def __array_ufunc__(self, *args, **kwargs):
        raise trace_error(_caller_op())

    def __bool__(self):
        raise trace_error(_caller_op())

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        raise trace_error(_caller_op())

    def __getitem__(self, key):
        raise trace_error(_caller_op())

    def __setitem__(self, key, value):
        raise trace_error(_caller_op())

    def __len__(self):
        raise trace_error(_caller_op())

    def __iter__(self):
        raise trace_error(_caller_op())

    def _cmp(self, other):
        raise trace_error(_caller_op())

    __eq__ = __ne__ = __lt__ = __le__ = __gt__ = __ge__ = _cmp
    __add__ = __sub__ = __mul__ = __truediv__ = __pow__ = __and__ = __or__ = _cmp
    __radd__ = __rsub__ = __rmul__ = __rtruediv__ = __rpow__ = __rand__ = __ror__ = _cmp
    __hash__ = object.__hash__


def is_symbolic(x) -> bool:
    """Whether ``x`` is a traced value (a :class:`Node` or :class:`SymNumber`).

    Parameters
    ----------
    x : object
        Any value.

    Returns
    -------
    bool
        True for a Node or SymNumber.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> is_symbolic(Node("input", (), "float64", index=0)), is_symbolic(1.0)
    (True, False)
    >>> _STATE.graph = None
    """
    return isinstance(x, Node | SymNumber)


def const(value, dtype=None) -> Node:
    """A literal scalar node (dtype from the value unless given).

    Parameters
    ----------
    value : number
        The literal.
    dtype : numpy.dtype, optional
        Its dtype; default uint8 for booleans, the NumPy scalar's own, float64 for floats,
        int64 otherwise.

    Returns
    -------
    Node
        A ``const`` number node.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> const(2.0).dtype, const(True).dtype, const(3).attrs
    (dtype('float64'), dtype('uint8'), {'value': 3})
    >>> _STATE.graph = None
    """
    if dtype is None:
        if isinstance(value, bool | np.bool_):
            dtype = np.uint8
        elif isinstance(value, np.generic):
            dtype = value.dtype
        elif isinstance(value, float):
            dtype = np.float64
        else:
            dtype = np.int64
    return Node("const", (), dtype, is_field=False, value=value)


def runconst(value) -> Node:
    """A float known at trace time that the kernels take as an argument (e.g. ``8 h`` of
    slope): kernels of two grids that differ only in cell size have the same source.

    Parameters
    ----------
    value : float
        The number.

    Returns
    -------
    Node
        A ``runconst`` number node (float64).

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> n = runconst(80.0)
    >>> n.kind, n.attrs["value"], n.is_field
    ('runconst', 80.0, False)
    >>> _STATE.graph = None
    """
    return Node("runconst", (), np.float64, is_field=False, value=float(value))


def as_node(x) -> Node:
    """A Node for a traced value, a NumPy scalar or a Python number (constant).

    Parameters
    ----------
    x : Node, SymNumber, number or 0-d numpy.ndarray
        The value.

    Returns
    -------
    Node
        ``x`` itself, a SymNumber's node, or a ``const`` node.

    Raises
    ------
    FusedTraceError
        ``x`` is an array (a Field captured from outside the ``@fused`` function).

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> as_node(1.5).kind, as_node(SymNumber(const(2))).attrs
    ('const', {'value': 2})
    >>> _STATE.graph = None
    """
    if isinstance(x, Node):
        return x
    if isinstance(x, SymNumber):
        return x.node
    if isinstance(x, np.ndarray):
        if x.ndim == 0:
            return const(x[()])
        raise FusedTraceError(
            f"fused: {_caller_op()} got a Field that is not an argument of the @fused function "
            "(captured from outside it); pass it as an argument, or make a constant map with "
            "spatial(value, like=<argument Field>)"
        )
    return const(x)


def _pytype_of(values) -> type | None:
    types = [v.pytype if isinstance(v, SymNumber) else type(v) for v in values]
    if any(t is None for t in types):
        return None
    if any(issubclass(t, float | np.floating) for t in types):
        return float
    return int


def symcall(fn, *args, pytype=None, dtype=None) -> SymNumber:
    """A traced number ``fn(*args)`` evaluated in Python at run time (args may be traced).

    The same ``fn`` of the same traced numbers gives the same node (computed once).

    Parameters
    ----------
    fn : callable
        The Python function, called with the arguments' values at run time.
    *args
        Traced numbers, Nodes or plain numbers.
    pytype : type, optional
        ``float`` or ``int``: the result's Python type (default by Python's rules from the
        arguments; None when unknown).
    dtype : numpy.dtype, optional
        The result's dtype, where a kernel reads it.

    Returns
    -------
    SymNumber
        The traced result (a ``pyfn`` node).

    Examples
    --------
    >>> import operator
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> s = SymNumber(Node("param", (), "float64", False, index=0), float)
    >>> t = symcall(operator.add, s, s)
    >>> t.node.kind, t.pytype, symcall(operator.add, s, s).node is t.node
    ('pyfn', <class 'float'>, True)
    >>> _STATE.graph = None
    """
    nodes = tuple(as_node(a) for a in args)
    if pytype is None:
        pytype = _pytype_of([a for a in args if isinstance(a, SymNumber | int | float)])
    key = None
    if all(isinstance(a, SymNumber) for a in args):  # the same number computed once
        key = (fn, tuple(n.id for n in nodes))
        known = _graph().pyfn.get(key)
        if known is not None:
            return SymNumber(known, pytype)
    node = Node("pyfn", nodes, dtype, is_field=False, fn=fn)
    if key is not None:
        _graph().pyfn[key] = node
    return SymNumber(node, pytype)


class SymNumber:
    """A traced Python number: an argument, a map reduction, or arithmetic on those.

    Arithmetic gives another traced number; anything that needs its value now (``if``,
    ``float()``, ``math.*``) is a trace-time error, since the value exists only at run time.

    Parameters
    ----------
    node : Node
        The number's node (``param``, ``reduce``, ``pyfn`` or ``const``).
    pytype : type, optional
        ``float`` or ``int`` (Python's rules for the result of arithmetic), None if unknown.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> s = SymNumber(Node("param", (), "float64", False, index=0), float)
    >>> (s + 1.0).node.kind, (s / 2).is_float
    ('pyfn', True)
    >>> if s > 0:  # doctest: +ELLIPSIS
    ...     pass
    Traceback (most recent call last):
    ...
    maplang.compile.node.FusedTraceError: fused: Python control flow or conversion ...
    >>> _STATE.graph = None
    """

    _maplang_symbolic_number = True
    __array_priority__ = 500  # below Field, so Field's reflected operators win

    def __init__(self, node: Node, pytype=None):
        self.node = node
        self.pytype = pytype  # float or int (Python rules), None if unknown

    @property
    def is_float(self) -> bool:
        """Whether the number is a Python float (``pytype is float``).

        Returns
        -------
        bool
            True for a float, False for an int or an unknown type.

        Examples
        --------
        >>> _STATE.graph = Graph()  # what trace() does around the user's function
        >>> SymNumber(Node("param", (), "float64", False, index=0), float).is_float
        True
        >>> _STATE.graph = None
        """
        return self.pytype is float

    def _bin(fn, reflected=False):
        def method(self, other):
            if isinstance(other, SymNumber) or _plain_number(other):
                pair = (other, self) if reflected else (self, other)
                pytype = float if fn is operator.truediv else None
                return symcall(fn, *pair, pytype=pytype)
            return NotImplemented

        return method

    __add__ = _bin(operator.add)
    __radd__ = _bin(operator.add, True)
    __sub__ = _bin(operator.sub)
    __rsub__ = _bin(operator.sub, True)
    __mul__ = _bin(operator.mul)
    __rmul__ = _bin(operator.mul, True)
    __truediv__ = _bin(operator.truediv)
    __rtruediv__ = _bin(operator.truediv, True)
    __floordiv__ = _bin(operator.floordiv)
    __rfloordiv__ = _bin(operator.floordiv, True)
    __mod__ = _bin(operator.mod)
    __rmod__ = _bin(operator.mod, True)
    __pow__ = _bin(operator.pow)
    __rpow__ = _bin(operator.pow, True)
    __lt__ = _bin(operator.lt)
    __le__ = _bin(operator.le)
    __gt__ = _bin(operator.gt)
    __ge__ = _bin(operator.ge)
    __eq__ = _bin(operator.eq)
    __ne__ = _bin(operator.ne)
    del _bin
    __hash__ = object.__hash__

    def __neg__(self):
        return symcall(operator.neg, self)

    def __pos__(self):
        return self

    def __abs__(self):
        return symcall(abs, self)

    def _needs_value(self, *args):
        raise FusedTraceError(
            "fused: Python control flow or conversion (if/while/and/or/not, bool(), float(), "
            "int(), math.*) on a traced number; its value exists only when the kernel runs. "
            "Use ifthenelse for cellwise choices, or compute it outside the @fused function"
        )

    __bool__ = __float__ = __int__ = __index__ = __complex__ = _needs_value

    def __array__(self, *args, **kwargs):
        self._needs_value()

    def __repr__(self) -> str:
        return f"<traced number #{self.node.id}>"


def _plain_number(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating | bool | np.bool_)


def _parse_sig(sig: str):
    out, ins = sig.split("(", 1)
    return np.dtype(out.strip()), [np.dtype(t.strip()) for t in ins.rstrip(")").split(",")]


def call_node(ufunc, args) -> Node:
    """Record the scalar kernel ``ufunc`` (a ``_LazyUfunc`` of maplang.ops.local) on ``args``.

    The loop is chosen as NumPy chooses a ufunc loop: the first signature every argument
    casts to safely; arguments of another dtype are cast to it in the generated code.

    Parameters
    ----------
    ufunc : _LazyUfunc
        The operator's kernel (its ``__name__`` is the kernel inlined, ``_sigs`` its loops).
    args : list
        Nodes, traced numbers or plain numbers.

    Returns
    -------
    Node
        A ``call`` node when an argument is a map; with numbers only, a ``pyfn`` number node
        (the eager ufunc at run time).

    Raises
    ------
    FusedTraceError
        No loop takes the arguments' dtypes.

    Examples
    --------
    >>> from maplang.ops import local
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> x = Node("input", (), "float64", index=0)
    >>> n = call_node(local._k_add, [x, 1.0])
    >>> n.kind, n.attrs["kernel"], n.dtype
    ('call', '_k_add', dtype('float64'))
    >>> _STATE.graph = None
    """
    nodes = [as_node(a) for a in args]
    for sig in ufunc._sigs:
        out, ins = _parse_sig(sig)
        if len(ins) == len(nodes) and all(
            np.can_cast(n.dtype, t, "safe") for n, t in zip(nodes, ins, strict=True)
        ):
            break
    else:
        got = ", ".join(str(n.dtype) for n in nodes)
        raise FusedTraceError(f"fused: no loop of {ufunc.__name__} takes ({got})")
    is_field = any(n.is_field for n in nodes)
    if not is_field:  # numbers only: evaluate with the eager ufunc at run time
        return Node("pyfn", nodes, out, is_field=False, fn=ufunc)
    return Node("call", nodes, out, kernel=ufunc.__name__, in_dtypes=tuple(ins))


def full_node(value, dtype) -> Node:
    """A map of one value (``Field.full`` / ``spatial`` inside a trace).

    Parameters
    ----------
    value : Node, SymNumber or number
        The value (a traced number is evaluated at run time).
    dtype : numpy.dtype
        The map's dtype.

    Returns
    -------
    Node
        A ``full`` field node.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> n = full_node(2.0, "float64")
    >>> n.kind, n.args[0].kind, n.args[0].attrs["value"]
    ('full', 'const', 2.0)
    >>> _STATE.graph = None
    """
    return Node("full", (as_node(value),), dtype)


def shift_node(arg: Node, dr: int, dc: int, fill, mv_to_fill: bool) -> Node:
    """``arg`` read at (row + dr, col + dc); ``fill`` off the map (and for MV if mv_to_fill).

    Parameters
    ----------
    arg : Node
        The field node read.
    dr, dc : int
        Row and column offset of the cell read.
    fill : float or int
        Value off the map (maplang's ``shift``: MV; ``shift0``: 0).
    mv_to_fill : bool
        Missing values read become ``fill`` too.

    Returns
    -------
    Node
        A ``shift`` field node of ``arg``'s dtype.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> x = Node("input", (), "float64", index=0)
    >>> shift_node(x, -1, 0, 0.0, True).attrs
    {'offset': (-1, 0), 'fill': 0.0, 'mv_to_fill': True}
    >>> _STATE.graph = None
    """
    return Node(
        "shift",
        (arg,),
        arg.dtype,
        offset=(int(dr), int(dc)),
        fill=fill,
        mv_to_fill=bool(mv_to_fill),
    )


def focal_node(op: str, arg: Node, consts=(), dtype=np.float64) -> Node:
    """A 3x3 focal operator ``op`` of :mod:`maplang.compile.cells` at each cell.

    Parameters
    ----------
    op : str
        The cell function's name without ``cell_`` (``"slope"``, ``"grad"``, ``"wsum"``, ...).
    arg : Node
        The field node it reads (materialised into an array by the planner).
    consts : tuple, optional
        Its extra arguments: literals (stored as floats) or :func:`runconst` nodes.
    dtype : numpy.dtype, optional
        The result's dtype (default float64).

    Returns
    -------
    Node
        A ``focal`` field node.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> z = Node("input", (), "float64", index=0)
    >>> n = focal_node("grad", z, (runconst(10.0), 0, 1))
    >>> n.kind, n.attrs["op"], n.attrs["consts"][1:]
    ('focal', 'grad', (0.0, 1.0))
    >>> _STATE.graph = None
    """
    consts = tuple(c if isinstance(c, Node) else float(c) for c in consts)
    return Node("focal", (arg,), dtype, op=op, consts=consts)


def reduce_node(op: str, arg: Node) -> Node:
    """Map reduction ``op`` of ``arg``, accumulated as per-row partials.

    Parameters
    ----------
    op : {"sum", "max", "min", "count"}
        The reduction.
    arg : Node
        The field node reduced.

    Returns
    -------
    Node
        A ``reduce`` number node; its run-time value is ``(result, count of non-MV cells)``.

    Examples
    --------
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> x = Node("input", (), "float64", index=0)
    >>> r = reduce_node("sum", x)
    >>> r.kind, r.is_field, r.attrs["op"]
    ('reduce', False, 'sum')
    >>> _STATE.graph = None
    """
    return Node("reduce", (arg,), arg.dtype, is_field=False, op=op)


def eager_node(fn, args, dtype) -> Node:
    """An operator with no fused form: ``fn(*args)`` (a Field) run as today between kernels.

    Parameters
    ----------
    fn : callable
        The eager operator; it returns a Field.
    args : tuple
        The operator's arguments; traced Fields and numbers among them are its dependencies,
        computed first (over the whole map).
    dtype : numpy.dtype
        The result's dtype.

    Returns
    -------
    Node
        An ``eager`` field node.

    Examples
    --------
    >>> from maplang import Field, Grid, ValueScale
    >>> _STATE.graph = Graph()  # what trace() does around the user's function
    >>> g = Grid.from_origin(0.0, 3.0, 1.0, (3, 3))
    >>> x = Field(Node("input", (), "float64", index=0), g, ValueScale.SCALAR)
    >>> n = eager_node(lambda f, k: f, (x, 2), "float64")
    >>> n.kind, [d.kind for d in n.args], n.attrs["call_args"][1]
    ('eager', ['input'], 2)
    >>> _STATE.graph = None
    """
    deps = []
    for a in args:
        if isinstance(getattr(a, "_data", None), Node):
            deps.append(a._data)
        elif isinstance(a, SymNumber):
            deps.append(a.node)
    return Node("eager", deps, dtype, fn=fn, call_args=tuple(args))
