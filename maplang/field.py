"""Field: a raster (NumPy array) on a Grid with a PCRaster value scale and missing values.

Missing values (MV) — one rule, as PCRaster stores them internally: each value scale has a
storage dtype and an in-band MV sentinel, so no separate mask is carried and kernels test the
value itself:

==============  ===========  ============================================================
value scale     dtype        MV sentinel / legal values
==============  ===========  ============================================================
boolean         uint8        255; values 0 (false) and 1 (true)
nominal         int32        -2**31; any other int32 (classes)
ordinal         int32        -2**31; any other int32 (ordered classes)
scalar          float64      NaN; finite values (±inf never stored: results that would be
                             non-finite, e.g. x/0 or ln(0), become MV as in PCRaster)
directional     float64      NaN; degrees in [0, 360), -1 means "no direction" (flat)
ldd             uint8        255; PCRaster local drain direction codes 1..9 (5 = pit)
==============  ===========  ============================================================

Floats are double precision (PCRaster uses 4-byte REAL4): the runout solver's mass balance
needs it. ``field.values`` is a read-only view of the stored array (MV as the sentinel);
``field.to_numpy(mv=...)`` returns a writable copy with MV replaced; ``field.mask`` is the
boolean MV mask.
"""

from __future__ import annotations

import enum

import numpy as np

from .compile.node import full_node, tracing_graph
from .grid import Grid

MV_INT32 = np.int32(np.iinfo(np.int32).min)
MV_UINT8 = np.uint8(255)


class ValueScale(enum.Enum):
    """PCRaster's value scales (storage dtype and MV sentinel in the module doc).

    Examples
    --------
    >>> ValueScale.NOMINAL.dtype, ValueScale.NOMINAL.mv, ValueScale.NOMINAL.is_float
    (dtype('int32'), np.int32(-2147483648), False)
    >>> ValueScale.SCALAR.dtype, ValueScale.SCALAR.is_float, str(ValueScale.LDD)
    (dtype('float64'), True, 'ldd')
    """

    BOOLEAN = "boolean"
    NOMINAL = "nominal"
    ORDINAL = "ordinal"
    SCALAR = "scalar"
    DIRECTIONAL = "directional"
    LDD = "ldd"

    @property
    def dtype(self) -> np.dtype:
        """The storage dtype of this scale.

        Returns
        -------
        numpy.dtype

        Examples
        --------
        See :class:`ValueScale`.
        """
        return _DTYPES[self]

    @property
    def mv(self):
        """In-band missing-value sentinel for this scale.

        Returns
        -------
        numpy scalar
            255 (boolean, ldd), -2**31 (nominal, ordinal) or NaN (scalar, directional).

        Examples
        --------
        See :class:`ValueScale`.
        """
        return _MVS[self]

    @property
    def is_float(self) -> bool:
        """True for the float scales (scalar, directional), whose MV is NaN.

        Returns
        -------
        bool

        Examples
        --------
        See :class:`ValueScale`.
        """
        return self in (ValueScale.SCALAR, ValueScale.DIRECTIONAL)

    def __str__(self) -> str:
        return self.value


_DTYPES = {
    ValueScale.BOOLEAN: np.dtype(np.uint8),
    ValueScale.NOMINAL: np.dtype(np.int32),
    ValueScale.ORDINAL: np.dtype(np.int32),
    ValueScale.SCALAR: np.dtype(np.float64),
    ValueScale.DIRECTIONAL: np.dtype(np.float64),
    ValueScale.LDD: np.dtype(np.uint8),
}
_MVS = {
    ValueScale.BOOLEAN: MV_UINT8,
    ValueScale.NOMINAL: MV_INT32,
    ValueScale.ORDINAL: MV_INT32,
    ValueScale.SCALAR: np.float64(np.nan),
    ValueScale.DIRECTIONAL: np.float64(np.nan),
    ValueScale.LDD: MV_UINT8,
}

boolean_scale = ValueScale.BOOLEAN
nominal_scale = ValueScale.NOMINAL
ordinal_scale = ValueScale.ORDINAL
scalar_scale = ValueScale.SCALAR
directional_scale = ValueScale.DIRECTIONAL
ldd_scale = ValueScale.LDD


class ValueScaleError(TypeError):
    """An operator was given a value scale it does not accept (PCRaster's type rules).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Grid, sqrt
    >>> nom = Field.from_numpy(np.array([[1, 2]]), like=Grid.from_origin(0, 10, 10, (1, 2)))
    >>> try:
    ...     sqrt(nom)
    ... except ValueScaleError:
    ...     print("refused")
    refused
    """


def as_scale(scale) -> ValueScale:
    """``scale`` as a ValueScale: a ValueScale, its name, or PCRaster's ``VS_`` name.

    Parameters
    ----------
    scale : ValueScale or str
        E.g. ``ValueScale.LDD``, ``"scalar"``, ``"VS_BOOLEAN"``.

    Returns
    -------
    ValueScale

    Raises
    ------
    ValueError
        An unknown name (the message lists the legal ones).

    Examples
    --------
    >>> as_scale("VS_BOOLEAN"), as_scale("scalar")
    (<ValueScale.BOOLEAN: 'boolean'>, <ValueScale.SCALAR: 'scalar'>)
    """
    if isinstance(scale, ValueScale):
        return scale
    try:
        return ValueScale(str(scale).lower().removeprefix("vs_"))
    except ValueError:
        names = ", ".join(s.value for s in ValueScale)
        raise ValueError(f"unknown value scale {scale!r}; expected one of {names}") from None


def _default_scale(arr: np.ndarray) -> ValueScale:
    if arr.dtype == np.bool_:
        return ValueScale.BOOLEAN
    if np.issubdtype(arr.dtype, np.floating):
        return ValueScale.SCALAR
    if np.issubdtype(arr.dtype, np.integer):
        return ValueScale.NOMINAL
    raise TypeError(f"cannot make a Field from an array of dtype {arr.dtype}")


def encode(array, scale: ValueScale, mask=None, nodata=None, name: str = "array") -> np.ndarray:
    """Convert user data to the storage dtype of ``scale`` with MV as the sentinel.

    NaN (float input), ``nodata`` and ``mask`` (True = missing) all become MV.

    Parameters
    ----------
    array : array_like
        The data.
    scale : ValueScale
        Target scale.
    mask : array_like of bool, optional
        True where missing.
    nodata : number, optional
        Value meaning missing.
    name : str
        What the data are, for error messages.

    Returns
    -------
    numpy.ndarray
        A new array in ``scale.dtype``.

    Raises
    ------
    ValueError
        Values that do not fit the scale (booleans other than 0/1, ldd codes outside 1..9,
        non-whole classes, ±inf), naming ``name``.

    Examples
    --------
    >>> encode([[1.0, -9999.0]], ValueScale.NOMINAL, nodata=-9999.0)
    array([[          1, -2147483648]], dtype=int32)
    >>> encode([[2, 1]], ValueScale.BOOLEAN, name="wet.tif")
    Traceback (most recent call last):
    ...
    ValueError: wet.tif: boolean values must be 0 or 1 (or missing)
    """
    arr = np.asarray(array)
    missing = np.zeros(arr.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if np.issubdtype(arr.dtype, np.floating):
        missing = missing | np.isnan(arr)
        if np.isinf(arr).any():
            raise ValueError(f"{name} holds ±inf; use NaN or a nodata value for missing cells")
    if nodata is not None and not (isinstance(nodata, float) and np.isnan(nodata)):
        missing = missing | (arr == nodata)
    dtype = scale.dtype
    if scale.is_float:
        out = arr.astype(dtype, copy=True)
    else:
        vals = arr[~missing]
        if np.issubdtype(arr.dtype, np.floating) and vals.size and np.any(vals != np.round(vals)):
            raise ValueError(f"{name}: {scale} values must be whole numbers")
        if scale is ValueScale.BOOLEAN:
            if arr.dtype != np.bool_ and vals.size and not np.isin(vals, (0, 1)).all():
                raise ValueError(f"{name}: boolean values must be 0 or 1 (or missing)")
        elif scale is ValueScale.LDD:
            if vals.size and ((vals < 1) | (vals > 9)).any():
                raise ValueError(f"{name}: ldd codes must be 1..9 (or missing)")
        else:
            info = np.iinfo(np.int32)
            if vals.size and (vals.min() <= info.min or vals.max() > info.max):
                raise ValueError(f"{name}: {scale} values must fit int32 (> -2**31)")
        out = np.where(missing, 0, arr).astype(dtype)
    out[missing] = scale.mv
    return out


class Field:
    """A raster on a :class:`Grid` with a value scale; MV stored in-band (see module doc).

    Operators (``+ - * / ** < == & | ~`` ...) follow PCRaster's value-scale rules and require
    equal grids; Python numbers broadcast. Build one with :meth:`from_numpy`, :meth:`full` or
    :func:`maplang.readmap`.

    Parameters
    ----------
    data : numpy.ndarray
        Stored array in the scale's dtype, MV as the scale's sentinel.
    grid : Grid
        The georeference.
    scale : ValueScale
        The value scale.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    >>> h = Field.from_numpy(np.array([[1.0, np.nan], [3.0, 4.0]]), like=g)
    >>> (h * 2 + 1).values
    array([[ 3., nan],
           [ 7.,  9.]])
    >>> (h > 2).scale
    <ValueScale.BOOLEAN: 'boolean'>
    >>> h.mask
    array([[False,  True],
           [False, False]])
    >>> h.to_numpy(mv=-1.0)  # a writable copy with MV replaced
    array([[ 1., -1.],
           [ 3.,  4.]])
    >>> h.masked().sum(), h.shape, h.dtype, h.copy().values[1, 1]
    (np.float64(8.0), (2, 2), dtype('float64'), np.float64(4.0))
    >>> Field.full(2, g, "nominal").values
    array([[2, 2],
           [2, 2]], dtype=int32)
    """

    __slots__ = ("_data", "grid", "scale")
    __array_priority__ = 1000  # so numpy scalars defer to Field's reflected operators

    def __init__(self, data: np.ndarray, grid: Grid, scale: ValueScale):
        """Wrap already-encoded storage (dtype and sentinel of ``scale``); no copy or check.

        Use :meth:`from_numpy` for user data.
        """
        self._data = data
        self.grid = grid
        self.scale = scale

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_numpy(cls, array, like, scale=None, mask=None, nodata=None) -> Field:
        """Field from a 2-D array on the grid of ``like`` (the data are copied).

        Parameters
        ----------
        array : array_like
            Shape of the grid.
        like : Field or Grid
            Gives the grid.
        scale : ValueScale or str, optional
            Default from the dtype: bool -> boolean, float -> scalar, int -> nominal.
        mask : array_like of bool, optional
            True where missing.
        nodata : number, optional
            Value meaning missing; NaN is always missing.

        Returns
        -------
        Field

        Raises
        ------
        TypeError
            ``like`` is not a Field or Grid.
        ValueError
            The shape differs from the grid's, or values do not fit the scale.

        Examples
        --------
        See :class:`Field`.
        """
        grid = like.grid if isinstance(like, Field) else like
        if not isinstance(grid, Grid):
            raise TypeError(f"like= must be a Field or a Grid, got {type(like).__name__}")
        arr = np.asarray(array)
        if arr.shape != grid.shape:
            raise ValueError(f"array shape {arr.shape} does not match grid {grid}")
        vs = _default_scale(arr) if scale is None else as_scale(scale)
        return cls(encode(arr, vs, mask=mask, nodata=nodata), grid, vs)

    @classmethod
    def full(cls, value, like, scale=ValueScale.SCALAR) -> Field:
        """Field of one value everywhere (PCRaster's ``spatial``).

        Parameters
        ----------
        value : number
            The value.
        like : Field or Grid
            Gives the grid.
        scale : ValueScale or str
            Value scale (default scalar).

        Returns
        -------
        Field

        Examples
        --------
        See :class:`Field`.
        """
        grid = like.grid if isinstance(like, Field) else like
        vs = as_scale(scale)
        if tracing_graph() is not None:  # inside a @fused function: a constant-map node
            return cls(full_node(value, vs.dtype), grid, vs)
        return cls(np.full(grid.shape, value, dtype=vs.dtype), grid, vs)

    # -- data access ------------------------------------------------------------------------
    @property
    def values(self) -> np.ndarray:
        """Read-only view of the stored array (MV as the scale's sentinel).

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        See :class:`Field`.
        """
        view = self._data.view()
        view.flags.writeable = False
        return view

    @property
    def mask(self) -> np.ndarray:
        """Boolean array, True where the value is missing.

        Returns
        -------
        numpy.ndarray of bool

        Examples
        --------
        See :class:`Field`.
        """
        if self.scale.is_float:
            return np.isnan(self._data)
        return self._data == self.scale.mv

    def to_numpy(self, mv=None) -> np.ndarray:
        """Writable copy of the values with missing cells set to ``mv``.

        Parameters
        ----------
        mv : number, optional
            Value for missing cells (default: the sentinel, NaN for floats); an integer Field
            becomes float when ``mv`` does not fit its dtype.

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        See :class:`Field`.
        """
        out = self._data.copy()
        if mv is not None:
            mask = self.mask
            if not self.scale.is_float and not np.can_cast(np.min_scalar_type(mv), out.dtype):
                out = out.astype(np.float64)
            out[mask] = mv
        return out

    def masked(self) -> np.ma.MaskedArray:
        """A copy as a NumPy masked array (MV masked).

        Returns
        -------
        numpy.ma.MaskedArray

        Examples
        --------
        See :class:`Field`.
        """
        return np.ma.masked_array(self._data.copy(), mask=self.mask)

    def copy(self) -> Field:
        """A Field with a copy of the data, on the same grid and scale.

        Returns
        -------
        Field

        Examples
        --------
        See :class:`Field`.
        """
        return Field(self._data.copy(), self.grid, self.scale)

    @property
    def shape(self) -> tuple[int, int]:
        """(nrows, ncols) of the grid.

        Returns
        -------
        tuple of int

        Examples
        --------
        See :class:`Field`.
        """
        return self.grid.shape

    @property
    def dtype(self) -> np.dtype:
        """The storage dtype (the scale's).

        Returns
        -------
        numpy.dtype

        Examples
        --------
        See :class:`Field`.
        """
        return self._data.dtype

    def __repr__(self) -> str:
        return f"Field({self.scale}, {self.grid}, {int(self.mask.sum())} MV)"

    def __bool__(self):
        raise TypeError(
            "the truth value of a Field is ambiguous; use pcrand/pcror/&/| for cellwise logic, "
            "or maptotal/mapminimum for a map-wide answer"
        )

    def __array__(self, dtype=None, copy=None):
        raise TypeError(
            "a Field is not converted to a NumPy array implicitly; use field.values "
            "(read-only view, MV as sentinel) or field.to_numpy(mv=...)"
        )

    # -- operators (semantics live in maplang.ops.local) ------------------------------------
    def _op(name):
        def method(self, *args):
            from .ops import local

            return getattr(local, name)(self, *args)

        method.__name__ = name
        return method

    __add__ = _op("_add")
    __radd__ = _op("_radd")
    __sub__ = _op("_sub")
    __rsub__ = _op("_rsub")
    __mul__ = _op("_mul")
    __rmul__ = _op("_rmul")
    __truediv__ = _op("_div")
    __rtruediv__ = _op("_rdiv")
    __pow__ = _op("_pow")
    __rpow__ = _op("_rpow")
    __neg__ = _op("_neg")
    __pos__ = _op("_pos")
    __abs__ = _op("pcrabs")
    __lt__ = _op("_lt")
    __le__ = _op("_le")
    __gt__ = _op("_gt")
    __ge__ = _op("_ge")
    __eq__ = _op("_eq")
    __ne__ = _op("_ne")
    __and__ = _op("pcrand")
    __rand__ = _op("_rand")
    __or__ = _op("pcror")
    __ror__ = _op("_ror")
    __xor__ = _op("pcrxor")
    __rxor__ = _op("_rxor")
    __invert__ = _op("pcrnot")
    del _op
    __hash__ = None
