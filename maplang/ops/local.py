"""Local (cell-by-cell) operators with PCRaster names and value-scale rules.

Every operator is a Numba ``@vectorize`` ufunc (compiled once, cached on disk) applied to the
stored arrays, so no Python loop touches cells and Python numbers broadcast for free. MV
propagates: any MV operand gives MV, and results outside the domain (x/0, sqrt(-1), ln(0),
asin(2), overflow to ±inf) become MV as in PCRaster.

Value-scale rules (PCRaster's): arithmetic ``+ - * / **``, unary minus, ``abs``, ``sqrt``,
``sqr``, ``exp``, ``ln``, ``log10``, ``round*`` take scalar; ``< <= > >=`` and cellwise
``min``/``max`` take ordinal or scalar; ``== !=`` take any scale; ``& | ^ ~`` (``pcrand``,
``pcror``, ``pcrxor``, ``pcrnot``) take boolean; both operands of a binary operator must have
the same scale (a Python number adopts the Field's scale). A violation raises
:class:`~maplang.field.ValueScaleError` naming the operator and the scales.

Angles: ``sin``, ``cos``, ``tan`` take a *directional* Field in degrees (a Python number is read
as degrees); ``asin``, ``acos``, ``atan`` return directional degrees normalised to [0, 360).
Directional -1 ("no direction") gives MV in trigonometry. Use ``directional(x)`` to read a
scalar Field as degrees, ``scalar(d)`` to get the degrees back as numbers.

``parallel``: these kernels are memory bound (one read per operand, one write); a second thread
adds little (measured on a 2-core machine), so they run single-threaded and leave
cores to Monte Carlo workers. Focal and flow kernels, which do more work per byte, use prange.
"""

from __future__ import annotations

import builtins
import math

import numpy as np
from numba import vectorize

from ..compile.node import Node, SymNumber, call_node, symcall
from ..field import Field, ValueScale, ValueScaleError
from ._kernel import is_mv

B, N, O, S, D, L = (
    ValueScale.BOOLEAN,
    ValueScale.NOMINAL,
    ValueScale.ORDINAL,
    ValueScale.SCALAR,
    ValueScale.DIRECTIONAL,
    ValueScale.LDD,
)
ALL = (B, N, O, S, D, L)
_F, _I, _U = "float64", "int32", "uint8"


def _sig(out, *ins):
    return f"{out}({', '.join(ins)})"


class _LazyUfunc:
    """A Numba ufunc built (or loaded from Numba's disk cache) on its first call.

    Loading ~45 cached ufuncs eagerly made ``import maplang`` cost several seconds of CPU in
    every process (CLI runs, Monte Carlo workers); built lazily, a process pays only for the
    kernels it uses.
    """

    def __init__(self, py, sigs):
        self._py, self._sigs, self._ufunc = py, sigs, None
        self.__name__, self.__doc__ = py.__name__, py.__doc__

    def __call__(self, *args, **kwargs):
        uf = self._ufunc
        if uf is None:
            uf = self._ufunc = vectorize(self._sigs, cache=True)(self._py)
        return uf(*args, **kwargs)


def _ufunc(*sigs):
    return lambda py: _LazyUfunc(py, [_sig(*s) for s in sigs])


# ---------------------------------------------------------------------------------------------
# scalar kernels (one cell); NaN-producing results are mapped to NaN = MV by _fin
# ---------------------------------------------------------------------------------------------
_FF = [(_F, _F, _F)]
_F1 = [(_F, _F)]


@_ufunc(*_FF)
def _k_add(a, b):
    r = a + b
    return r if math.isfinite(r) else np.nan


@_ufunc(*_FF)
def _k_sub(a, b):
    r = a - b
    return r if math.isfinite(r) else np.nan


@_ufunc(*_FF)
def _k_mul(a, b):
    r = a * b
    return r if math.isfinite(r) else np.nan


@_ufunc(*_FF)
def _k_div(a, b):
    if b == 0.0:
        return np.nan
    r = a / b
    return r if math.isfinite(r) else np.nan


@_ufunc(*_FF)
def _k_pow(a, b):
    if a != a or b != b or (a == 0.0 and b < 0.0) or (a < 0.0 and b != np.floor(b)):
        return np.nan
    r = a**b
    return r if math.isfinite(r) else np.nan


@_ufunc(*_F1)
def _k_neg(a):
    return -a


@_ufunc(*_F1)
def _k_abs(a):
    return math.fabs(a)


@_ufunc(*_F1)
def _k_sqrt(a):
    return math.sqrt(a) if a >= 0.0 else np.nan


@_ufunc(*_F1)
def _k_sqr(a):
    r = a * a
    return r if math.isfinite(r) else np.nan


@_ufunc(*_F1)
def _k_exp(a):
    if a != a or a > 709.78:
        return np.nan
    return math.exp(a)


@_ufunc(*_F1)
def _k_ln(a):
    return math.log(a) if a > 0.0 else np.nan


@_ufunc(*_F1)
def _k_log10(a):
    return math.log10(a) if a > 0.0 else np.nan


@_ufunc(*_F1)
def _k_rounddown(a):
    return np.floor(a)


@_ufunc(*_F1)
def _k_roundup(a):
    return np.ceil(a)


@_ufunc(*_F1)
def _k_roundoff(a):
    # half away from zero; NaN stays NaN
    return math.copysign(np.floor(math.fabs(a) + 0.5), a)


@_ufunc(*_F1)
def _k_sin(d):
    if d == -1.0:
        return np.nan
    return math.sin(math.radians(d))


@_ufunc(*_F1)
def _k_cos(d):
    if d == -1.0:
        return np.nan
    return math.cos(math.radians(d))


@_ufunc(*_F1)
def _k_tan(d):
    if d == -1.0:
        return np.nan
    m = d % 180.0
    if m == 90.0:
        return np.nan
    return math.tan(math.radians(d))


@_ufunc(*_F1)
def _k_asin(a):
    if not (-1.0 <= a <= 1.0):
        return np.nan
    return math.degrees(math.asin(a)) % 360.0


@_ufunc(*_F1)
def _k_acos(a):
    if not (-1.0 <= a <= 1.0):
        return np.nan
    return math.degrees(math.acos(a)) % 360.0


@_ufunc(*_F1)
def _k_atan(a):
    if a != a:
        return np.nan
    return math.degrees(math.atan(a)) % 360.0


# narrowest signature first: NumPy picks the first loop the inputs cast to safely, and int32
# data must not run through the float64 loop (its MV sentinel is not NaN)
_CMP = [(_U, _U, _U), (_U, _I, _I), (_U, _F, _F)]


@_ufunc(*_CMP)
def _k_lt(a, b):
    return np.uint8(255) if is_mv(a) or is_mv(b) else np.uint8(a < b)


@_ufunc(*_CMP)
def _k_le(a, b):
    return np.uint8(255) if is_mv(a) or is_mv(b) else np.uint8(a <= b)


@_ufunc(*_CMP)
def _k_eq(a, b):
    return np.uint8(255) if is_mv(a) or is_mv(b) else np.uint8(a == b)


@_ufunc(*_CMP)
def _k_ne(a, b):
    return np.uint8(255) if is_mv(a) or is_mv(b) else np.uint8(a != b)


_BB = [(_U, _U, _U)]


@_ufunc(*_BB)
def _k_and(a, b):
    return np.uint8(255) if a == 255 or b == 255 else np.uint8(a & b)


@_ufunc(*_BB)
def _k_or(a, b):
    return np.uint8(255) if a == 255 or b == 255 else np.uint8(a | b)


@_ufunc(*_BB)
def _k_xor(a, b):
    return np.uint8(255) if a == 255 or b == 255 else np.uint8(a ^ b)


@_ufunc((_U, _U))
def _k_not(a):
    return np.uint8(255) if a == 255 else np.uint8(1 - a)


_SEL = [(_U, _U, _U, _U), (_I, _U, _I, _I), (_F, _U, _F, _F)]


@_ufunc(*_SEL)
def _k_ifthenelse(c, a, b):
    # c == 255 (MV) is overwritten by the wrapper with the result scale's sentinel
    return a if c == 1 else b


_MIX = [(_U, _U, _U), (_I, _I, _I), (_F, _F, _F)]


@_ufunc(*_MIX)
def _k_cover(a, b):
    return b if is_mv(a) else a


@_ufunc(*_MIX)
def _k_max(a, b):
    if is_mv(a):
        return a
    if is_mv(b):
        return b
    return a if a >= b else b


@_ufunc(*_MIX)
def _k_min(a, b):
    if is_mv(a):
        return a
    if is_mv(b):
        return b
    return a if a <= b else b


@_ufunc((_U, _U), (_U, _I), (_U, _F))
def _k_defined(a):
    return np.uint8(0) if is_mv(a) else np.uint8(1)


@_ufunc((_U, _U), (_U, _I), (_U, _F))
def _k_to_boolean(a):
    if is_mv(a):
        return np.uint8(255)
    return np.uint8(1) if a != 0 else np.uint8(0)


@_ufunc((_I, _U), (_I, _I), (_I, _F))
def _k_to_int(a):
    if is_mv(a):
        return np.int32(-2147483648)
    if a != a or a >= 2147483647.5 or a <= -2147483648.0:
        return np.int32(-2147483648)
    return np.int32(a)  # truncation toward zero, as PCRaster's nominal()/ordinal()


@_ufunc((_F, _U), (_F, _I), (_F, _F))
def _k_to_float(a):
    return np.nan if is_mv(a) else np.float64(a)


@_ufunc((_F, _F))
def _k_to_directional(a):
    if a == -1.0:
        return -1.0
    return a % 360.0


@_ufunc((_U, _U), (_U, _I), (_U, _F))
def _k_to_ldd(a):
    if is_mv(a) or a < 1 or a > 9 or a != np.int32(a):
        return np.uint8(255)
    return np.uint8(a)


# ---------------------------------------------------------------------------------------------
# wrappers: scale checks, grid checks, broadcasting of Python numbers
# ---------------------------------------------------------------------------------------------
def _is_number(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating | bool | np.bool_ | SymNumber)


def _check_operand(x, opname: str, argno: int):
    if isinstance(x, Field) or _is_number(x):
        return
    raise TypeError(
        f"{opname}: argument {argno} must be a Field or a number, got {type(x).__name__}"
    )


def _scale_error(opname: str, scales, accepted) -> ValueScaleError:
    got = " and ".join(str(s) for s in scales)
    legal = ", ".join(str(s) for s in accepted)
    return ValueScaleError(f"{opname}: operand scale {got} not allowed; {opname} accepts {legal}")


def _as_storage(x, scale: ValueScale, opname: str):
    """A Python number as a NumPy scalar of ``scale``'s dtype (PCRaster's non-spatial)."""
    if isinstance(x, Field):
        return x._data
    if isinstance(x, SymNumber):  # traced number (@fused): converted the same way at run time
        if scale.is_float:
            return symcall(float, x, dtype=np.float64).node  # == np.float64(x)
        return symcall(_as_storage, x, scale, opname, dtype=scale.dtype).node
    if scale.is_float:
        return np.float64(x)
    if scale in (B, L) and not (x == int(x) and 0 <= x <= 254):
        raise ValueError(f"{opname}: number {x!r} is not a legal {scale} value")
    if x != int(x):
        raise ValueError(f"{opname}: number {x!r} is not a whole {scale} value")
    return scale.dtype.type(int(x))


def _operands(opname: str, args, accepted, same_scale: bool = True):
    """Validate operands; return (grid, scale, storage arrays/numbers)."""
    first = args[0]
    if type(first) is Field and first.scale in accepted:  # fast path: Fields on one grid object
        grid, scale = first.grid, first.scale
        data = [first._data]
        for a in args[1:]:
            if type(a) is Field and a.grid is grid and a.scale is scale:
                data.append(a._data)
            elif type(a) is float and scale.is_float:
                data.append(a)
            else:
                break
        else:
            return grid, scale, data
    for i, a in enumerate(args, 1):
        _check_operand(a, opname, i)
    fields = [a for a in args if isinstance(a, Field)]
    if not fields:
        raise TypeError(f"{opname}: at least one argument must be a Field")
    grid = fields[0].grid
    for f in fields[1:]:
        grid.check_same(f.grid, f"{opname} operands")
    scales = [f.scale for f in fields]
    if same_scale and len(set(scales)) > 1:
        raise _scale_error(opname, scales, accepted)
    if any(s not in accepted for s in scales):
        raise _scale_error(opname, scales, accepted)
    scale = scales[0]
    return grid, scale, [_as_storage(a, scale, opname) for a in args]


def _call(ufunc, *args, **kwargs) -> np.ndarray:
    """Run a kernel; FP warnings are silenced because domain errors are mapped to MV inside."""
    if any(isinstance(a, Node) for a in args):  # tracing a @fused function: record the call
        return call_node(ufunc, args)
    with np.errstate(all="ignore"):
        return np.asarray(ufunc(*args, **kwargs))


def _apply(ufunc, opname, args, accepted, result_scale=None):
    grid, scale, data = _operands(opname, args, accepted)
    return Field(_call(ufunc, *data), grid, result_scale or scale)


def _binop(ufunc, opname, accepted, result=None, reflected=False):
    def op(a, b):
        args = (b, a) if reflected else (a, b)
        if not (isinstance(b, Field) or _is_number(b)):
            return NotImplemented
        return _apply(ufunc, opname, args, accepted, result)

    op.__name__ = opname
    return op


_add = _binop(_k_add, "+", (S,))
_radd = _binop(_k_add, "+", (S,), reflected=True)
_sub = _binop(_k_sub, "-", (S,))
_rsub = _binop(_k_sub, "-", (S,), reflected=True)
_mul = _binop(_k_mul, "*", (S,))
_rmul = _binop(_k_mul, "*", (S,), reflected=True)
_div = _binop(_k_div, "/", (S,))
_rdiv = _binop(_k_div, "/", (S,), reflected=True)
_pow = _binop(_k_pow, "**", (S,))
_rpow = _binop(_k_pow, "**", (S,), reflected=True)
_lt = _binop(_k_lt, "<", (O, S), B)
_le = _binop(_k_le, "<=", (O, S), B)
_gt = _binop(_k_lt, ">", (O, S), B, reflected=True)
_ge = _binop(_k_le, ">=", (O, S), B, reflected=True)
_eq = _binop(_k_eq, "==", ALL, B)
_ne = _binop(_k_ne, "!=", ALL, B)
_rand = _binop(_k_and, "&", (B,), reflected=True)
_ror = _binop(_k_or, "|", (B,), reflected=True)
_rxor = _binop(_k_xor, "^", (B,), reflected=True)


def pcrand(a, b) -> Field:
    """Cellwise boolean AND (operator ``&``); MV if either operand is MV.

    Parameters
    ----------
    a, b : Field
        Boolean (a Python bool adopts the Field's scale).

    Returns
    -------
    Field
        Boolean.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> b = x > 0.0  # boolean: 0 false, 1 true, 255 MV
    >>> pcrand(b, defined(x)).values
    array([[  0,   1, 255]], dtype=uint8)
    """
    return _apply(_k_and, "pcrand", (a, b), (B,))


def pcror(a, b) -> Field:
    """Cellwise boolean OR (operator ``|``); MV if either operand is MV.

    Parameters
    ----------
    a, b : Field
        Boolean (a Python bool adopts the Field's scale).

    Returns
    -------
    Field
        Boolean.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> b = x > 0.0  # boolean: 0 false, 1 true, 255 MV
    >>> (b | ~defined(x)).values
    array([[  0,   1, 255]], dtype=uint8)
    """
    return _apply(_k_or, "pcror", (a, b), (B,))


def pcrxor(a, b) -> Field:
    """Cellwise boolean exclusive OR (operator ``^``); MV if either operand is MV.

    Parameters
    ----------
    a, b : Field
        Boolean (a Python bool adopts the Field's scale).

    Returns
    -------
    Field
        Boolean.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> b = x > 0.0  # boolean: 0 false, 1 true, 255 MV
    >>> pcrxor(b, defined(x)).values
    array([[  1,   0, 255]], dtype=uint8)
    """
    return _apply(_k_xor, "pcrxor", (a, b), (B,))


def pcrnot(a) -> Field:
    """Cellwise boolean NOT (operator ``~``).

    Parameters
    ----------
    a : Field
        Boolean.

    Returns
    -------
    Field
        Boolean.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> b = x > 0.0  # boolean: 0 false, 1 true, 255 MV
    >>> pcrnot(b).values
    array([[  1,   0, 255]], dtype=uint8)
    """
    return _apply(_k_not, "pcrnot", (a,), (B,))


def _neg(a) -> Field:
    return _apply(_k_neg, "unary -", (a,), (S,))


def _pos(a) -> Field:
    _operands("unary +", (a,), (S,))
    return a.copy()


def _unary(ufunc, name, doc, accepted=(S,), result=None):
    def op(x):
        return _apply(ufunc, name, (x,), accepted, result)

    op.__name__ = name
    op.__doc__ = doc
    return op


pcrabs = _unary(
    _k_abs,
    "abs",
    """Absolute value of a scalar Field.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> pcrabs(x).values
array([[ 1.,  4., nan]])
""",
)
sqrt = _unary(
    _k_sqrt,
    "sqrt",
    """Square root; MV where x < 0.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> sqrt(x).values
array([[nan,  2., nan]])
""",
)
sqr = _unary(
    _k_sqr,
    "sqr",
    """Square, x*x.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> sqr(x).values
array([[ 1., 16., nan]])
""",
)
exp = _unary(
    _k_exp,
    "exp",
    """e**x; MV on overflow.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> exp(x * 0.0).values
array([[ 1.,  1., nan]])
""",
)
ln = _unary(
    _k_ln,
    "ln",
    """Natural logarithm; MV where x <= 0.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> ln(x).values
array([[       nan, 1.38629436,        nan]])
""",
)
log10 = _unary(
    _k_log10,
    "log10",
    """Base-10 logarithm; MV where x <= 0.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> log10(x * 25.0).values
array([[nan,  2., nan]])
""",
)
rounddown = _unary(
    _k_rounddown,
    "rounddown",
    """Largest whole number <= x (floor).

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> rounddown(x * 0.5 - 0.2).values
array([[-1.,  1., nan]])
""",
)
roundup = _unary(
    _k_roundup,
    "roundup",
    """Smallest whole number >= x (ceil).

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> roundup(x * 0.5 - 0.2).values
array([[-0.,  2., nan]])
""",
)
roundoff = _unary(
    _k_roundoff,
    "roundoff",
    """Nearest whole number, halves away from zero.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Scalar.

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> roundoff(x * 0.5 + 0.5).values
array([[ 0.,  3., nan]])
""",
)
_ATRIG = "of a scalar Field: directional degrees in [0, 360); MV off the domain."
asin = _unary(
    _k_asin,
    "asin",
    """Arc sine of a scalar Field: directional degrees in [0, 360); MV off the domain.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Directional (degrees).

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> asin(x * 0.25).values
array([[345.52248781,  90.        ,          nan]])
""",
    (S,),
    D,
)
acos = _unary(
    _k_acos,
    "acos",
    """Arc cosine of a scalar Field: directional degrees in [0, 360); MV off the domain.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Directional (degrees).

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> acos(x * 0.25).values[0, 1]
np.float64(0.0)
""",
    (S,),
    D,
)
atan = _unary(
    _k_atan,
    "atan",
    """Arc tangent of a scalar Field: directional degrees in [0, 360); MV off the domain.

Parameters
----------
x : Field
    Scalar.

Returns
-------
Field
    Directional (degrees).

Examples
--------
>>> import numpy as np
>>> from maplang import Field, Grid
>>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=Grid.from_origin(0, 10, 10, (1, 3)))
>>> atan(x * 0.25).values
array([[345.96375653,  45.        ,          nan]])
""",
    (S,),
    D,
)


def _trig(kernel, name, x):
    if isinstance(x, SymNumber):
        return symcall(_trig, kernel, name, x, pytype=float)
    if _is_number(x):  # a plain number is degrees, like PCRaster's non-spatial literal
        return float(kernel(np.float64(x)))
    return _apply(kernel, name, (x,), (D,), S)


def sin(x):
    """Sine of a directional Field in degrees (MV for -1, no direction); scalar result.

    Parameters
    ----------
    x : Field or float
        Directional Field, degrees (a number is read as degrees).

    Returns
    -------
    Field or float
        Scalar (a float for a number).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> from maplang import directional
    >>> d = directional(Field.from_numpy(np.array([[0.0, 90.0, 30.0]]), like=g))
    >>> sin(d).values
    array([[0. , 1. , 0.5]])
    >>> sin(30.0)
    0.49999999999999994
    """
    return _trig(_k_sin, "sin", x)


def cos(x):
    """Cosine of a directional Field in degrees (MV for -1, no direction); scalar result.

    Parameters
    ----------
    x : Field or float
        Directional Field, degrees (a number is read as degrees).

    Returns
    -------
    Field or float
        Scalar (a float for a number).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> from maplang import directional
    >>> d = directional(Field.from_numpy(np.array([[0.0, 90.0, 30.0]]), like=g))
    >>> cos(d).values[0, 0]
    np.float64(1.0)
    """
    return _trig(_k_cos, "cos", x)


def tan(x):
    """Tangent of a directional Field in degrees; MV at 90/270 and for -1; scalar result.

    Parameters
    ----------
    x : Field or float
        Directional Field, degrees (a number is read as degrees).

    Returns
    -------
    Field or float
        Scalar (a float for a number).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> from maplang import directional
    >>> d = directional(Field.from_numpy(np.array([[0.0, 90.0, 30.0]]), like=g))
    >>> tan(d).values  # MV at 90 degrees
    array([[0.        ,        nan, 0.57735027]])
    """
    return _trig(_k_tan, "tan", x)


def abs(x):  # noqa: A001 - PCRaster's name; falls back to the builtin for non-Fields
    """Absolute value of a scalar Field (PCRaster ``abs``); builtin ``abs`` otherwise.

    Parameters
    ----------
    x : Field or number
        Scalar Field, or anything the builtin ``abs`` takes.

    Returns
    -------
    Field or number

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> abs(x).values
    array([[ 1.,  4., nan]])
    >>> abs(-2)
    2
    """
    return pcrabs(x) if isinstance(x, Field) else builtins.abs(x)


def _fold(kernel, name, args, accepted):
    if len(args) < 2:
        raise TypeError(f"{name} needs at least two arguments")
    grid, scale, data = _operands(name, args, accepted)
    out = _call(kernel, data[0], data[1])
    for d in data[2:]:
        out = _call(kernel, out, d, out=out)
    return Field(out, grid, scale)


def max(*args, **kwargs):  # noqa: A001 - PCRaster's name
    """Cellwise maximum of several ordinal/scalar Fields (MV where any is MV).

    With no Field among the arguments this is Python's builtin ``max``.

    Parameters
    ----------
    *args : Field or number
        Ordinal or scalar Fields (numbers adopt the Fields' scale); with no Field among them
        the builtin ``max``.
    **kwargs
        ``key=``, ``default=``: passed to the builtin ``max`` (not for Fields).

    Returns
    -------
    Field

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> max(x, 0.0).values
    array([[ 0.,  4., nan]])
    """
    if kwargs or not any(isinstance(a, Field) for a in args):
        if not kwargs and any(isinstance(a, SymNumber) for a in args):
            return symcall(builtins.max, *args)
        return builtins.max(*args, **kwargs)
    return _fold(_k_max, "max", args, (O, S))


def min(*args, **kwargs):  # noqa: A001 - PCRaster's name
    """Cellwise minimum of several ordinal/scalar Fields (MV where any is MV).

    With no Field among the arguments this is Python's builtin ``min``.

    Parameters
    ----------
    *args : Field or number
        Ordinal or scalar Fields (numbers adopt the Fields' scale); with no Field among them
        the builtin ``min``.
    **kwargs
        ``key=``, ``default=``: passed to the builtin ``min`` (not for Fields).

    Returns
    -------
    Field

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> min(x, 1.0).values
    array([[-1.,  1., nan]])
    """
    if kwargs or not any(isinstance(a, Field) for a in args):
        if not kwargs and any(isinstance(a, SymNumber) for a in args):
            return symcall(builtins.min, *args)
        return builtins.min(*args, **kwargs)
    return _fold(_k_min, "min", args, (O, S))


def _cond(condition, opname):
    if not isinstance(condition, Field):
        raise TypeError(f"{opname}: condition must be a boolean Field")
    if condition.scale is not B:
        raise ValueScaleError(
            f"{opname}: condition has scale {condition.scale}; {opname} needs boolean "
            f"(use boolean(x) to convert)"
        )
    return condition


def ifthenelse(condition, true_expr, false_expr) -> Field:
    """``true_expr`` where condition is true, ``false_expr`` where false, MV where MV.

    Parameters
    ----------
    condition : Field
        Boolean.
    true_expr, false_expr : Field or number
        Of one value scale (a number adopts the other's).

    Returns
    -------
    Field
        The scale of the expressions.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> b = x > 0.0  # boolean: 0 false, 1 true, 255 MV
    >>> ifthenelse(b, x, 0.0).values
    array([[ 0.,  4., nan]])
    """
    _cond(condition, "ifthenelse")
    grid, scale, (a, b) = _operands("ifthenelse", (true_expr, false_expr), ALL)
    condition.grid.check_same(grid, "ifthenelse condition and expressions")
    out = _call(_k_ifthenelse, condition._data, a, b)
    if not isinstance(out, Node):  # traced: the generated code applies the same MV rule
        out[condition._data == 255] = scale.mv
    return Field(out, grid, scale)


def ifthen(condition, expr) -> Field:
    """``expr`` where condition is true; MV elsewhere (and where condition is MV).

    Parameters
    ----------
    condition : Field
        Boolean.
    expr : Field or number

    Returns
    -------
    Field
        The scale of ``expr`` (scalar for a float, nominal for an int).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> b = x > 0.0  # boolean: 0 false, 1 true, 255 MV
    >>> ifthen(b, x).values
    array([[nan,  4., nan]])
    """
    _cond(condition, "ifthen")
    if isinstance(expr, Field):
        condition.grid.check_same(expr.grid, "ifthen condition and expression")
        scale = expr.scale
    else:
        _check_operand(expr, "ifthen", 2)
        if isinstance(expr, SymNumber):
            is_float = expr.is_float
        else:
            is_float = isinstance(expr, float | np.floating)
        scale = S if is_float else N
    fill = Field.full(scale.mv, condition, scale)
    return ifthenelse(condition, expr, fill)


def cover(expr, *alternatives) -> Field:
    """First non-MV value of ``expr`` and then each alternative, cell by cell.

    Parameters
    ----------
    expr : Field
    *alternatives : Field or number
        Of the same value scale.

    Returns
    -------
    Field

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> cover(x, 0.0).values
    array([[-1.,  4.,  0.]])
    """
    if not alternatives:
        raise TypeError("cover needs an expression and at least one alternative")
    grid, scale, data = _operands("cover", (expr, *alternatives), ALL)
    out = _call(_k_cover, data[0], data[1])
    if out.ndim == 0:
        out = np.full(grid.shape, out, dtype=scale.dtype)
    for d in data[2:]:
        out = _call(_k_cover, out, d, out=out)
    return Field(out, grid, scale)


def defined(expr) -> Field:
    """Boolean Field: 1 where ``expr`` has a value, 0 where it is MV (never MV itself).

    Parameters
    ----------
    expr : Field
        Any value scale.

    Returns
    -------
    Field
        Boolean, never MV.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> defined(x).values
    array([[1, 1, 0]], dtype=uint8)
    """
    _operands("defined", (expr,), ALL)
    return Field(_call(_k_defined, expr._data), expr.grid, B)


def _convert(x, target: ValueScale, kernel, name):
    if _is_number(x):
        raise TypeError(f"{name}: give a Field (use Field.full(value, like=...) for a constant)")
    _operands(name, (x,), ALL)
    return Field(_call(kernel, x._data), x.grid, target)


def boolean(x) -> Field:
    """Boolean Field: 1 where x != 0, 0 where x == 0, MV where MV.

    Parameters
    ----------
    x : Field
        Any value scale (or a number).

    Returns
    -------
    Field
        Boolean: true where x is non-zero.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> boolean(x).values
    array([[  1,   1, 255]], dtype=uint8)
    """
    return _convert(x, B, _k_to_boolean, "boolean")


def nominal(x) -> Field:
    """Nominal Field; scalar values are truncated toward zero (PCRaster).

    Parameters
    ----------
    x : Field
        Any value scale (or a number).

    Returns
    -------
    Field
        Nominal (int32; scalars truncated toward zero).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> nominal(x).values[0, :2]
    array([-1,  4], dtype=int32)
    """
    return _convert(x, N, _k_to_int, "nominal")


def ordinal(x) -> Field:
    """Ordinal Field; scalar values are truncated toward zero (PCRaster).

    Parameters
    ----------
    x : Field
        Any value scale (or a number).

    Returns
    -------
    Field
        Ordinal (int32; scalars truncated toward zero).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> ordinal(x * 1.5).values[0, :2]
    array([-1,  6], dtype=int32)
    """
    return _convert(x, O, _k_to_int, "ordinal")


def scalar(x) -> Field:
    """Scalar Field (float64); directional input gives its degrees, -1 stays -1.

    Parameters
    ----------
    x : Field
        Any value scale (or a number).

    Returns
    -------
    Field
        Scalar (float64).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> scalar(nominal(x)).values
    array([[-1.,  4., nan]])
    """
    return _convert(x, S, _k_to_float, "scalar")


def directional(x) -> Field:
    """Directional Field: values read as degrees, wrapped to [0, 360); -1 = no direction.

    Parameters
    ----------
    x : Field
        Scalar (degrees) or another scale converted through scalar.

    Returns
    -------
    Field
        Directional, degrees in [0, 360); -1 no direction.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> directional(Field.from_numpy(np.array([[370.0, -1.0, 45.0]]), like=g)).values
    array([[10., -1., 45.]])
    """
    f = scalar(x) if x.scale is not S and x.scale is not D else x
    return Field(_call(_k_to_directional, f._data), x.grid, D)


def ldd(x) -> Field:
    """Ldd Field: codes 1..9 kept, anything else MV (no repair; see lddcreate).

    Parameters
    ----------
    x : Field
        Any value scale (or a number).

    Returns
    -------
    Field
        Ldd; codes other than 1..9 become MV.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 3))
    >>> x = Field.from_numpy(np.array([[-1.0, 4.0, np.nan]]), like=g)  # the last cell is MV
    >>> from maplang import nominal
    >>> ldd(nominal(Field.from_numpy(np.array([[5, 10, 2]]), like=g))).values
    array([[  5, 255,   2]], dtype=uint8)
    """
    return _convert(x, L, _k_to_ldd, "ldd")
