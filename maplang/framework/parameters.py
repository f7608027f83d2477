"""Model parameters declared on the model class: name, default, unit, range, choices, help.

A :class:`Parameter` is a descriptor: ``self.xi`` reads the resolved value (the default, a value
from ``--config case.toml`` or ``--set xi=300``), and assigning ``self.xi = v`` validates ``v``.
The type comes from the default (bool, int, float or str); ``range=(lo, hi)`` is inclusive and
either bound may be ``None`` (unbounded); ``choices`` lists the legal values. A value that fails
raises :class:`ParameterError` naming the parameter, where the value came from and what was
expected. ``dist=`` declares the parameter uncertain in a Monte Carlo run (see
:mod:`maplang.framework.sampling`).

Parameter kinds beyond the scalars, each shown in ``--help`` with its form:

* :class:`MapOrNumber` -- a raster path or a number; ``self.readparameter(name, like)`` gives a
  Field either way (a number fills ``like``'s grid), checked against ``range``.
* :class:`NumberOr` -- a number or a keyword such as ``"auto"``, checked against ``range``.
* :class:`Points` -- named map coordinates, ``"D:x:y;R:x:y"`` on ``--set`` or a TOML table
  ``{ D = [x, y] }``; ``self.readparameter(name, like)`` checks them against the grid.
* ``List[float]``, ``List[str]`` -- a TOML array in ``--config``, a comma list on ``--set``.
* :class:`Path` -- a file or folder that must exist when the run starts.
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass

from ..errors import InputError

__all__ = [
    "Parameter",
    "ParameterError",
    "MapOrNumber",
    "NumberOr",
    "Points",
    "List",
    "Path",
    "parameters_of",
    "apply_parameters",
]


class ParameterError(InputError):
    """A parameter value is unknown, of the wrong type, out of range or not a legal choice.

    Parameters
    ----------
    message : str
        What is wrong, naming the parameter and where its value came from.

    Examples
    --------
    >>> isinstance(ParameterError("parameter 'xi': expected a number"), InputError)
    True
    """


_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}
_TYPES = {bool: "boolean", int: "integer", float: "number", str: "string"}


@dataclass(eq=False)
class Parameter:
    """A model parameter declared as a class attribute (see the module doc).

    Parameters
    ----------
    default : bool, int, float or str
        The value used when nothing else sets it; its type fixes the parameter's type.
    unit : str, optional
        Unit shown in ``--help`` (e.g. ``"m/s2"``).
    range : tuple, optional
        ``(lo, hi)`` inclusive bounds for numbers; ``None`` for an open side.
    choices : tuple, optional
        Legal values.
    help : str
        One line shown in ``--help``.
    dist : distribution, optional
        A :class:`~maplang.framework.sampling.Normal` (...) making the parameter uncertain in
        a Monte Carlo run; an explicit ``--set`` fixes it again.
    name : str
        Set from the class attribute's name; leave it out.

    Examples
    --------
    >>> from maplang import Parameter, StaticModel
    >>> class M(StaticModel):
    ...     xi = Parameter(500.0, unit="m/s2", range=(0.0, None), help="turbulence")
    >>> m = M()
    >>> m.xi
    500.0
    >>> m.xi = "250"
    >>> m.xi
    250.0
    >>> m.xi = -1.0
    Traceback (most recent call last):
    ...
    maplang.framework.parameters.ParameterError: parameter 'xi' (assignment): -1.0 is outside \
the allowed range [0, inf) m/s2
    """

    default: object
    unit: str | None = None
    range: tuple | None = None
    choices: tuple | None = None
    help: str = ""
    dist: object = None
    name: str = ""

    def __post_init__(self):
        self._init_type()
        # a bad declaration fails at class creation; the default is kept in converted form
        self.default = self.validate(self.default, "default")

    def _init_type(self):
        if isinstance(self.default, bool):
            self.type = bool
        elif isinstance(self.default, int):
            self.type = int
        elif isinstance(self.default, float):
            self.type = float
        elif isinstance(self.default, str):
            self.type = str
        else:
            raise TypeError(
                f"Parameter default must be a bool, int, float or str, got "
                f"{type(self.default).__name__} {self.default!r}"
            )
        if self.range is not None:
            if self.type not in (int, float) or len(tuple(self.range)) != 2:
                raise TypeError("Parameter range= needs a numeric default and a (lo, hi) pair")
            self.range = tuple(self.range)
            lo, hi = self.range
            if lo is not None and hi is not None and lo > hi:
                raise ValueError(f"Parameter range {self.range}: lower bound above upper bound")
        if self.choices is not None:
            self.choices = tuple(self.choices)
        if self.dist is not None and self.type is not float:
            raise TypeError("Parameter dist= (an uncertain parameter) needs a float default")

    # -- descriptor protocol -----------------------------------------------------------------
    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, instance, owner=None):
        if instance is None:
            return self
        return instance.__dict__.get(self.name, self.default)

    def __set__(self, instance, value):
        instance.__dict__[self.name] = self.validate(value, "assignment")

    # -- validation --------------------------------------------------------------------------
    def _where(self, source):
        what = f"parameter '{self.name}'" if self.name else "Parameter"
        return what + (f" ({source})" if source else "")

    def describe_range(self) -> str:
        """The allowed values as ``--help`` shows them (e.g. ``[0, inf)``).

        Returns
        -------
        str
            The interval, or ``""`` without a range.

        Examples
        --------
        >>> Parameter(1.0, range=(0.0, None)).describe_range()
        '[0, inf)'
        """
        if self.range is None:
            return ""
        lo, hi = self.range
        left = "(-inf" if lo is None else f"[{lo:g}"
        right = "inf)" if hi is None else f"{hi:g}]"
        return f"{left}, {right}"

    def convert(self, value, source: str = ""):
        """``value`` converted to this parameter's type (strings from ``--set`` are parsed).

        Parameters
        ----------
        value : object
            The value, or its text.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        bool, int, float or str

        Raises
        ------
        ParameterError
            ``value`` is not of (or cannot be parsed as) the parameter's type.

        Examples
        --------
        >>> Parameter(1.0).convert("2.5"), Parameter(1).convert("0x10")
        (2.5, 16)
        >>> Parameter(True).convert("no")
        False
        """
        t = self.type
        where = self._where(source)
        if isinstance(value, str) and t is not str:
            text = value.strip()
            if t is bool:
                if text.lower() in _TRUE:
                    return True
                if text.lower() in _FALSE:
                    return False
                raise ParameterError(f"{where}: expected true or false, got {value!r}")
            try:
                return t(text) if t is float else int(text, 0)
            except ValueError:
                raise ParameterError(
                    f"{where}: expected {'an' if t is int else 'a'} {_TYPES[t]}, got {value!r}"
                ) from None
        if t is bool:
            if isinstance(value, bool):
                return value
        elif t is int:
            if isinstance(value, int) and not isinstance(value, bool):
                return value
            if isinstance(value, float) and value.is_integer():
                return int(value)
        elif t is float:
            if isinstance(value, int | float) and not isinstance(value, bool):
                return float(value)
            try:  # numpy scalars
                import numpy as np

                if isinstance(value, np.integer | np.floating):
                    return float(value)
            except ImportError:  # pragma: no cover - numpy is a hard dependency
                pass
        elif t is str:
            if isinstance(value, str):
                return value
            try:
                import os

                if isinstance(value, os.PathLike):
                    return os.fspath(value)
            except TypeError:  # pragma: no cover
                pass
        raise ParameterError(
            f"{where}: expected {'an' if t is int else 'a'} {_TYPES[t]}, got "
            f"{type(value).__name__} {value!r}"
        )

    def validate(self, value, source: str = ""):
        """Convert and check ``value``; return it or raise ParameterError.

        Parameters
        ----------
        value : object
            The value, or its text.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        bool, int, float or str
            The converted value, finite, in range and one of the choices.

        Raises
        ------
        ParameterError
            Wrong type, not finite, out of range or not a legal choice.

        Examples
        --------
        >>> class M:
        ...     xi = Parameter(250.0, range=(0.0, None))
        ...     scheme = Parameter("fv", choices=("fv", "massmov2d"))
        >>> M.xi.validate(3)
        3.0
        >>> M.xi.validate(-1.0, "--set")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: parameter 'xi' (--set): -1.0 is outside ...
        """
        v = self.convert(value, source)
        where = self._where(source)
        if self.type is float and not math.isfinite(v):
            raise ParameterError(f"{where}: {v!r} is not a finite number")
        self._check_range(v, where)
        if self.choices is not None and v not in self.choices:
            legal = ", ".join(repr(c) for c in self.choices)
            raise ParameterError(f"{where}: {v!r} is not one of {legal}")
        return v

    def _check_range(self, v, where, what=None):
        if self.range is None:
            return
        lo, hi = self.range
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            unit = f" {self.unit}" if self.unit else ""
            raise ParameterError(
                f"{where}: {what or repr(v)} is outside the allowed range "
                f"{Parameter.describe_range(self)}{unit}"
            )

    def check_run(self, value, source: str = "") -> None:
        """Checks that need the run's environment (files); nothing for plain parameters.

        Parameters
        ----------
        value : object
            The parameter's value for the run.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        None

        Examples
        --------
        >>> Parameter(1.0).check_run(2.0) is None
        True
        """


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


@dataclass(eq=False)
class NumberOr(Parameter):
    """A number or one of a few keywords, e.g. ``NumberOr("auto", unit="m")``.

    The value is a float (checked against ``range``) or a keyword (matched case-insensitively,
    kept in its declared spelling). A string default is itself a keyword; ``keywords`` adds
    more. ``--help`` shows the form as ``number|auto in [lo, hi]``.

    Parameters
    ----------
    default : float or str
        A number, or the keyword used when nothing sets the parameter.
    unit, range, help
        As for :class:`Parameter`; ``range`` bounds the number.
    keywords : tuple of str
        Words accepted besides numbers; the model interprets them.
    choices, dist, name
        As for :class:`Parameter` (``choices`` and ``dist`` are refused: use ``keywords``).

    Examples
    --------
    >>> from maplang import NumberOr, StaticModel
    >>> class M(StaticModel):
    ...     z_floor = NumberOr("auto", unit="m", help="bed level; auto = estimate it")
    >>> m = M()
    >>> m.z_floor
    'auto'
    >>> m.z_floor = "0.003"
    >>> m.z_floor
    0.003
    >>> m.z_floor = " AUTO "
    >>> m.z_floor
    'auto'
    >>> m.z_floor = "floor"
    Traceback (most recent call last):
    ...
    maplang.framework.parameters.ParameterError: parameter 'z_floor' (assignment): expected a \
number (m) or 'auto', got 'floor'
    """

    keywords: tuple = ()

    def _init_type(self):
        if isinstance(self.default, bool) or not isinstance(self.default, int | float | str):
            raise TypeError(f"NumberOr default must be a number or a keyword, got {self.default!r}")
        self.type = object
        words = tuple(self.keywords)
        if isinstance(self.default, str) and self.default not in words:
            words = (self.default, *words)
        if not words or not all(isinstance(w, str) and w.strip() for w in words):
            raise TypeError("NumberOr needs at least one keyword (a string default or keywords=)")
        self.keywords = words
        if self.range is not None:
            self.range = tuple(self.range)
        if self.choices is not None or self.dist is not None:
            raise TypeError("NumberOr takes no choices= (use keywords=) or dist=")

    def describe_range(self) -> str:
        """The form as ``--help`` shows it, e.g. ``number|auto in [0, inf)``.

        Returns
        -------
        str

        Examples
        --------
        >>> NumberOr("auto", range=(0.0, None)).describe_range()
        'number|auto in [0, inf)'
        """
        rng = Parameter.describe_range(self)
        return "number" + "".join(f"|{k}" for k in self.keywords) + (f" in {rng}" if rng else "")

    def convert(self, value, source: str = ""):
        """``value`` as a float, or as the keyword it names.

        Parameters
        ----------
        value : float, int or str
            A number, a number's text or a keyword (any case, surrounding blanks ignored).
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        float or str
            The number, or the keyword as declared.

        Raises
        ------
        ParameterError
            Neither a number nor a keyword.

        Examples
        --------
        >>> p = NumberOr("auto", keywords=("none",))
        >>> p.convert("2"), p.convert(" None"), p.convert(1)
        (2.0, 'none', 1.0)
        """
        where = self._where(source)
        if isinstance(value, str):
            text = value.strip()
            for k in self.keywords:
                if text.lower() == k.lower():
                    return k
            num = _number(text)
            if num is not None:
                return num
        elif isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        unit = f" ({self.unit})" if self.unit else ""
        words = " or ".join(repr(k) for k in self.keywords)
        raise ParameterError(f"{where}: expected a number{unit} or {words}, got {value!r}")

    def validate(self, value, source: str = ""):
        """Convert ``value`` and check a number is finite and in range.

        Parameters
        ----------
        value : float, int or str
            A number, a number's text or a keyword.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        float or str

        Raises
        ------
        ParameterError
            Not a number or keyword, not finite, or out of range.

        Examples
        --------
        >>> NumberOr("auto", range=(0.0, 1.0)).validate("0.5")
        0.5
        >>> NumberOr("auto", range=(0.0, 1.0)).validate("nan")
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: Parameter: nan is not a finite number
        """
        v = self.convert(value, source)
        if isinstance(v, float):
            where = self._where(source)
            if not math.isfinite(v):
                raise ParameterError(f"{where}: {v!r} is not a finite number")
            self._check_range(v, where)
        return v


@dataclass(eq=False)
class MapOrNumber(Parameter):
    """A raster path or a number, read as a Field by ``self.readparameter(name, like)``.

    The value is kept as given (a float, or a path string; ``keywords`` are further legal
    words such as ``"catani"``, and ``""`` means "not given" when it is the default).
    ``range`` bounds the number, and every value of a raster when it is read.

    Parameters
    ----------
    default : float or str
        A number, a raster path, a keyword or ``""``.
    unit, range, help
        As for :class:`Parameter`.
    keywords : tuple of str
        Words accepted besides numbers and paths; the model interprets them.
    choices, dist, name
        As for :class:`Parameter` (``choices`` and ``dist`` are not used).

    Examples
    --------
    >>> from maplang import MapOrNumber, StaticModel
    >>> class M(StaticModel):
    ...     depth = MapOrNumber(2.0, unit="m", range=(0.0, None), help="soil depth")
    >>> m = M()
    >>> m.depth = "1.5"
    >>> m.depth
    1.5
    >>> m.depth = "depth.tif"
    >>> m.depth
    'depth.tif'
    """

    keywords: tuple = ()
    form = "raster|number"

    def _init_type(self):
        if isinstance(self.default, bool) or not isinstance(self.default, int | float | str):
            raise TypeError(
                f"MapOrNumber default must be a number or a string, got {self.default!r}"
            )
        self.type = object
        self.keywords = tuple(self.keywords)
        if self.range is not None:
            self.range = tuple(self.range)

    def describe_range(self) -> str:
        """The form as ``--help`` shows it, e.g. ``raster|number|catani in [0, inf)``.

        Returns
        -------
        str

        Examples
        --------
        >>> MapOrNumber(1.0, range=(0.0, None), keywords=("catani",)).describe_range()
        'raster|number|catani in [0, inf)'
        """
        kw = "".join(f"|{k}" for k in self.keywords)
        rng = Parameter.describe_range(self)
        return self.form + kw + (f" in {rng}" if rng else "")

    def convert(self, value, source: str = ""):
        """``value`` as a float (a number or a number's text) or as a path string.

        Parameters
        ----------
        value : float, int, str or os.PathLike
            A number, a raster path or a keyword.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        float or str
            The number, or the stripped text (a path or keyword).

        Raises
        ------
        ParameterError
            Neither a number nor a string/path.

        Examples
        --------
        >>> p = MapOrNumber(1.0)
        >>> p.convert(" 2.5 "), p.convert("soil.tif"), p.convert(3)
        (2.5, 'soil.tif', 3.0)
        """
        where = self._where(source)
        if isinstance(value, os.PathLike):
            value = os.fspath(value)
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise ParameterError(f"{where}: expected a raster path or a number, got {value!r}")
        if isinstance(value, str):
            text = value.strip()
            num = _number(text)
            if num is None:
                return text
            value = num
        return float(value)

    def validate(self, value, source: str = ""):
        """Convert ``value``; a number must be finite and in range, ``""`` needs a ``""`` default.

        A raster's values are checked when it is read (:meth:`field`).

        Parameters
        ----------
        value : float, int, str or os.PathLike
            A number, a raster path or a keyword.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        float or str

        Raises
        ------
        ParameterError
            Wrong type, a number not finite or out of range, or ``""`` for a required value.

        Examples
        --------
        >>> MapOrNumber(1.0, range=(0.0, None)).validate("-2")
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: Parameter: -2.0 is outside the allowed \
range [0, inf)
        """
        v = self.convert(value, source)
        where = self._where(source)
        if isinstance(v, float):
            if not math.isfinite(v):
                raise ParameterError(f"{where}: {v!r} is not a finite number")
            self._check_range(v, where)
        elif v == "" and self.default != "":
            raise ParameterError(f"{where}: give a raster path or a number")
        return v

    def field(self, model, value, like):
        """``value`` as a Field on ``like``'s grid; called by ``model.readparameter(name, like)``.

        Parameters
        ----------
        model : ModelBase
            The model; a path is read with ``model.readmap`` (its input folders, its CRS).
        value : float or str
            The parameter's value.
        like : Field
            Gives the grid a number fills and a raster must match.

        Returns
        -------
        Field or None
            The raster, or the number filling ``like``'s grid; None for ``""`` or a keyword.

        Raises
        ------
        ParameterError
            No such raster file, or a raster value outside ``range``.
        GridMismatchError
            The raster's grid differs from ``like``'s.

        Examples
        --------
        >>> from maplang import Field, Grid, StaticModel
        >>> class M(StaticModel):
        ...     depth = MapOrNumber(2.0, unit="m", range=(0.0, None))
        >>> like = Field.full(0.0, Grid.from_origin(0, 20, 10, (2, 2), crs="EPSG:32643"))
        >>> M().readparameter("depth", like).values.tolist()
        [[2.0, 2.0], [2.0, 2.0]]
        """
        import numpy as np

        from ..field import Field

        where = self._where("")
        if isinstance(value, float):
            return Field.full(value, like)
        if value == "" or value in self.keywords:
            return None
        try:
            f = model.readmap(value)
        except FileNotFoundError as exc:
            raise ParameterError(f"{where}: {exc}") from None
        like.grid.check_same(f.grid, f"{where} ({value}) and the model's grid")
        if self.range is not None:
            v = f.values[~f.mask]
            if v.size:
                lo, hi = float(np.min(v)), float(np.max(v))
                self._check_range(lo, where, f"raster {value} (minimum {lo:.4g})")
                self._check_range(hi, where, f"raster {value} (maximum {hi:.4g})")
        return f


@dataclass(eq=False)
class Points(Parameter):
    """Named points in map coordinates (the model's CRS), e.g. time-series gauges.

    On ``--set``: ``"D:x:y;R:x:y"`` (a bare ``x:y`` is named by its position, 1, 2, ...); in a
    case file also a table ``{ D = [x, y], R = [x, y] }`` or an array ``[[x, y], ...]``. The
    value is a tuple of ``(name, x, y)``; ``self.readparameter(name, like)`` checks that every
    point lies on ``like``'s grid.

    Parameters
    ----------
    default : str, dict or list
        The points (any of the forms above); ``""`` for none.
    unit, help, name
        As for :class:`Parameter`.
    range, choices, dist
        Refused (TypeError).

    Examples
    --------
    >>> from maplang import Points, StaticModel
    >>> class M(StaticModel):
    ...     gauges = Points("", help="time-series points")
    >>> m = M()
    >>> m.gauges = "D:105.0:95.0;R:5:5"
    >>> m.gauges
    (('D', 105.0, 95.0), ('R', 5.0, 5.0))
    >>> m.gauges = {"top": [1, 2]}
    >>> m.gauges
    (('top', 1.0, 2.0),)
    """

    form = "name:x:y;..."

    def _init_type(self):
        self.type = tuple
        if self.range is not None or self.choices is not None or self.dist is not None:
            raise TypeError("Points takes no range=, choices= or dist=")

    def describe_range(self) -> str:
        """The form as ``--help`` shows it.

        Returns
        -------
        str
            ``"name:x:y;..."``.

        Examples
        --------
        >>> Points("").describe_range()
        'name:x:y;...'
        """
        return self.form

    def convert(self, value, source: str = ""):
        """``value`` as a tuple of ``(name, x, y)``.

        Parameters
        ----------
        value : str, dict, list or tuple
            ``"D:x:y;R:x:y"`` (a bare ``x:y`` is named by its position), ``{name: [x, y]}``
            or ``[[x, y], [name, x, y], ...]``.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        tuple of (str, float, float)

        Raises
        ------
        ParameterError
            A malformed item, a coordinate that is not a finite number, or a repeated name.

        Examples
        --------
        >>> Points("").convert("1:2; top:3:4")
        (('1', 1.0, 2.0), ('top', 3.0, 4.0))
        >>> Points("").convert("A:1:2;A:3:4")
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: Parameter: point names must be unique, \
repeated: ['A']
        """
        where = self._where(source)
        items = []
        if isinstance(value, str):
            for n, item in enumerate(filter(None, (t.strip() for t in value.split(";"))), 1):
                parts = [p.strip() for p in item.split(":")]
                if len(parts) == 2:
                    parts.insert(0, str(n))
                if len(parts) != 3 or not parts[0]:
                    raise ParameterError(f"{where}: expected 'name:x:y', got {item!r}")
                items.append(parts)
        elif isinstance(value, dict):
            items = [[k, *(v if isinstance(v, list | tuple) else [v])] for k, v in value.items()]
        elif isinstance(value, list | tuple):
            for n, v in enumerate(value, 1):
                v = list(v) if isinstance(v, list | tuple) else [v]
                items.append(v if len(v) == 3 else [str(n), *v])
        else:
            raise ParameterError(f"{where}: expected points 'name:x:y;...', got {value!r}")
        out = []
        for item in items:
            if len(item) != 3:
                raise ParameterError(f"{where}: point {item[0]!r} needs two coordinates x, y")
            name, x, y = item
            try:
                x, y = float(x), float(y)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"{where}: point {name!r}: coordinates must be numbers, got {x!r}, {y!r}"
                ) from None
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ParameterError(f"{where}: point {name!r}: coordinates must be finite")
            out.append((str(name), x, y))
        names = [p[0] for p in out]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ParameterError(f"{where}: point names must be unique, repeated: {dup}")
        return tuple(out)

    def validate(self, value, source: str = ""):
        """The points of ``value`` (see :meth:`convert`); the grid is checked by :meth:`field`.

        Parameters
        ----------
        value : str, dict, list or tuple
            The points.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        tuple of (str, float, float)

        Raises
        ------
        ParameterError
            As :meth:`convert`.

        Examples
        --------
        >>> Points("").validate({"D": [105.0, 95.0]})
        (('D', 105.0, 95.0),)
        """
        return self.convert(value, source)

    def field(self, model, value, like):
        """``value`` checked to lie on ``like``'s grid; called by ``model.readparameter``.

        Parameters
        ----------
        model : ModelBase
            The model (unused; the signature is :meth:`MapOrNumber.field`'s).
        value : tuple of (str, float, float)
            The points.
        like : Field or Grid
            The grid the points must lie on (west <= x < east, south < y <= north).

        Returns
        -------
        tuple of (str, float, float)
            ``value`` unchanged.

        Raises
        ------
        ParameterError
            A point lies outside the grid (the message names it and gives the bounds).

        Examples
        --------
        >>> from maplang import Grid
        >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 4))  # x 0..40, y 0..30
        >>> Points("").field(None, (("D", 15.0, 25.0),), g)
        (('D', 15.0, 25.0),)
        >>> Points("").field(None, (("R", 45.0, 5.0),), g)
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: Parameter: point 'R' (45, 5) lies outside \
the grid (x 0..40, y 0..30)
        """
        grid = like.grid if hasattr(like, "grid") else like
        where = self._where("")
        w, s, e, n = grid.bounds
        for name, x, y in value:
            if not (w <= x < e and s < y <= n):
                raise ParameterError(
                    f"{where}: point {name!r} ({x:g}, {y:g}) lies outside the grid "
                    f"(x {w:g}..{e:g}, y {s:g}..{n:g})"
                )
        return value


@dataclass(eq=False)
class List(Parameter):
    """A list of numbers or strings: ``List[float]((50.0, 100.0), unit="mm/day")``.

    A TOML array in a case file, a comma-separated list on ``--set``. ``range`` bounds every
    element; ``min_items`` the length. The value is a tuple.

    Parameters
    ----------
    default : tuple or list
        The elements.
    item : {float, int, str}
        The element type, given by subscripting (``List[float]``).
    min_items : int
        Fewest elements allowed.
    unit, range, choices, help, name
        As for :class:`Parameter`, applied to every element.
    dist
        Refused (TypeError).

    Examples
    --------
    >>> from maplang import List, StaticModel
    >>> class M(StaticModel):
    ...     bounds = List[float]((50.0, 100.0), unit="mm/day", range=(0.0, None))
    >>> m = M()
    >>> m.bounds = "10, 20,40"
    >>> m.bounds
    (10.0, 20.0, 40.0)
    >>> m.bounds = [1, 2]
    >>> m.bounds
    (1.0, 2.0)
    """

    item: type = float
    min_items: int = 0

    def __class_getitem__(cls, item):
        if item not in (float, int, str):
            raise TypeError(f"List[{item!r}]: the element type must be float, int or str")
        import functools

        return functools.partial(cls, item=item)

    def _init_type(self):
        self.type = tuple
        if self.range is not None:
            self.range = tuple(self.range)
        self._elem = Parameter(self.item(), unit=self.unit)
        self._elem.range = self.range
        if self.dist is not None:
            raise TypeError("List takes no dist=")

    def describe_range(self) -> str:
        """The form as ``--help`` shows it, e.g. ``list of number in [0, inf)``.

        Returns
        -------
        str

        Examples
        --------
        >>> List[int]((1,)).describe_range()
        'list of integer'
        """
        rng = Parameter.describe_range(self)
        return f"list of {_TYPES[self.item]}" + (f" in {rng}" if rng else "")

    def convert(self, value, source: str = ""):
        """``value`` as a tuple of the element type, each element range-checked.

        Parameters
        ----------
        value : str, list or tuple
            A comma-separated list (``""`` is empty) or a sequence.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        tuple

        Raises
        ------
        ParameterError
            Not a list, or an element of the wrong type or out of range (named ``name[]``).

        Examples
        --------
        >>> List[float](()).convert("1, 2.5")
        (1.0, 2.5)
        >>> List[str](()).convert(["a", "b"])
        ('a', 'b')
        """
        where = self._where(source)
        if isinstance(value, str):
            value = [t.strip() for t in value.split(",")] if value.strip() else []
        if not isinstance(value, list | tuple):
            raise ParameterError(f"{where}: expected a list of {_TYPES[self.item]}s, got {value!r}")
        self._elem.name = f"{self.name}[]"
        return tuple(self._elem.validate(v, source) for v in value)

    def validate(self, value, source: str = ""):
        """Convert ``value`` and check its length (``min_items``) and ``choices``.

        Parameters
        ----------
        value : str, list or tuple
            The list.
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        tuple

        Raises
        ------
        ParameterError
            As :meth:`convert`, too few elements, or an element not among ``choices``.

        Examples
        --------
        >>> List[int]((1,), min_items=1).validate("")
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: Parameter: needs at least 1 values, got 0
        """
        v = self.convert(value, source)
        if len(v) < self.min_items:
            raise ParameterError(
                f"{self._where(source)}: needs at least {self.min_items} values, got {len(v)}"
            )
        if self.choices is not None:
            bad = [x for x in v if x not in self.choices]
            if bad:
                raise ParameterError(f"{self._where(source)}: {bad!r} not among {self.choices}")
        return v


@dataclass(eq=False)
class Path(Parameter):
    """A file or folder path that must exist when the run starts (``must_exist``).

    ``kind`` is ``"file"``, ``"dir"`` or ``"any"``. ``""`` means "not given" when it is the
    default. A relative path is relative to the current directory (not a Monte Carlo sample
    folder: give per-sample inputs as a plain ``Parameter``). (Import it as
    ``maplang.framework.Path``; it is left out of ``from maplang import *`` so as not to shadow
    :class:`pathlib.Path`.)

    Parameters
    ----------
    default : str
        The path, or ``""`` for "not given".
    must_exist : bool
        Check that the path exists (at assignment, and for the default when the run starts).
    kind : {"file", "dir", "any"}
        What must exist.
    unit, range, choices, help, dist, name
        As for :class:`Parameter` (only ``help`` is of use).

    Examples
    --------
    >>> from maplang import StaticModel
    >>> from maplang.framework import Path
    >>> class M(StaticModel):
    ...     table = Path("", help="soil table (TOML)")
    >>> M().table = "no/such/file.toml"
    Traceback (most recent call last):
    ...
    maplang.framework.parameters.ParameterError: parameter 'table' (assignment): no such file: \
no/such/file.toml
    """

    must_exist: bool = True
    kind: str = "file"

    def _init_type(self):
        if not isinstance(self.default, str):
            raise TypeError(f"Path default must be a string, got {self.default!r}")
        if self.kind not in ("file", "dir", "any"):
            raise TypeError(f"Path kind must be 'file', 'dir' or 'any', got {self.kind!r}")
        self.type = str

    def describe_range(self) -> str:
        """The form as ``--help`` shows it, e.g. ``existing file or ''``.

        Returns
        -------
        str

        Examples
        --------
        >>> Path("", kind="dir").describe_range()
        "existing folder or ''"
        """
        what = {"file": "file", "dir": "folder", "any": "path"}[self.kind]
        text = f"existing {what}" if self.must_exist else what
        return text + (" or ''" if self.default == "" else "")

    def validate(self, value, source: str = ""):
        """Convert ``value`` to a string and check it exists (the default only at run start).

        Parameters
        ----------
        value : str or os.PathLike
            The path.
        source : str
            Where the value came from; ``"default"`` defers the check to :meth:`check_run`.

        Returns
        -------
        str

        Raises
        ------
        ParameterError
            Not a string, or (``must_exist``) no such file or folder.

        Examples
        --------
        >>> import tempfile
        >>> folder = tempfile.mkdtemp()
        >>> Path("", kind="dir").validate(folder) == folder
        True
        """
        v = self.convert(value, source)
        if source != "default":  # the default is checked when the run starts
            self.check_run(v, source)
        return v

    def check_run(self, value, source: str = "") -> None:
        """Raise ParameterError when the path must exist and does not.

        Parameters
        ----------
        value : str
            The path (``""``: not given, legal when the default is ``""``).
        source : str
            Where the value came from, for error messages.

        Returns
        -------
        None

        Raises
        ------
        ParameterError
            ``must_exist`` and no such file/folder, or ``""`` for a required path.

        Examples
        --------
        >>> Path("zones.toml").check_run("zones.toml", "default")
        Traceback (most recent call last):
        ...
        maplang.framework.parameters.ParameterError: Parameter (default): no such file: zones.toml
        """
        if not self.must_exist or value == "" and self.default == "":
            return
        where = self._where(source)
        if value == "":
            raise ParameterError(f"{where}: give a path")
        ok = {"file": os.path.isfile, "dir": os.path.isdir, "any": os.path.exists}[self.kind]
        if not ok(value):
            what = {"file": "file", "dir": "folder", "any": "file or folder"}[self.kind]
            raise ParameterError(f"{where}: no such {what}: {value}")


def check_run_parameters(model) -> None:
    """Run-time checks of every declared parameter (e.g. that a :class:`Path` exists).

    Parameters
    ----------
    model : object
        A model instance.

    Returns
    -------
    None

    Raises
    ------
    ParameterError
        A parameter's run-time check fails.

    Examples
    --------
    >>> class M:
    ...     xi = Parameter(250.0, range=(0.0, None))
    ...     scheme = Parameter("fv", choices=("fv", "massmov2d"))
    >>> check_run_parameters(M()) is None
    True
    """
    for name, p in parameters_of(type(model)).items():
        source = "default" if name not in model.__dict__ else ""
        p.check_run(getattr(model, name), source)


def parameters_of(cls) -> dict[str, Parameter]:
    """The Parameters declared on a model class (and its bases), in declaration order.

    Parameters
    ----------
    cls : type
        A model class.

    Returns
    -------
    dict
        ``{name: Parameter}``; a subclass's declaration replaces its base's.

    Examples
    --------
    >>> class M:
    ...     xi = Parameter(250.0, range=(0.0, None))
    ...     scheme = Parameter("fv", choices=("fv", "massmov2d"))
    >>> list(parameters_of(M))
    ['xi', 'scheme']
    """
    out: dict[str, Parameter] = {}
    for klass in reversed(cls.__mro__):
        for name, attr in vars(klass).items():
            if isinstance(attr, Parameter):
                out.pop(name, None)
                out[name] = attr
    return out


def unknown_parameter(name: str, known, source: str) -> ParameterError:
    """The error for a parameter name the model does not declare, with a close match if any.

    Parameters
    ----------
    name : str
        The unknown name.
    known : iterable of str
        The declared names.
    source : str
        Where the name came from (``"--set"``, a case file).

    Returns
    -------
    ParameterError
        Not raised: the caller raises it.

    Examples
    --------
    >>> print(unknown_parameter("sceme", ["xi", "scheme"], "--set"))
    unknown parameter 'sceme' in --set (did you mean 'scheme'?); known: xi, scheme
    """
    hint = difflib.get_close_matches(name, list(known), n=1)
    did = f" (did you mean '{hint[0]}'?)" if hint else ""
    listing = ", ".join(known) if known else "none (the model declares no Parameter)"
    return ParameterError(f"unknown parameter '{name}' in {source}{did}; known: {listing}")


def apply_parameters(model, values: dict, source: str) -> dict:
    """Validate ``values`` (name -> value) against the model's Parameters and set them.

    ``source`` names where the values came from (e.g. ``"--set"``, ``"case.toml"``) for error
    messages. Returns the converted values.

    Parameters
    ----------
    model : object
        A model instance; the values are set on it.
    values : dict
        ``{name: value}``.
    source : str
        Where the values came from.

    Returns
    -------
    dict
        ``{name: converted value}``.

    Raises
    ------
    ParameterError
        An unknown name or an invalid value (nothing is set then).

    Examples
    --------
    >>> class M:
    ...     xi = Parameter(250.0, range=(0.0, None))
    ...     scheme = Parameter("fv", choices=("fv", "massmov2d"))
    >>> m = M()
    >>> apply_parameters(m, {"xi": "300"}, "--set"), m.xi
    ({'xi': 300.0}, 300.0)
    """
    params = parameters_of(type(model))
    converted = {}
    for name, value in values.items():
        if name not in params:
            raise unknown_parameter(name, params, source)
        converted[name] = params[name].validate(value, source)
    for name, value in converted.items():
        model.__dict__[name] = value
    return converted


def resolved_values(model) -> dict:
    """Current value of every declared parameter of ``model`` (name -> value).

    Parameters
    ----------
    model : object
        A model instance.

    Returns
    -------
    dict
        ``{name: value}`` in declaration order.

    Examples
    --------
    >>> class M:
    ...     xi = Parameter(250.0, range=(0.0, None))
    ...     scheme = Parameter("fv", choices=("fv", "massmov2d"))
    >>> resolved_values(M())
    {'xi': 250.0, 'scheme': 'fv'}
    """
    return {name: getattr(model, name) for name in parameters_of(type(model))}


def parse_assignments(items, source: str = "--set") -> dict:
    """``["a=1", "b=x"]`` -> ``{"a": "1", "b": "x"}``; ParameterError on a missing ``=``.

    Parameters
    ----------
    items : list of str or None
        ``NAME=VALUE`` strings.
    source : str
        Option name for error messages.

    Returns
    -------
    dict
        ``{name: value text}``.

    Examples
    --------
    >>> parse_assignments(["a=1", "b=x"])
    {'a': '1', 'b': 'x'}
    >>> parse_assignments(["a"])
    Traceback (most recent call last):
    ...
    maplang.framework.parameters.ParameterError: --set 'a': expected NAME=VALUE
    """
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"{source} {item!r}: expected NAME=VALUE")
        out[name] = value
    return out
