"""Latin-hypercube sampling of uncertain parameters through scipy.stats distributions.

Each uncertain parameter has a distribution; :func:`latin_hypercube` draws an ``n x d`` design
with :class:`scipy.stats.qmc.LatinHypercube` (scrambled: one point at a random position in
each of the ``n`` equal-probability strata of every dimension) seeded with ``seed``, and maps
column ``j`` through the inverse CDF (``ppf``) of distribution ``j``. The design is drawn once,
in the parent, before any sample runs, so the same seed gives the same samples whatever the
executor or number of workers. Dimensions follow the order the parameters are declared in.

Distributions (names as written in a case TOML ``[uncertain]`` table)::

    normal      mean, sd                      scipy.stats.norm(mean, sd)
    truncnormal mean, sd, min, max            scipy.stats.truncnorm((min-mean)/sd, (max-mean)/sd,
                                                                    mean, sd)
    uniform     min, max                      scipy.stats.uniform(min, max - min)
    lognormal   median, sigma  (or mu, sigma) scipy.stats.lognorm(sigma, scale=median);
                                              mu = ln(median) is the log-space mean
    triangular  min, mode, max                scipy.stats.triang((mode-min)/(max-min), min,
                                                                 max - min)

e.g. ``[uncertain]`` / ``xi = { dist = "lognormal", median = 500.0, sigma = 0.5 }``.
"""

from __future__ import annotations

import abc
import math

import numpy as np
from scipy import stats
from scipy.stats import qmc

__all__ = [
    "Distribution",
    "Normal",
    "TruncNormal",
    "Uniform",
    "LogNormal",
    "Triangular",
    "distribution_from_spec",
    "latin_hypercube",
    "sample_parameters",
]


class Distribution(abc.ABC):
    """A univariate distribution: ``ppf(u)`` maps probabilities in (0, 1) to values.

    Abstract: the subclasses (:class:`Normal`, :class:`TruncNormal`, :class:`Uniform`,
    :class:`LogNormal`, :class:`Triangular`) take the fields named in ``fields``.

    Examples
    --------
    >>> isinstance(Uniform(0.0, 1.0), Distribution)
    True
    """

    kind = ""
    fields: tuple[str, ...] = ()

    @abc.abstractmethod
    def frozen(self):
        """The frozen scipy.stats distribution.

        Returns
        -------
        scipy.stats.rv_continuous_frozen

        Examples
        --------
        >>> float(Uniform(1.0, 3.0).frozen().mean())
        2.0
        """

    def ppf(self, u):
        """Inverse CDF of ``u`` (array of probabilities in [0, 1]).

        Parameters
        ----------
        u : float or numpy.ndarray
            Probabilities.

        Returns
        -------
        float or numpy.ndarray
            Values with ``P(X <= value) = u``.

        Examples
        --------
        >>> Uniform(0.0, 2.0).ppf(np.array([0.25, 0.5]))
        array([0.5, 1. ])
        """
        return self.frozen().ppf(u)

    def spec(self) -> dict:
        """The TOML form, e.g. ``{"dist": "normal", "mean": 1.0, "sd": 0.1}``.

        Returns
        -------
        dict
            ``dist`` and the fields as floats; :func:`distribution_from_spec` inverts it.

        Examples
        --------
        >>> Uniform(0.0, 2.0).spec()
        {'dist': 'uniform', 'min': 0.0, 'max': 2.0}
        """
        return {"dist": self.kind, **{k: float(getattr(self, k)) for k in self.fields}}

    def __repr__(self):
        args = ", ".join(f"{k}={getattr(self, k)!r}" for k in self.fields)
        return f"{type(self).__name__}({args})"

    def __eq__(self, other):
        return type(self) is type(other) and self.spec() == other.spec()

    __hash__ = None


def _positive(name, value, what):
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: {what} must be a positive number, got {value!r}")
    return float(value)


def _finite(name, value, what):
    if not (isinstance(value, int | float) and not isinstance(value, bool)) or not math.isfinite(
        value
    ):
        raise ValueError(f"{name}: {what} must be a finite number, got {value!r}")
    return float(value)


class Normal(Distribution):
    """Normal distribution N(mean, sd).

    Parameters
    ----------
    mean : float
    sd : float
        > 0.

    Examples
    --------
    >>> float(Normal(2.0, 0.5).ppf(0.8413447460685429))  # mean + 1 sd
    2.5
    """

    kind, fields = "normal", ("mean", "sd")

    def __init__(self, mean, sd):
        self.mean = _finite("normal", mean, "mean")
        self.sd = _positive("normal", sd, "sd")

    def frozen(self):
        """The frozen scipy.stats distribution (see :meth:`Distribution.frozen`).

        Returns
        -------
        scipy.stats.rv_continuous_frozen

        Examples
        --------
        >>> float(Normal(2.0, 0.5).frozen().mean())
        2.0
        """
        return stats.norm(loc=self.mean, scale=self.sd)


class TruncNormal(Distribution):
    """Normal N(mean, sd) truncated to [min, max].

    Parameters
    ----------
    mean, sd : float
        Of the normal before truncation (sd > 0).
    min, max : float
        Bounds, min < max.

    Examples
    --------
    >>> bool(TruncNormal(2.0, 0.5, 0.0, 2.0).ppf(0.5) < 2.0)
    True
    """

    kind, fields = "truncnormal", ("mean", "sd", "min", "max")

    def __init__(self, mean, sd, min, max):  # noqa: A002 - the TOML field names
        self.mean = _finite("truncnormal", mean, "mean")
        self.sd = _positive("truncnormal", sd, "sd")
        self.min = _finite("truncnormal", min, "min")
        self.max = _finite("truncnormal", max, "max")
        if not self.min < self.max:
            raise ValueError(f"truncnormal: min ({min}) must be below max ({max})")

    def frozen(self):
        """The frozen scipy.stats distribution (see :meth:`Distribution.frozen`).

        Returns
        -------
        scipy.stats.rv_continuous_frozen

        Examples
        --------
        >>> float(TruncNormal(0.0, 1.0, -1.0, 1.0).frozen().mean())
        0.0
        """
        a = (self.min - self.mean) / self.sd
        b = (self.max - self.mean) / self.sd
        return stats.truncnorm(a, b, loc=self.mean, scale=self.sd)


class Uniform(Distribution):
    """Uniform distribution on [min, max].

    Parameters
    ----------
    min, max : float
        min < max.

    Examples
    --------
    >>> float(Uniform(1.0, 3.0).ppf(0.25))
    1.5
    """

    kind, fields = "uniform", ("min", "max")

    def __init__(self, min, max):  # noqa: A002
        self.min = _finite("uniform", min, "min")
        self.max = _finite("uniform", max, "max")
        if not self.min < self.max:
            raise ValueError(f"uniform: min ({min}) must be below max ({max})")

    def frozen(self):
        """The frozen scipy.stats distribution (see :meth:`Distribution.frozen`).

        Returns
        -------
        scipy.stats.rv_continuous_frozen

        Examples
        --------
        >>> float(Uniform(1.0, 3.0).frozen().mean())
        2.0
        """
        return stats.uniform(loc=self.min, scale=self.max - self.min)


class LogNormal(Distribution):
    """Log-normal: ln(X) ~ N(ln(median), sigma). Give ``median`` or ``mu`` (= ln median).

    Parameters
    ----------
    median : float, optional
        > 0.
    sigma : float
        Standard deviation of ln(X), > 0.
    mu : float, optional
        ln(median).

    Examples
    --------
    >>> float(LogNormal(median=2.0, sigma=0.3).ppf(0.5))
    2.0
    """

    kind, fields = "lognormal", ("median", "sigma")

    def __init__(self, median=None, sigma=None, mu=None):
        if (median is None) == (mu is None):
            raise ValueError("lognormal: give exactly one of median or mu (= ln median)")
        if median is None:
            median = math.exp(_finite("lognormal", mu, "mu"))
        self.median = _positive("lognormal", median, "median")
        self.sigma = _positive("lognormal", sigma, "sigma")

    def frozen(self):
        """The frozen scipy.stats distribution (see :meth:`Distribution.frozen`).

        Returns
        -------
        scipy.stats.rv_continuous_frozen

        Examples
        --------
        >>> float(LogNormal(median=2.0, sigma=0.3).frozen().median())
        2.0
        """
        return stats.lognorm(self.sigma, scale=self.median)


class Triangular(Distribution):
    """Triangular distribution on [min, max] with peak at ``mode``.

    Parameters
    ----------
    min, mode, max : float
        min <= mode <= max, min < max.

    Examples
    --------
    >>> float(Triangular(0.0, 1.0, 2.0).ppf(0.5))
    1.0
    """

    kind, fields = "triangular", ("min", "mode", "max")

    def __init__(self, min, mode, max):  # noqa: A002
        self.min = _finite("triangular", min, "min")
        self.mode = _finite("triangular", mode, "mode")
        self.max = _finite("triangular", max, "max")
        if not (self.min <= self.mode <= self.max and self.min < self.max):
            raise ValueError(f"triangular: need min <= mode <= max and min < max, got {self!r}")

    def frozen(self):
        """The frozen scipy.stats distribution (see :meth:`Distribution.frozen`).

        Returns
        -------
        scipy.stats.rv_continuous_frozen

        Examples
        --------
        >>> float(Triangular(0.0, 1.0, 2.0).frozen().mean())
        1.0
        """
        width = self.max - self.min
        return stats.triang((self.mode - self.min) / width, loc=self.min, scale=width)


_KINDS = {c.kind: c for c in (Normal, TruncNormal, Uniform, LogNormal, Triangular)}
_REQUIRED = {
    "normal": {"mean", "sd"},
    "truncnormal": {"mean", "sd", "min", "max"},
    "uniform": {"min", "max"},
    "lognormal": {"sigma"},
    "triangular": {"min", "mode", "max"},
}
_OPTIONAL = {"lognormal": {"median", "mu"}}


def distribution_from_spec(spec, name: str = "parameter") -> Distribution:
    """A Distribution from its TOML table, e.g. ``{"dist": "uniform", "min": 0, "max": 1}``.

    Parameters
    ----------
    spec : dict or Distribution
        The table (``dist`` plus the distribution's fields); a Distribution is returned as is.
    name : str
        Parameter name used in error messages.

    Returns
    -------
    Distribution

    Raises
    ------
    ValueError
        No ``dist``, an unknown one, missing or unexpected fields, or invalid values.

    Examples
    --------
    >>> distribution_from_spec({"dist": "uniform", "min": 0, "max": 1})
    Uniform(min=0.0, max=1.0)
    >>> distribution_from_spec({"dist": "normal", "mean": 1.0}, "xi")
    Traceback (most recent call last):
    ...
    ValueError: uncertain parameter 'xi' (normal): missing sd; normal takes mean, sd
    """
    if isinstance(spec, Distribution):
        return spec
    if not isinstance(spec, dict) or "dist" not in spec:
        raise ValueError(
            f"uncertain parameter '{name}': expected a table with a 'dist' key "
            f"(one of {', '.join(_KINDS)}), got {spec!r}"
        )
    kind = str(spec["dist"]).lower()
    if kind not in _KINDS:
        raise ValueError(
            f"uncertain parameter '{name}': unknown dist {spec['dist']!r}; "
            f"expected one of {', '.join(_KINDS)}"
        )
    args = {k: v for k, v in spec.items() if k != "dist"}
    allowed = _REQUIRED[kind] | _OPTIONAL.get(kind, set())
    missing = _REQUIRED[kind] - set(args)
    extra = set(args) - allowed
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(sorted(missing))}")
        if extra:
            parts.append(f"unexpected {', '.join(sorted(extra))}")
        raise ValueError(
            f"uncertain parameter '{name}' ({kind}): {'; '.join(parts)}; "
            f"{kind} takes {', '.join(sorted(allowed))}"
        )
    try:
        return _KINDS[kind](**args)
    except ValueError as exc:
        raise ValueError(f"uncertain parameter '{name}': {exc}") from None


def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """``n x d`` Latin-hypercube design in [0, 1): each column has one point per stratum
    ``[k/n, (k+1)/n)``, at a uniformly random position inside it (scipy's scrambled LHS).

    Parameters
    ----------
    n : int
        Number of samples, >= 1.
    d : int
        Number of dimensions (uncertain parameters), >= 0.
    seed : int
        Seed of the generator.

    Returns
    -------
    numpy.ndarray
        ``(n, d)`` float64 in [0, 1).

    Examples
    --------
    >>> u = latin_hypercube(4, 2, seed=1)
    >>> u.shape, sorted(int(k) for k in u[:, 0] * 4)
    ((4, 2), [0, 1, 2, 3])
    """
    if n < 1:
        raise ValueError(f"number of samples must be >= 1, got {n}")
    if d == 0:
        return np.empty((n, 0))
    engine = qmc.LatinHypercube(d, rng=np.random.default_rng(seed))
    return engine.random(n)


def sample_parameters(dists: dict, n: int, seed: int, ranges: dict | None = None) -> dict:
    """Draw ``n`` Latin-hypercube samples of each distribution in ``dists`` (name -> dist).

    Returns name -> float64 array of length ``n`` (sample k is row k-1). ``ranges`` (name ->
    Parameter) checks every drawn value against the parameter's allowed range and raises
    ValueError naming the parameter, its distribution and the offending sample.

    Parameters
    ----------
    dists : dict
        ``{name: Distribution}``.
    n : int
        Number of samples.
    seed : int
        Seed of the Latin hypercube.
    ranges : dict or None
        ``{name: Parameter}`` whose ``range`` the values must lie in.

    Returns
    -------
    dict
        ``{name: numpy.ndarray}`` of length ``n``.

    Examples
    --------
    >>> s = sample_parameters({"xi": Uniform(100.0, 300.0)}, 5, seed=1)
    >>> s["xi"].shape, bool(((s["xi"] >= 100) & (s["xi"] < 300)).all())
    ((5,), True)
    """
    names = list(dists)
    u = latin_hypercube(n, len(names), seed)
    out = {}
    for j, name in enumerate(names):
        values = np.asarray(dists[name].ppf(u[:, j]), dtype=np.float64)
        if not np.isfinite(values).all():
            k = int(np.flatnonzero(~np.isfinite(values))[0])
            raise ValueError(
                f"uncertain parameter '{name}' ({dists[name]!r}) drew {values[k]} in sample {k + 1}"
            )
        param = (ranges or {}).get(name)
        if param is not None and param.range is not None:
            lo, hi = param.range
            bad = np.zeros(n, dtype=bool)
            if lo is not None:
                bad |= values < lo
            if hi is not None:
                bad |= values > hi
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"uncertain parameter '{name}' ({dists[name]!r}) drew {values[k]:g} in "
                    f"sample {k + 1}, outside its allowed range {param.describe_range()}; "
                    f"use a truncnormal or a narrower distribution"
                )
        out[name] = values
    return out
