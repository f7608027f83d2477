"""Streaming statistics of per-sample Fields over a Monte Carlo run (``postmcloop`` helpers).

A :class:`FieldStats` folds one Field per sample into running per-cell aggregates, so the
samples never sit in memory together (memory is a few grids, plus ``nbins + 2`` small counters
per cell when percentiles are asked for):

* count ``n`` of samples with a value in the cell (MV samples are skipped cell by cell),
* mean and variance by Welford's update: ``d = x - mean; mean += d / n; m2 += d * (x - mean)``;
  ``variance = m2 / (n - ddof)`` (``ddof=1``, the sample variance, as PCRaster's ``variance``),
* minimum and maximum (exact),
* exceedance probability ``P(X > t) = #{x > t} / n`` for each threshold ``t``,
* class probabilities ``P(e_j <= X < e_{j+1}) = #{...} / n`` for bin edges ``e`` (the last
  class includes its upper edge; values outside all classes count in ``n`` only, so the
  probabilities then sum to less than 1),
* percentiles from a per-cell histogram of ``nbins`` equal bins on ``range=(lo, hi)`` plus an
  underflow bin ``[min, lo)`` and an overflow bin ``(hi, max]``: the ``k``-th order statistic is
  placed inside its bin as if the bin's ``c`` values sat at the centres of ``c`` equal
  sub-intervals, and percentiles interpolate linearly between order statistics (NumPy's
  default ``linear`` method). The error is at most one bin width inside ``range`` (exact at
  0 and 100, which are the min and max); outside ``range`` it is bounded by the under/overflow
  bin.

Results are scalar Fields with MV where no sample had a value (``variance``: fewer than
``ddof + 1``). Samples are folded in sample-number order by the framework, so the float
results are bit-identical whatever executor ran the samples.

For a boolean Field (e.g. ``hmax > 0.1``) the mean is the probability that the cell is true;
:meth:`FieldStats.report` then writes only ``<name>_prob``.
"""

from __future__ import annotations

import json

import numpy as np
from numba import njit

from ..field import Field, ValueScale, as_scale
from ..grid import Grid

__all__ = ["FieldStats", "StatsConfig"]


# ---------------------------------------------------------------------------------------------
# kernels (flat 1-D views of the per-cell state)
# ---------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _fold_moments(x, n, mean, m2, lo, hi):
    for i in range(x.size):
        v = x[i]
        if v != v:  # MV (NaN)
            continue
        k = n[i] + 1
        n[i] = k
        d = v - mean[i]
        mean[i] += d / k
        m2[i] += d * (v - mean[i])
        if k == 1:
            lo[i] = v
            hi[i] = v
        else:
            if v < lo[i]:
                lo[i] = v
            if v > hi[i]:
                hi[i] = v


@njit(cache=True)
def _fold_exceed(x, thresholds, counts):
    for i in range(x.size):
        v = x[i]
        if v != v:
            continue
        for j in range(thresholds.size):
            if v > thresholds[j]:
                counts[j, i] += 1


@njit(cache=True)
def _fold_classes(x, edges, counts):
    k = edges.size - 1
    for i in range(x.size):
        v = x[i]
        if v != v or v < edges[0] or v > edges[k]:
            continue
        j = np.searchsorted(edges, v, side="right") - 1
        if j >= k:  # v == last edge: last class is closed
            j = k - 1
        counts[j, i] += 1


@njit(cache=True, error_model="numpy")
def _fold_hist(x, lo, hi, hist):
    nb = hist.shape[1] - 2
    width = (hi - lo) / nb
    for i in range(x.size):
        v = x[i]
        if v != v:
            continue
        if v < lo:
            b = 0
        elif v > hi:
            b = nb + 1
        else:
            b = 1 + int((v - lo) / width)
            if b > nb:  # v == hi
                b = nb
        hist[i, b] += 1


@njit(cache=True, error_model="numpy")
def _order_stat(h, k, n, lo, hi, vmin, vmax):
    """Estimate of the k-th (0-based) order statistic of one cell from its histogram row."""
    if k <= 0:
        return vmin
    if k >= n - 1:
        return vmax
    nb = h.size - 2
    width = (hi - lo) / nb
    cum = 0
    for b in range(h.size):
        c = h[b]
        if k < cum + c:
            if b == 0:
                a, w = vmin, lo - vmin
            elif b == nb + 1:
                a, w = hi, vmax - hi
            else:
                a, w = lo + (b - 1) * width, width
            v = a + (k - cum + 0.5) / c * w
            return min(max(v, vmin), vmax)
        cum += c
    return vmax


@njit(cache=True, error_model="numpy")
def _percentile(hist, n, lo, hi, vmin, vmax, p, out):
    for i in range(n.size):
        m = n[i]
        if m == 0:
            out[i] = np.nan
            continue
        r = p / 100.0 * (m - 1)
        k0 = int(np.floor(r))
        frac = r - k0
        a = _order_stat(hist[i], k0, m, lo, hi, vmin[i], vmax[i])
        if frac > 0.0:
            b = _order_stat(hist[i], k0 + 1, m, lo, hi, vmin[i], vmax[i])
            out[i] = a + (b - a) * frac
        else:
            out[i] = a


# ---------------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------------
def _floats(values, what, name):
    try:
        arr = np.asarray([float(v) for v in values], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"collect('{name}'): {what} must be numbers, got {values!r}") from None
    if not np.isfinite(arr).all():
        raise ValueError(f"collect('{name}'): {what} must be finite, got {values!r}")
    return arr


class StatsConfig:
    """What to aggregate for one collected variable (see :meth:`MonteCarloModel.collect`).

    Parameters
    ----------
    name : str
        The variable's name.
    thresholds : float or sequence of float
        Values t for exceedance probabilities P(X > t).
    bins : sequence of float, optional
        At least two increasing class edges.
    percentiles : float or sequence of float
        Percentiles in [0, 100].
    range : tuple of float, optional
        ``(lo, hi)`` of the percentile histogram; required with ``percentiles``.
    nbins : int
        Histogram bins in ``range``.

    Raises
    ------
    ValueError
        A non-finite value, decreasing bins, a percentile outside [0, 100], or percentiles
        without a valid ``range``; the message names the variable.

    Examples
    --------
    >>> StatsConfig("h", thresholds=0.1).as_dict()["thresholds"]
    [0.1]
    >>> StatsConfig("h", percentiles=[50])
    Traceback (most recent call last):
    ...
    ValueError: collect('h'): percentiles need range=(lo, hi) for the histogram (values outside \
it fall in under/overflow bins)
    """

    def __init__(self, name, thresholds=(), bins=None, percentiles=(), range=None, nbins=100):
        self.name = name
        if np.isscalar(thresholds):
            thresholds = (thresholds,)
        self.thresholds = tuple(_floats(thresholds, "thresholds", name).tolist())
        self.bins = None
        if bins is not None:
            edges = _floats(bins, "bins (class edges)", name)
            if edges.size < 2 or not (np.diff(edges) > 0).all():
                raise ValueError(
                    f"collect('{name}'): bins must be at least two increasing class edges, "
                    f"got {bins!r}"
                )
            self.bins = tuple(edges.tolist())
        if np.isscalar(percentiles):
            percentiles = (percentiles,)
        pct = _floats(percentiles, "percentiles", name)
        if ((pct < 0) | (pct > 100)).any():
            raise ValueError(f"collect('{name}'): percentiles must lie in [0, 100], got {pct}")
        self.percentiles = tuple(pct.tolist())
        self.range = None
        self.nbins = int(nbins)
        if self.percentiles:
            if range is None:
                raise ValueError(
                    f"collect('{name}'): percentiles need range=(lo, hi) for the histogram "
                    f"(values outside it fall in under/overflow bins)"
                )
            lo, hi = _floats(range, "range", name)
            if not lo < hi:
                raise ValueError(f"collect('{name}'): range needs lo < hi, got {range!r}")
            if self.nbins < 1:
                raise ValueError(f"collect('{name}'): nbins must be >= 1, got {nbins}")
            self.range = (float(lo), float(hi))

    def as_dict(self) -> dict:
        """The configuration as JSON-ready values (without the name).

        Returns
        -------
        dict
            ``thresholds``, ``bins``, ``percentiles``, ``range``, ``nbins``.

        Examples
        --------
        >>> StatsConfig("h", bins=[0, 1, 2]).as_dict()["bins"]
        [0.0, 1.0, 2.0]
        """
        return {
            "thresholds": list(self.thresholds),
            "bins": None if self.bins is None else list(self.bins),
            "percentiles": list(self.percentiles),
            "range": None if self.range is None else list(self.range),
            "nbins": self.nbins,
        }

    @classmethod
    def from_dict(cls, name, d) -> StatsConfig:
        """The configuration :meth:`as_dict` gave.

        Parameters
        ----------
        name : str
            The variable's name.
        d : dict
            As returned by :meth:`as_dict`.

        Returns
        -------
        StatsConfig

        Examples
        --------
        >>> c = StatsConfig("h", thresholds=[1.0], percentiles=[50], range=(0, 5))
        >>> StatsConfig.from_dict("h", c.as_dict()) == c
        True
        """
        return cls(name, d["thresholds"], d["bins"], d["percentiles"], d["range"], d["nbins"])

    def __eq__(self, other):
        return isinstance(other, StatsConfig) and self.as_dict() == other.as_dict()

    __hash__ = None


def _fmt(x: float) -> str:
    return f"{x:g}"


def as_float_array(field: Field) -> np.ndarray:
    """Flat float64 copy/view of a Field's values with MV as NaN.

    Parameters
    ----------
    field : Field
        Any value scale.

    Returns
    -------
    numpy.ndarray
        1-D float64, row-major.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Grid, nominal
    >>> g = Grid.from_origin(0, 10, 10, (1, 2))
    >>> as_float_array(nominal(Field.from_numpy(np.array([[3.0, np.nan]]), like=g)))
    array([ 3., nan])
    """
    data = field.values
    if field.scale.is_float:
        return np.ascontiguousarray(data, dtype=np.float64).reshape(-1)
    out = data.astype(np.float64)
    out[data == field.scale.mv] = np.nan
    return out.reshape(-1)


class FieldStats:
    """Running aggregates of one variable over Monte Carlo samples (see the module doc).

    Build it with the grid and value scale of the per-sample Fields, then :meth:`add` one Field
    (or a float array with NaN as MV) per sample. In a model's ``postmcloop`` use
    ``self.stats("name")``.

    Parameters
    ----------
    config : StatsConfig
        The variable's name and what to aggregate (thresholds, bins, percentiles).
    grid : Grid
    scale : ValueScale
        Of the per-sample Fields.
    max_count : int, optional
        Expected number of samples.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0, 10, 10, (1, 2))
    >>> cfg = StatsConfig("h", thresholds=[1.0], bins=[0, 2, 8], percentiles=[50], range=(0, 8))
    >>> fs = FieldStats(cfg, g)
    >>> for v in ([0.5, 2.0], [1.5, 4.0], [2.5, 6.0]):
    ...     fs.add(Field.from_numpy(np.array([v]), like=g))
    >>> fs.add(np.array([[np.nan, 8.0]]))  # a float array with NaN as MV also folds
    >>> fs.count().values
    array([[3, 4]], dtype=int32)
    >>> fs.mean().values, fs.std().values, fs.variance().values
    (array([[1.5, 5. ]]), array([[1.       , 2.5819889]]), array([[1.        , 6.66666667]]))
    >>> fs.minimum().values, fs.maximum().values
    (array([[0.5, 2. ]]), array([[2.5, 8. ]]))
    >>> fs.exceedance(1.0).values  # P(h > 1)
    array([[0.66666667, 1.        ]])
    >>> [c.values.tolist() for c in fs.class_probabilities()]  # [0, 2) and [2, 8]
    [[[0.6666666666666666, 0.0]], [[0.3333333333333333, 1.0]]]
    >>> fs.percentile(0).values, fs.percentile(100).values  # exact: the min and max
    (array([[0.5, 2. ]]), array([[2.5, 8. ]]))
    >>> sorted(fs.results())[:4]
    ['h_max', 'h_mean', 'h_min', 'h_p_0_2']
    >>> back = FieldStats.restore("h", fs.meta(), fs.state())
    >>> np.array_equal(back.mean().values, fs.mean().values), back.samples
    (True, 4)
    """

    def __init__(self, config: StatsConfig, grid: Grid, scale=ValueScale.SCALAR, max_count=None):
        self.config = config
        self.name = config.name
        self.grid = grid
        self.scale = as_scale(scale)
        size = grid.shape[0] * grid.shape[1]
        self.samples = 0  # number of Fields folded in
        self.n = np.zeros(size, dtype=np.int32)
        self._mean = np.zeros(size)
        self._m2 = np.zeros(size)
        self._min = np.full(size, np.nan)
        self._max = np.full(size, np.nan)
        self._exceed = np.zeros((len(config.thresholds), size), dtype=np.int32)
        nclass = 0 if config.bins is None else len(config.bins) - 1
        self._classes = np.zeros((nclass, size), dtype=np.int32)
        hdtype = np.uint16 if max_count is not None and max_count < 65535 else np.uint32
        nb = config.nbins + 2 if config.percentiles else 0
        self._hist = np.zeros((size if nb else 0, nb), dtype=hdtype)

    # -- folding -----------------------------------------------------------------------------
    def add(self, value) -> None:
        """Fold one sample: a Field on this grid, or a float array of the grid's shape.

        Parameters
        ----------
        value : Field or array_like
            The sample's values; NaN (or the Field's MV) is skipped cell by cell.

        Returns
        -------
        None

        Raises
        ------
        GridMismatchError
            A Field on another grid.
        ValueError
            An array of another shape.

        Examples
        --------
        See :class:`FieldStats`.
        """
        if isinstance(value, Field):
            self.grid.check_same(value.grid, f"collected '{self.name}' and earlier samples")
            x = as_float_array(value)
        else:
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != self.grid.shape:
                raise ValueError(
                    f"collected '{self.name}': array shape {arr.shape} != grid {self.grid.shape}"
                )
            x = np.ascontiguousarray(arr).reshape(-1)
        _fold_moments(x, self.n, self._mean, self._m2, self._min, self._max)
        cfg = self.config
        if cfg.thresholds:
            _fold_exceed(x, np.asarray(cfg.thresholds), self._exceed)
        if cfg.bins is not None:
            _fold_classes(x, np.asarray(cfg.bins), self._classes)
        if cfg.percentiles:
            _fold_hist(x, cfg.range[0], cfg.range[1], self._hist)
        self.samples += 1

    # -- results -----------------------------------------------------------------------------
    def _field(self, flat, valid) -> Field:
        out = np.where(valid, flat, np.nan).reshape(self.grid.shape)
        return Field(np.ascontiguousarray(out, dtype=np.float64), self.grid, ValueScale.SCALAR)

    def count(self) -> Field:
        """Number of samples with a value, per cell.

        Returns
        -------
        Field
            Nominal.

        Examples
        --------
        See :class:`FieldStats`.
        """
        return Field(self.n.reshape(self.grid.shape).copy(), self.grid, ValueScale.NOMINAL)

    def mean(self) -> Field:
        """Per-cell mean over samples (for a boolean variable: the probability of true).

        Returns
        -------
        Field
            Scalar; MV where no sample had a value.

        Examples
        --------
        See :class:`FieldStats`.
        """
        return self._field(self._mean, self.n > 0)

    def variance(self, ddof: int = 1) -> Field:
        """Per-cell variance ``m2 / (n - ddof)``.

        Parameters
        ----------
        ddof : int
            Delta degrees of freedom (1: the sample variance, as PCRaster's).

        Returns
        -------
        Field
            Scalar; MV where ``n <= ddof``.

        Examples
        --------
        See :class:`FieldStats`.
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            v = self._m2 / (self.n - ddof)
        return self._field(v, self.n > ddof)

    def std(self, ddof: int = 1) -> Field:
        """Per-cell standard deviation, ``sqrt(variance(ddof))``.

        Parameters
        ----------
        ddof : int
            Delta degrees of freedom.

        Returns
        -------
        Field
            Scalar; MV where ``n <= ddof``.

        Examples
        --------
        See :class:`FieldStats`.
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.sqrt(self._m2 / (self.n - ddof))
        return self._field(v, self.n > ddof)

    def minimum(self) -> Field:
        """Per-cell minimum over samples (exact).

        Returns
        -------
        Field
            Scalar; MV where no sample had a value.

        Examples
        --------
        See :class:`FieldStats`.
        """
        return self._field(self._min, self.n > 0)

    def maximum(self) -> Field:
        """Per-cell maximum over samples (exact).

        Returns
        -------
        Field
            Scalar; MV where no sample had a value.

        Examples
        --------
        See :class:`FieldStats`.
        """
        return self._field(self._max, self.n > 0)

    def probability(self) -> Field:
        """P(cell is true) for a boolean variable (the mean of 0/1).

        Returns
        -------
        Field
            Scalar in [0, 1].

        Raises
        ------
        TypeError
            The variable is not boolean.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid, ValueScale
        >>> g = Grid.from_origin(0, 10, 10, (1, 1))
        >>> fs = FieldStats(StatsConfig("wet"), g, ValueScale.BOOLEAN)
        >>> for v in (1, 0, 1, 1):
        ...     fs.add(np.array([[v]], dtype=float))
        >>> fs.probability().values
        array([[0.75]])
        """
        if self.scale is not ValueScale.BOOLEAN:
            raise TypeError(
                f"stats('{self.name}').probability(): the variable is {self.scale}, not "
                f"boolean; use exceedance(t) for P(X > t)"
            )
        return self.mean()

    def exceedance(self, threshold: float) -> Field:
        """P(X > threshold) per cell.

        Parameters
        ----------
        threshold : float
            One of the thresholds given to ``collect``.

        Returns
        -------
        Field
            Scalar in [0, 1]; MV where no sample had a value.

        Raises
        ------
        KeyError
            ``threshold`` was not given to ``collect``.

        Examples
        --------
        See :class:`FieldStats`.
        """
        try:
            j = self.config.thresholds.index(float(threshold))
        except ValueError:
            raise KeyError(
                f"stats('{self.name}'): no exceedance counts for threshold {threshold!r}; "
                f"collect() was given thresholds {list(self.config.thresholds)}"
            ) from None
        with np.errstate(divide="ignore", invalid="ignore"):
            p = self._exceed[j] / self.n
        return self._field(p, self.n > 0)

    def class_probabilities(self) -> list[Field]:
        """P(e_j <= X < e_j+1) per cell for each class of the ``bins`` given to collect.

        The last class includes its upper edge.

        Returns
        -------
        list of Field
            One scalar Field per class.

        Raises
        ------
        KeyError
            ``collect`` was given no bins.

        Examples
        --------
        See :class:`FieldStats`.
        """
        if self.config.bins is None:
            raise KeyError(f"stats('{self.name}'): collect() was given no bins (class edges)")
        with np.errstate(divide="ignore", invalid="ignore"):
            return [self._field(c / self.n, self.n > 0) for c in self._classes]

    def percentile(self, p: float) -> Field:
        """Histogram estimate of the ``p``-th percentile per cell (see the module doc).

        Parameters
        ----------
        p : float
            Percentile in [0, 100]; 0 and 100 are the exact minimum and maximum.

        Returns
        -------
        Field
            Scalar; MV where no sample had a value.

        Raises
        ------
        KeyError
            ``collect`` was given no percentiles.
        ValueError
            ``p`` outside [0, 100].

        Examples
        --------
        See :class:`FieldStats`.
        """
        cfg = self.config
        if not cfg.percentiles:
            raise KeyError(
                f"stats('{self.name}'): percentiles need percentiles=[...] and range=(lo, hi) "
                f"in collect()"
            )
        if not 0 <= p <= 100:
            raise ValueError(f"percentile must lie in [0, 100], got {p}")
        out = np.empty(self.n.size)
        _percentile(
            self._hist, self.n, cfg.range[0], cfg.range[1], self._min, self._max, float(p), out
        )
        return self._field(out, self.n > 0)

    def results(self) -> dict[str, Field]:
        """Every map this variable's configuration defines, keyed by output file name.

        Returns
        -------
        dict of str to Field
            ``<name>_mean``, ``_std``, ``_var``, ``_min``, ``_max``, ``_p_gt_<t>``,
            ``_p_<lo>_<hi>``, ``_pct_<p>``; only ``<name>_prob`` for a boolean variable.

        Examples
        --------
        See :class:`FieldStats`.
        """
        nm = self.name
        if self.scale is ValueScale.BOOLEAN:
            return {f"{nm}_prob": self.mean()}
        out = {
            f"{nm}_mean": self.mean(),
            f"{nm}_std": self.std(),
            f"{nm}_var": self.variance(),
            f"{nm}_min": self.minimum(),
            f"{nm}_max": self.maximum(),
        }
        for t in self.config.thresholds:
            out[f"{nm}_p_gt_{_fmt(t)}"] = self.exceedance(t)
        if self.config.bins is not None:
            edges = self.config.bins
            for j, f in enumerate(self.class_probabilities()):
                out[f"{nm}_p_{_fmt(edges[j])}_{_fmt(edges[j + 1])}"] = f
        for p in self.config.percentiles:
            out[f"{nm}_pct_{_fmt(p)}"] = self.percentile(p)
        return out

    # -- persistence (checkpoints) -------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """The running counters, for a checkpoint (not copies).

        Returns
        -------
        dict of str to numpy.ndarray

        Examples
        --------
        See :class:`FieldStats`.
        """
        return {
            "n": self.n,
            "mean": self._mean,
            "m2": self._m2,
            "min": self._min,
            "max": self._max,
            "exceed": self._exceed,
            "classes": self._classes,
            "hist": self._hist,
        }

    def meta(self) -> dict:
        """Configuration, scale, grid and sample count, JSON-ready, for a checkpoint.

        Returns
        -------
        dict

        Examples
        --------
        See :class:`FieldStats`.
        """
        g = self.grid
        return {
            "config": self.config.as_dict(),
            "scale": self.scale.value,
            "shape": list(g.shape),
            "transform": list(g.transform)[:6],
            "crs": g.crs.to_wkt() if g.crs is not None else None,
            "samples": self.samples,
        }

    @classmethod
    def restore(cls, name: str, meta: dict, arrays: dict) -> FieldStats:
        """The FieldStats a checkpoint's :meth:`meta` and :meth:`state` describe.

        Parameters
        ----------
        name : str
            The variable's name.
        meta : dict
            As :meth:`meta` gave it.
        arrays : dict
            As :meth:`state` gave it (copied).

        Returns
        -------
        FieldStats

        Examples
        --------
        See :class:`FieldStats`.
        """
        grid = Grid(tuple(meta["shape"]), meta["transform"], meta["crs"])
        obj = cls(StatsConfig.from_dict(name, meta["config"]), grid, meta["scale"])
        obj.n = arrays["n"].copy()
        obj._mean = arrays["mean"].copy()
        obj._m2 = arrays["m2"].copy()
        obj._min = arrays["min"].copy()
        obj._max = arrays["max"].copy()
        obj._exceed = arrays["exceed"].copy()
        obj._classes = arrays["classes"].copy()
        obj._hist = arrays["hist"].copy()
        obj.samples = int(meta["samples"])
        return obj

    def __repr__(self):
        return (
            f"FieldStats({self.name!r}, {self.samples} samples, {self.scale}, "
            f"{json.dumps(self.config.as_dict())})"
        )
