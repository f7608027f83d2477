"""Model parameters declared on the model class: name, default, unit, range, choices, help.

A :class:`Parameter` is a descriptor: ``self.xi`` reads the resolved value (the default, a value
from ``--config case.toml`` or ``--set xi=300``), and assigning ``self.xi = v`` validates ``v``.
The type comes from the default (bool, int, float or str); ``range=(lo, hi)`` is inclusive and
either bound may be ``None`` (unbounded); ``choices`` lists the legal values. A value that fails
raises :class:`ParameterError` naming the parameter, where the value came from and what was
expected. ``dist=`` declares the parameter uncertain in a Monte Carlo run (see
:mod:`maplang.framework.sampling`).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["Parameter", "ParameterError", "parameters_of", "apply_parameters"]


class ParameterError(InputError):
    """A parameter value is unknown, of the wrong type, out of range or not a legal choice."""


_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}
_TYPES = {bool: "boolean", int: "integer", float: "number", str: "string"}


@dataclass(eq=False)
class Parameter:
    """A model parameter declared as a class attribute (see the module doc).

    default: the value used when nothing else sets it; its type fixes the parameter's type.
    unit: unit string shown in ``--help`` (e.g. ``"m/s2"``).
    range: ``(lo, hi)`` inclusive bounds for numbers; ``None`` for an open side.
    choices: legal values (any type).
    help: one line shown in ``--help``.
    dist: a distribution (:class:`~maplang.framework.sampling.Normal`, ...) making the
    parameter uncertain in a Monte Carlo run; fixed again by an explicit ``--set``.
    """

    default: object
    unit: str | None = None
    range: tuple | None = None
    choices: tuple | None = None
    help: str = ""
    dist: object = None
    name: str = ""

    def __post_init__(self):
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
        self.validate(self.default, "default")  # a bad declaration fails at class creation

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
        if self.range is None:
            return ""
        lo, hi = self.range
        left = "(-inf" if lo is None else f"[{lo:g}"
        right = "inf)" if hi is None else f"{hi:g}]"
        return f"{left}, {right}"

    def convert(self, value, source: str = ""):
        """``value`` converted to this parameter's type (strings from ``--set`` are parsed)."""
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
        """Convert and check ``value``; return it or raise ParameterError."""
        v = self.convert(value, source)
        where = self._where(source)
        if self.type is float and not math.isfinite(v):
            raise ParameterError(f"{where}: {v!r} is not a finite number")
        if self.range is not None:
            lo, hi = self.range
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                unit = f" {self.unit}" if self.unit else ""
                raise ParameterError(
                    f"{where}: {v!r} is outside the allowed range {self.describe_range()}{unit}"
                )
        if self.choices is not None and v not in self.choices:
            legal = ", ".join(repr(c) for c in self.choices)
            raise ParameterError(f"{where}: {v!r} is not one of {legal}")
        return v


def parameters_of(cls) -> dict[str, Parameter]:
    """The Parameters declared on a model class (and its bases), in declaration order."""
    out: dict[str, Parameter] = {}
    for klass in reversed(cls.__mro__):
        for name, attr in vars(klass).items():
            if isinstance(attr, Parameter):
                out.pop(name, None)
                out[name] = attr
    return out


def unknown_parameter(name: str, known, source: str) -> ParameterError:
    hint = difflib.get_close_matches(name, list(known), n=1)
    did = f" (did you mean '{hint[0]}'?)" if hint else ""
    listing = ", ".join(known) if known else "none (the model declares no Parameter)"
    return ParameterError(f"unknown parameter '{name}' in {source}{did}; known: {listing}")


def apply_parameters(model, values: dict, source: str) -> dict:
    """Validate ``values`` (name -> value) against the model's Parameters and set them.

    ``source`` names where the values came from (e.g. ``"--set"``, ``"case.toml"``) for error
    messages. Returns the converted values.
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
    """Current value of every declared parameter of ``model`` (name -> value)."""
    return {name: getattr(model, name) for name in parameters_of(type(model))}


def parse_assignments(items, source: str = "--set") -> dict:
    """``["a=1", "b=x"]`` -> ``{"a": "1", "b": "x"}``; ParameterError on a missing ``=``."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"{source} {item!r}: expected NAME=VALUE")
        out[name] = value
    return out
