"""Summaries of a runout Monte Carlo: per-sample columns, normal fits and flow-path medians.

The Monte Carlo model (``models/runout_mc.py``) records one row per sample in ``samples.csv``;
these functions turn those rows into the thesis Table 4.3 shape (mean and sd of a normal fit by
``scipy.stats.norm.fit``, percentiles, the thesis's value beside it) and give the flow-path
slope and thickness that its notes on misfits use.
"""

from __future__ import annotations

import math

import numpy as np

from ..field import Field

__all__ = ["column", "flow_path_medians", "normal_summary", "summarise"]


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def column(rows: list[dict], name: str) -> np.ndarray:
    """The finite numbers of column ``name`` of ``rows`` (dicts of strings, as read from a CSV).

    Parameters
    ----------
    rows : list of dict
        One dict per sample; missing, empty, non-numeric and non-finite entries are dropped.
    name : str
        Column name.

    Returns
    -------
    numpy.ndarray
        float64, in row order.

    Examples
    --------
    >>> column([{"h": "1.5"}, {"h": ""}, {"h": "nan"}, {"x": "2"}, {"h": "3"}], "h")
    array([1.5, 3. ])
    """
    vals = [_number(r.get(name)) for r in rows]
    return np.array([v for v in vals if v is not None and math.isfinite(v)], dtype=float)


def normal_summary(v: np.ndarray) -> dict:
    """Normal fit and order statistics of a sample ``v`` (at least one value).

    ``mean`` and ``sd`` are ``scipy.stats.norm.fit`` (maximum likelihood: the population sd,
    ddof 0); ``sd_ddof1`` the sample sd (nan for one value); ``p05``, ``p50``, ``p95`` the
    linearly interpolated percentiles.

    Parameters
    ----------
    v : numpy.ndarray
        The sample, 1-D, at least one finite value.

    Returns
    -------
    dict
        ``n, mean, sd, sd_ddof1, min, max, p05, p50, p95`` as Python numbers.

    Examples
    --------
    >>> s = normal_summary(np.array([1.0, 2.0, 3.0, 4.0]))
    >>> s["mean"], round(s["sd"], 4), round(s["sd_ddof1"], 4), s["p50"]
    (2.5, 1.118, 1.291, 2.5)
    """
    from scipy import stats

    mu, sd = stats.norm.fit(v)
    return {
        "n": int(v.size),
        "mean": float(mu),
        "sd": float(sd),
        "sd_ddof1": float(v.std(ddof=1)) if v.size > 1 else float("nan"),
        "min": float(v.min()),
        "max": float(v.max()),
        "p05": float(np.percentile(v, 5)),
        "p50": float(np.percentile(v, 50)),
        "p95": float(np.percentile(v, 95)),
    }


def summarise(
    rows: list[dict], outputs, reference: dict | None = None, observed_depth_D=-1.0
) -> dict:
    """Table 4.3 of the per-sample outputs, the sampled xi and delta, and P(h_max_D >= obs).

    Parameters
    ----------
    rows : list of dict
        ``samples.csv`` rows of the successful samples.
    outputs : sequence of (column, description, unit, thesis key or None)
        The rows of the table, in order; a column without values is left out.
    reference : dict, optional
        The thesis's values ``{key: {"mean": m, "sd": s}, "p_h_D_ge_observed": p}``.
    observed_depth_D : float
        Observed deposit depth at point D (m); < 0 or None: no exceedance probability.

    Returns
    -------
    dict
        ``table`` (one dict per output: :func:`normal_summary` plus ``output, description,
        unit, thesis_mean, thesis_sd``), ``sampled_xi`` / ``sampled_delta`` (mean, sd with ddof
        1, min, max) and, with an observed depth, ``p_h_max_D_ge_observed``: the empirical share
        of samples with ``h_max_D >= observed_depth_D`` and ``1 - Phi`` of the fitted normal
        (``mu >= observed`` when the fitted sd is 0).

    Examples
    --------
    >>> rows = [{"h_max_D": "1.0", "xi": "200"}, {"h_max_D": "3.0", "xi": "300"}]
    >>> out = summarise(rows, [("h_max_D", "max depth at D", "m", None)], observed_depth_D=2.0)
    >>> out["table"][0]["mean"], out["sampled_xi"]["max"]
    (2.0, 300.0)
    >>> out["p_h_max_D_ge_observed"]["empirical"]
    0.5
    """
    from scipy import stats

    reference = reference or {}
    table = []
    for col, desc, unit, key in outputs:
        v = column(rows, col)
        if v.size == 0:
            continue
        ref = reference.get(key, {}) if key else {}
        table.append(
            {
                "output": col,
                "description": desc,
                "unit": unit,
                **normal_summary(v),
                "thesis_mean": ref.get("mean"),
                "thesis_sd": ref.get("sd"),
            }
        )
    out = {"table": table}
    for name in ("xi", "delta"):
        v = column(rows, name)
        if v.size:
            out[f"sampled_{name}"] = {
                "mean": float(v.mean()),
                "sd": float(v.std(ddof=1)) if v.size > 1 else float("nan"),
                "min": float(v.min()),
                "max": float(v.max()),
            }
    hd = column(rows, "h_max_D")
    if observed_depth_D is not None and observed_depth_D >= 0 and hd.size:
        mu, sd = stats.norm.fit(hd)
        fit = (
            float(stats.norm.sf(observed_depth_D, mu, sd))
            if sd > 0
            else float(mu >= observed_depth_D)
        )
        out["p_h_max_D_ge_observed"] = {
            "observed_depth_m": float(observed_depth_D),
            "empirical": float((hd >= observed_depth_D).mean()),
            "normal_fit": fit,
            "thesis": reference.get("p_h_D_ge_observed"),
        }
    return out


def flow_path_medians(
    dem: Field, p_reach: Field, h_max_mean: Field, zone: Field | None = None, level: float = 0.5
):
    """Median slope (deg) and median mean-maximum flow height (m) on the flow path.

    The flow path is the cells with ``p_reach >= level`` outside ``zone`` (a boolean Field, the
    deposition zone). The slope is ``atan(|grad z|)`` with central differences
    (``numpy.gradient``, one-sided at the edges and next to MV) over the cell size; MV cells
    of ``h_max_mean`` count as 0.

    Parameters
    ----------
    dem : Field
        Surface elevation (m).
    p_reach : Field
        Probability of reach per cell (0-1).
    h_max_mean : Field
        Mean over the samples of the maximum flow height (m).
    zone : Field or None
        Boolean deposition zone, left out of the path.
    level : float
        Smallest ``p_reach`` on the path.

    Returns
    -------
    tuple of float, or (None, None)
        ``(theta_deg, h_m)``; ``(None, None)`` when no cell is on the path.

    Examples
    --------
    >>> from maplang import Grid
    >>> g = Grid.from_origin(0.0, 30.0, 10.0, (3, 3))
    >>> dem = Field.from_numpy(np.array([[20.0, 10, 0]] * 3), like=g)  # 1:1 slope
    >>> p = Field.from_numpy(np.full((3, 3), 1.0), like=g)
    >>> h = Field.from_numpy(np.array([[1.0, 2, 3]] * 3), like=g)
    >>> flow_path_medians(dem, p, h)
    (45.0, 2.0)
    """
    z = dem.to_numpy(mv=np.nan).astype(float)
    gy, gx = np.gradient(z, dem.grid.cellsize)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    path = np.nan_to_num(p_reach.to_numpy(mv=np.nan)) >= level
    if zone is not None:
        path &= zone.to_numpy(mv=0) != 1
    if not path.any():
        return None, None
    theta = float(np.median(slope[path]))
    h = float(np.median(np.nan_to_num(h_max_mean.to_numpy(mv=np.nan))[path]))
    return theta, h
