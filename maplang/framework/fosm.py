"""First-order second-moment (FOSM) estimates of a collected output, and its derivatives with
respect to declared parameters.

For an output Y(p) of a model (a Field ``collect``-ed in ``dynamic()``/``initial()``, the last
call of a run counting) and independent uncertain parameters p_i with means mu_i and standard
deviations sigma_i, FOSM takes (Baecher & Christian 2003, ch. 14)

    E[Y] ~ Y(mu),    Var[Y] ~ sum_i (dY/dp_i sigma_i)^2,

with the derivative by a central difference at +- one standard deviation,
dY/dp_i sigma_i ~ (Y(mu + sigma_i e_i) - Y(mu - sigma_i e_i)) / 2, and the probability of
Y below a threshold t as Phi((t - E[Y]) / sd[Y]) (a normal Y).

Each evaluation re-runs the model once from the state ``premcloop()`` left (a deep copy of
the model, ``initial()`` and the whole time loop) with the parameters set, as a *dry* pass:
``report()`` and time series write nothing, ``collect`` keeps the Fields; inputs read in
``premcloop()`` are not read again. Call these functions
in ``postmcloop()``; the means and standard deviations default to those of the run's drawn
design (``OUT/samples.csv``).
"""

from __future__ import annotations

import copy
import csv
from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..field import Field
from .base import FrameworkError, context, run_pass
from .parameters import parameters_of

__all__ = ["FOSM", "design_moments", "evaluate", "derivative", "fosm"]


def _spec(model) -> dict:
    from .dynamic import DynamicModel

    ctx = context(model)
    if isinstance(model, DynamicModel):
        return {"kind": "dynamic", "first": ctx.first_step, "last": ctx.last_step}
    return {"kind": "static"}


def evaluate(model, output: str, values: dict | None = None) -> Field:
    """The collected ``output`` of one dry run of ``model`` with parameters set to ``values``.

    Parameters
    ----------
    model : StaticModel or DynamicModel (and MonteCarloModel)
        The model (it is copied; the copy runs).
    output : str
        Name given to ``self.collect(field, name)`` in the model.
    values : dict, optional
        Parameter name -> value, validated by the parameters' declarations.

    Returns
    -------
    Field
        The last Field collected under ``output``.

    Raises
    ------
    FrameworkError
        A name in ``values`` is not a declared parameter, or the run collected no ``output``.
    ParameterError
        A value fails its parameter's declaration.

    Examples
    --------
    >>> from maplang import Field, Grid, MonteCarloModel, Parameter, StaticModel
    >>> class Y(StaticModel, MonteCarloModel):  # Y = a b^2 on one cell
    ...     a = Parameter(2.0)
    ...     b = Parameter(3.0)
    ...     def initial(self):
    ...         g = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
    ...         self.collect(Field.full(self.a * self.b**2, g), "y")
    >>> evaluate(Y(), "y", {"a": 1.0}).values
    array([[9.]])
    """
    params = parameters_of(type(model))
    ctx0 = context(model)
    # the aggregates of the finished run are not needed by the copy
    m = copy.deepcopy(model, {id(ctx0.stats): {}})
    ctx = context(m)
    ctx.phase, ctx.in_mc, ctx.sample, ctx.dry = None, True, 0, True
    ctx.collected, ctx.scalars, ctx.rng = {}, {}, None
    ctx.sample_params = dict(values or {})
    ctx.progress = None
    for name, v in (values or {}).items():
        if name not in params:
            raise FrameworkError(f"fosm: {name!r} is not a declared parameter of the model")
        m.__dict__[name] = params[name].validate(v, "fosm")
    run_pass(m, _spec(model))
    if output not in ctx.collected:
        known = ", ".join(ctx.collected) or "none"
        raise FrameworkError(f"fosm: the model collected no {output!r}; collected: {known}")
    return ctx.collected[output][0]


def design_moments(model) -> dict[str, tuple[float, float]]:
    """Mean and standard deviation (ddof=1) of every sampled parameter over the run's design.

    Read from ``OUT/samples.csv`` (written before ``postmcloop()``); a parameter column is one
    named like a declared parameter.

    Parameters
    ----------
    model : MonteCarloModel
        The model of a Monte Carlo run (its ``out_dir`` holds ``samples.csv``).

    Returns
    -------
    dict of str to (float, float)
        Parameter -> (mean, sd); sd is 0 for a single sample.

    Raises
    ------
    FrameworkError
        No ``samples.csv`` (not called in ``postmcloop()`` of a Monte Carlo run).

    Examples
    --------
    >>> import tempfile
    >>> from maplang import Field, Grid, MonteCarloFramework, MonteCarloModel, Normal, Parameter
    >>> from maplang import StaticModel
    >>> class A(StaticModel, MonteCarloModel):
    ...     a = Parameter(2.0, dist=Normal(2.0, 0.2))
    ...     def initial(self):
    ...         self.collect(Field.full(self.a, Grid.from_origin(0, 10, 10, (1, 1))), "a")
    ...     def postmcloop(self):
    ...         self.moments = design_moments(self)
    >>> m = A()
    >>> MonteCarloFramework(m, 50, out=tempfile.mkdtemp(), quiet=True).run()
    0
    >>> mean, sd = m.moments["a"]
    >>> abs(mean - 2.0) < 0.01, abs(sd - 0.2) < 0.02
    (True, True)
    """
    path = model.out_dir / "samples.csv"
    if not path.is_file():
        raise FrameworkError(f"fosm: no {path}; call it in postmcloop() of a Monte Carlo run")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    params = parameters_of(type(model))
    out = {}
    for name in rows[0] if rows else {}:
        if name not in params:
            continue
        v = np.array([float(r[name]) for r in rows if r[name] not in ("", None)])
        out[name] = (float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0)
    return out


def derivative(
    model, output: str, parameter: str, h: float | None = None, at: dict | None = None
) -> Field:
    """Central-difference derivative of a collected output with respect to a parameter.

    dY/dp ~ (Y(p + h) - Y(p - h)) / (2 h), the other parameters at ``at`` (default: the
    model's values).

    Parameters
    ----------
    model, output
        As for :func:`evaluate`.
    parameter : str
        A declared float parameter.
    h : float, optional
        The step, in the parameter's unit; default the design's standard deviation when the
        parameter was sampled, else ``1e-3 max(|p|, 1)``.
    at : dict, optional
        Parameter values of the base point (default the model's current values).

    Returns
    -------
    Field
        dY/dp, in the output's unit per the parameter's unit.

    Raises
    ------
    FrameworkError
        ``h`` is not positive (or as :func:`evaluate`).

    Examples
    --------
    >>> from maplang import Field, Grid, MonteCarloModel, Parameter, StaticModel
    >>> class Y(StaticModel, MonteCarloModel):  # Y = a b^2 on one cell
    ...     a = Parameter(2.0)
    ...     b = Parameter(3.0)
    ...     def initial(self):
    ...         g = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
    ...         self.collect(Field.full(self.a * self.b**2, g), "y")
    >>> derivative(Y(), "y", "b", h=0.5).values  # dY/db = 2 a b, exact for a quadratic
    array([[12.]])
    """
    base = dict(at or {})
    p = float(base.get(parameter, getattr(model, parameter)))
    if h is None:
        sd = 0.0
        if (model.out_dir / "samples.csv").is_file():
            sd = design_moments(model).get(parameter, (p, 0.0))[1]
        h = sd if sd > 0 else 1e-3 * max(abs(p), 1.0)
    if not h > 0:
        raise FrameworkError(f"fosm: derivative step h must be > 0, got {h!r}")
    up = evaluate(model, output, {**base, parameter: p + h})
    dn = evaluate(model, output, {**base, parameter: p - h})
    return (up - dn) / (2.0 * h)


@dataclass
class FOSM:
    """FOSM result of :func:`fosm`.

    Parameters
    ----------
    mean : Field
        Y(mu).
    sd : Field
        sqrt(sum_i (dY/dp_i sigma_i)^2).
    terms : dict of str to Field
        Parameter -> dY/dp_i sigma_i.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Grid
    >>> g = Grid.from_origin(0, 10, 10, (1, 2))
    >>> r = FOSM(Field.from_numpy(np.array([[1.2, 0.8]]), like=g),
    ...          Field.from_numpy(np.array([[0.2, 0.0]]), like=g), {})
    >>> r.probability_below(1.0).values  # Phi(-1), and 1 where sd = 0 and mean < 1
    array([[0.15865525, 1.        ]])
    """

    mean: Field
    sd: Field
    terms: dict

    def probability_below(self, threshold: float = 1.0) -> Field:
        """P(Y < threshold) = Phi((threshold - mean) / sd), Y taken as normal.

        Parameters
        ----------
        threshold : float
            In the output's unit (1.0: a factor of safety below 1).

        Returns
        -------
        Field
            Scalar in [0, 1]; where sd = 0, 1 if mean < threshold else 0; MV where the mean
            is MV.

        Examples
        --------
        See :class:`FOSM`.
        """
        mu = self.mean.values
        sig = self.sd.values
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (threshold - mu) / np.where(sig > 0, sig, 1.0)
        p = np.where(sig > 0, stats.norm.cdf(z), (mu < threshold).astype(float))
        p = np.where(np.isnan(mu), np.nan, p)
        return Field.from_numpy(p.astype(float), like=self.mean)


def fosm(model, output: str, moments: dict | None = None) -> FOSM:
    """FOSM mean and standard deviation of collected ``output`` (see the module doc).

    Parameters
    ----------
    model, output
        As for :func:`evaluate`.
    moments : dict, optional
        Parameter -> (mean, sd); default :func:`design_moments` (the run's sampled parameters).
        Parameters with sd = 0 add nothing.

    Returns
    -------
    FOSM
        ``.mean``, ``.sd``, ``.terms`` and ``.probability_below(t)``.

    Raises
    ------
    FrameworkError
        No uncertain parameters (or as :func:`evaluate`).

    Examples
    --------
    In ``postmcloop()`` of a model that collects ``fs``::

        res = fosm(self, "fs")
        self.report(res.probability_below(1.0), "pof_fosm")
        self.report(res.sd, "fs_fosm_sd")

    With the moments given (Y = a b^2: the terms are b^2 sigma_a and 2 a b sigma_b):

    >>> from maplang import Field, Grid, MonteCarloModel, Parameter, StaticModel
    >>> class Y(StaticModel, MonteCarloModel):  # Y = a b^2 on one cell
    ...     a = Parameter(2.0)
    ...     b = Parameter(3.0)
    ...     def initial(self):
    ...         g = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
    ...         self.collect(Field.full(self.a * self.b**2, g), "y")
    >>> r = fosm(Y(), "y", {"a": (2.0, 0.2), "b": (3.0, 0.3)})
    >>> r.mean.values, r.terms["a"].values, r.terms["b"].values, r.sd.values
    (array([[18.]]), array([[1.8]]), array([[3.6]]), array([[4.02492236]]))
    """
    moments = design_moments(model) if moments is None else dict(moments)
    if not moments:
        raise FrameworkError("fosm: no uncertain parameters (give moments= or run --samples)")
    means = {k: float(m) for k, (m, _) in moments.items()}
    mean = evaluate(model, output, means)
    var = np.zeros(mean.shape)
    terms = {}
    for k, (_, sd) in moments.items():
        if not sd > 0:
            continue
        up = evaluate(model, output, {**means, k: means[k] + sd})
        dn = evaluate(model, output, {**means, k: means[k] - sd})
        g = (up.values - dn.values) / 2.0
        terms[k] = Field.from_numpy(g, like=mean)
        var += g * g
    sd_field = Field.from_numpy(np.sqrt(var), like=mean)
    return FOSM(mean, sd_field, terms)
