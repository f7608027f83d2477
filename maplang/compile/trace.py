"""Tracing: run a ``@fused`` function once on symbolic Fields and numbers, record its graph.

Arguments that are Fields become Fields whose ``_data`` is an ``input`` node (same grid and
value scale), numbers become :class:`~maplang.compile.node.SymNumber` ``param`` nodes. The
operators' own checks run as usual, so scale and grid errors at trace time are the eager
errors. Any other failure inside an operator (one with no fused form touching ``_data`` as an
array) becomes a :class:`FusedTraceError` naming that operator.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..field import Field, ValueScale, ValueScaleError
from ..grid import GridMismatchError
from . import node as nd
from .node import FusedTraceError, Graph, Node, SymNumber
from .plan import Output

__all__ = ["trace"]

_PASS = (FusedTraceError, ValueScaleError, GridMismatchError, InputError)


def _operator_in_traceback(tb) -> str | None:
    """The first maplang function (outside maplang.compile) the user's code called."""
    seen_user = False
    while tb is not None:
        mod = tb.tb_frame.f_globals.get("__name__", "")
        in_maplang = mod.startswith("maplang.") and not mod.startswith("maplang.compile")
        if seen_user and in_maplang:
            return tb.tb_frame.f_code.co_qualname
        if not mod.startswith("maplang"):
            seen_user = True
        tb = tb.tb_next
    return None


def _raised_in_maplang(tb) -> bool:
    while tb.tb_next is not None:
        tb = tb.tb_next
    mod = tb.tb_frame.f_globals.get("__name__", "")
    return mod.startswith("maplang.") and not mod.startswith("maplang.compile")


def trace(fn, fields: list, numbers: list, names: dict):
    """Run ``fn`` once on symbolic arguments and return the graph of what it computed.

    Parameters
    ----------
    fn : callable
        The ``@fused`` function, called with keyword arguments only.
    fields : list of Field
        The Field arguments (their grid, value scale and dtype are kept).
    numbers : list
        The number arguments (floats become float ``param`` nodes, others int64).
    names : dict
        Argument name -> ``("F", i)`` (``fields[i]``) or ``("N", i)`` (``numbers[i]``).

    Returns
    -------
    graph : Graph
        Every node recorded, in creation (topological) order.
    outputs : list of Output
        One per returned item: a Field, a traced number or a plain value.
    single : bool
        ``fn`` returned one value rather than a tuple or list.

    Raises
    ------
    FusedTraceError
        An operator with no fused form was called, or ``fn`` returned something other than
        Fields and numbers (or a Field not computed from its arguments).

    Examples
    --------
    >>> from maplang import Field, Grid
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> graph, outputs, single = trace(lambda a, b: a * b + 1.0, [x], [2.0],
    ...                                {"a": ("F", 0), "b": ("N", 0)})
    >>> [n.kind for n in graph.nodes], [o.kind for o in outputs], single
    (['input', 'param', 'pyfn', 'call', 'const', 'call'], ['field'], True)
    """
    graph = Graph()
    prev = nd.tracing_graph()
    nd._STATE.graph = graph
    try:
        sym_fields = [
            Field(Node("input", (), f.dtype, index=i, **_boolean(f)), f.grid, f.scale)
            for i, f in enumerate(fields)
        ]
        sym_numbers = []
        for j, v in enumerate(numbers):
            is_float = isinstance(v, float | np.floating) or (
                isinstance(v, np.ndarray) and v.dtype.kind == "f"
            )
            pytype = float if is_float else int
            dtype = np.float64 if pytype is float else np.int64
            sym_numbers.append(SymNumber(Node("param", (), dtype, False, index=j), pytype))
        kwargs = {
            name: (sym_fields[i] if kind == "F" else sym_numbers[i])
            for name, (kind, i) in names.items()
        }
        try:
            result = fn(**kwargs)
        except _PASS:
            raise
        except Exception as exc:
            tb = exc.__traceback__
            if _raised_in_maplang(tb) and isinstance(exc, TypeError | ValueError):
                raise  # an operator's own argument check: same error as eager
            op = _operator_in_traceback(tb) or type(exc).__name__
            raise FusedTraceError(
                f"fused: {op} has no fused form (inside @fused {fn.__name__}: "
                f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
            ) from exc
    finally:
        nd._STATE.graph = prev
    single = not isinstance(result, tuple | list)
    items = [result] if single else list(result)
    outputs = []
    for k, item in enumerate(items):
        if isinstance(item, Field):
            if not isinstance(item._data, Node):
                raise FusedTraceError(
                    f"fused: {fn.__name__} returns (item {k}) a Field that is not computed from "
                    "its arguments; return an argument or an expression of them"
                )
            outputs.append(Output("field", item._data, item.scale))
        elif isinstance(item, SymNumber):
            outputs.append(Output("number", item.node))
        elif isinstance(item, int | float | np.integer | np.floating | bool | type(None)):
            outputs.append(Output("value", value=item))
        else:
            raise FusedTraceError(
                f"fused: {fn.__name__} must return Fields and numbers, got "
                f"{type(item).__name__} (item {k})"
            )
    return graph, outputs, single


def _boolean(f) -> dict:
    """``{"boolean": True}`` for a boolean Field (the code generator reads its 0/1/255 cells
    as two bools), else no attribute."""
    return {"boolean": True} if f.scale is ValueScale.BOOLEAN else {}
