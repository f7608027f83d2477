"""Digital-elevation post-analysis: DEM of difference, volumes, footprint scores, path profiles.

Functions (all take and return :class:`~maplang.Field` where a map is involved; numbers are in
map units of the grid, normally metres):

* :func:`dod` — DEM of difference ``post - pre`` with a level of detection (LoD);
  :func:`lod_from_errors` for the usual propagated-error LoD.
* :func:`volumes` — eroded / deposited / net volume and areas, in total and per zone.
* :func:`thickness_stats` — count, area, min/max/mean/std and percentiles of a thickness map.
* :func:`footprint`, :func:`confusion`, :func:`confusion_map` — simulated vs observed extent:
  TP/FP/FN/TN, precision, recall, F1, critical success index and the Omega index.
* :func:`roc` — ROC curve and AUC of a probability map against an observed footprint.
* :func:`thalweg`, :func:`read_polyline`, :func:`profile`, :func:`runout` — paths (the ldd
  flow path from a start cell, or a polyline), bilinear sampling along them at about cell
  spacing, and AvaFrame-AIMEC-style runout length and maxima along the path.

Conventions: a DoD is positive where the surface rose (deposition) and negative where it fell
(erosion). MV cells are left out of every count and sum. Two maps given together must be on
the same grid; a mismatch raises :class:`~maplang.GridMismatchError` naming both arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..errors import InputError
from ..field import Field, ValueScale
from ..grid import Grid
from ..ops._checks import field_arg
from ..ops.local import abs as _abs
from ..ops.local import ifthenelse, sqrt
from ..vector import read_polyline

__all__ = [
    "Profile",
    "confusion",
    "confusion_map",
    "dod",
    "footprint",
    "lod_from_errors",
    "profile",
    "read_polyline",
    "roc",
    "runout",
    "thalweg",
    "thickness_stats",
    "volumes",
]

S, B, N, O, L = (
    ValueScale.SCALAR,
    ValueScale.BOOLEAN,
    ValueScale.NOMINAL,
    ValueScale.ORDINAL,
    ValueScale.LDD,
)


# ---------------------------------------------------------------------------------------------
# argument checks
# ---------------------------------------------------------------------------------------------
def _need(x, name: str, scales, func: str) -> Field:
    return field_arg(x, func, name, scales)


def _same(a: Field, b: Field, names: str, func: str) -> None:
    a.grid.check_same(b.grid, f"{func}: {names}")


# ---------------------------------------------------------------------------------------------
# DEM of difference and volumes
# ---------------------------------------------------------------------------------------------
def lod_from_errors(sigma_pre, sigma_post, t: float = 1.96):
    """Level of detection from the two surfaces' vertical errors (same units as the DEMs).

    ``LoD = t * sqrt(sigma_pre**2 + sigma_post**2)`` (Brasington et al. 2003; Wheaton et al.
    2010): a change smaller than LoD is not distinguishable from noise at the confidence that
    ``t`` gives (1.96 for 95 % with normal errors). The sigmas may be numbers or scalar Fields
    (spatially variable error); the result has the same kind.

    Parameters
    ----------
    sigma_pre, sigma_post : float or Field
        Vertical errors (one standard deviation) of the two surfaces.
    t : float
        Confidence factor.

    Returns
    -------
    float or Field

    Examples
    --------
    >>> round(lod_from_errors(0.3, 0.4), 6)
    0.98
    """
    if not t > 0:
        raise InputError(f"lod_from_errors: t must be > 0, got {t}")
    for name, s in (("sigma_pre", sigma_pre), ("sigma_post", sigma_post)):
        if isinstance(s, Field):
            _need(s, name, (S,), "lod_from_errors")
        elif not s >= 0:
            raise InputError(f"lod_from_errors: {name} must be >= 0, got {s}")
    if isinstance(sigma_pre, Field) or isinstance(sigma_post, Field):
        return t * sqrt(sigma_pre * sigma_pre + sigma_post * sigma_post)
    return t * math.hypot(sigma_pre, sigma_post)


def dod(post: Field, pre: Field, lod=0.0) -> Field:
    """DEM of difference ``post - pre`` (scalar, map units), zero where ``|post - pre| < lod``.

    ``lod`` (level of detection, >= 0) is a number or a scalar Field on the same grid (see
    :func:`lod_from_errors`). Changes below it are set to 0, not MV, so they count as
    "no change" in areas and footprints; MV in either surface gives MV.

    Parameters
    ----------
    post, pre : Field
        Scalar surfaces after and before the event.
    lod : float or Field
        Level of detection (>= 0).

    Returns
    -------
    Field
        Scalar DoD.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> d = dod(post, pre, lod=0.1)
    >>> d.values  # the 0.05 m change is below the level of detection
    array([[-1. ,  0. ,  1.5,  0. ]])
    """
    _need(post, "post", (S,), "dod")
    _need(pre, "pre", (S,), "dod")
    _same(post, pre, "post and pre", "dod")
    if isinstance(lod, Field):
        _need(lod, "lod", (S,), "dod")
        _same(post, lod, "post and lod", "dod")
        if (lod.values < 0).any():
            raise InputError("dod: lod Field has negative values; a level of detection is >= 0")
    elif not lod >= 0:
        raise InputError(f"dod: lod must be >= 0, got {lod}")
    d = post - pre
    if isinstance(lod, Field) or lod > 0:
        d = ifthenelse(_abs(d) < lod, 0.0, d)
    return d


def _change_summary(d: np.ndarray, cellarea: float) -> dict:
    ero = d < 0
    dep = d > 0
    eroded = float(-d[ero].sum() * cellarea)
    deposited = float(d[dep].sum() * cellarea)
    return {
        "cells": int(d.size),
        "eroded_volume": eroded,
        "deposited_volume": deposited,
        "net_volume": deposited - eroded,
        "eroded_area": float(np.count_nonzero(ero) * cellarea),
        "deposited_area": float(np.count_nonzero(dep) * cellarea),
        "max_erosion_depth": float(-d[ero].min()) if ero.any() else 0.0,
        "max_deposit_depth": float(d[dep].max()) if dep.any() else 0.0,
    }


def volumes(dod_map: Field, zones: Field | None = None, zone_ids=None) -> dict:
    """Eroded, deposited and net volumes (map units³) and areas (map units²) of a DoD.

    ``eroded_volume = -sum(d * A | d < 0)``, ``deposited_volume = sum(d * A | d > 0)``,
    ``net_volume = deposited - eroded`` with A the cell area; MV cells are skipped. Also
    ``eroded_area``, ``deposited_area``, ``max_erosion_depth``, ``max_deposit_depth`` (both
    positive) and ``cells`` (defined cells counted).

    ``zones`` (nominal or ordinal Field, same grid): the same summary per zone, under
    ``result["zones"][zone_id]``; cells whose zone is MV belong to no zone. ``zone_ids``
    restricts the zones reported; a requested zone without any cell raises ValueError, and
    so does a zones map with no zone at all.

    Returns ``{"total": {...}, "zones": {id: {...}}}`` (``zones`` empty without a zones map).

    Parameters
    ----------
    dod_map : Field
        Scalar DoD.
    zones : Field, optional
        Nominal or ordinal zones.
    zone_ids : sequence of int, optional
        Zones to report.

    Returns
    -------
    dict
        ``{"total": {...}, "zones": {id: {...}}}``.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> d = dod(post, pre, lod=0.1)
    >>> v = volumes(d)["total"]
    >>> v["eroded_volume"], v["deposited_volume"], v["net_volume"]  # m3 on 100 m2 cells
    (100.0, 150.0, 50.0)
    """
    _need(dod_map, "dod", (S,), "volumes")
    area = dod_map.grid.cellarea
    d = dod_map.values
    ok = ~np.isnan(d)
    out = {"total": _change_summary(d[ok], area), "zones": {}}
    if zones is None:
        if zone_ids is not None:
            raise InputError("volumes: zone_ids given without a zones map")
        return out
    _need(zones, "zones", (N, O), "volumes")
    _same(dod_map, zones, "dod and zones", "volumes")
    z = zones.values
    inzone = z != zones.scale.mv
    present = np.unique(z[inzone])
    if zone_ids is None:
        if present.size == 0:
            raise InputError("volumes: the zones map has no zone (every cell is MV)")
        ids = present
    else:
        ids = np.asarray(list(zone_ids), dtype=np.int64)
        missing = sorted(set(ids.tolist()) - set(present.tolist()))
        if missing:
            raise InputError(f"volumes: zone(s) {missing} have no cells in the zones map")
    sel = ok & inzone
    dz, zz = d[sel], z[sel]
    # one pass over the cells: per-zone sums through bincount on the zone's rank
    rank = np.searchsorted(present, zz)
    n = present.size
    neg, pos = dz < 0, dz > 0
    ero_v = np.bincount(rank, weights=np.where(neg, -dz, 0.0), minlength=n) * area
    dep_v = np.bincount(rank, weights=np.where(pos, dz, 0.0), minlength=n) * area
    ero_n = np.bincount(rank, weights=neg, minlength=n)
    dep_n = np.bincount(rank, weights=pos, minlength=n)
    cnt = np.bincount(rank, minlength=n)
    max_ero = np.zeros(n)
    max_dep = np.zeros(n)
    np.maximum.at(max_ero, rank[neg], -dz[neg])
    np.maximum.at(max_dep, rank[pos], dz[pos])
    for zid in ids:
        k = int(np.searchsorted(present, zid))
        out["zones"][int(zid)] = {
            "cells": int(cnt[k]),
            "eroded_volume": float(ero_v[k]),
            "deposited_volume": float(dep_v[k]),
            "net_volume": float(dep_v[k] - ero_v[k]),
            "eroded_area": float(ero_n[k] * area),
            "deposited_area": float(dep_n[k] * area),
            "max_erosion_depth": float(max_ero[k]),
            "max_deposit_depth": float(max_dep[k]),
        }
    return out


def thickness_stats(thickness: Field, where: Field | None = None, threshold=None) -> dict:
    """Statistics of a thickness (or any scalar) map over its defined cells.

    ``where`` (boolean Field) restricts the cells; ``threshold`` keeps only cells with
    ``value > threshold`` (e.g. 0 for "where there is material"). Returns ``n`` (cells),
    ``area``, ``volume`` (sum of value x cell area), ``min``, ``max``, ``mean``, ``std``
    (population, ddof = 0), ``median``, ``p05``, ``p25``, ``p75``, ``p95``; the statistics
    are NaN when no cell is selected.

    Parameters
    ----------
    thickness : Field
        Scalar.
    where : Field, optional
        Boolean selection.
    threshold : float, optional
        Keep cells with value > threshold.

    Returns
    -------
    dict

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> h = Field.from_numpy(np.array([[0.0, 1, 2, 3]]), like=g)
    >>> s = thickness_stats(h, threshold=0.0)
    >>> s["n"], s["volume"], s["mean"]
    (3, 600.0, 2.0)
    """
    _need(thickness, "thickness", (S,), "thickness_stats")
    v = thickness.values
    sel = ~np.isnan(v)
    if where is not None:
        _need(where, "where", (B,), "thickness_stats")
        _same(thickness, where, "thickness and where", "thickness_stats")
        sel &= where.values == 1
    if threshold is not None:
        sel &= v > threshold
    x = v[sel]
    area = thickness.grid.cellarea
    res = {"n": int(x.size), "area": float(x.size * area), "volume": float(x.sum() * area)}
    keys = ("min", "max", "mean", "std", "median", "p05", "p25", "p75", "p95")
    if x.size == 0:
        res.update({k: math.nan for k in keys})
        return res
    p05, p25, p50, p75, p95 = np.percentile(x, [5, 25, 50, 75, 95])
    res.update(
        min=float(x.min()),
        max=float(x.max()),
        mean=float(x.mean()),
        std=float(x.std()),
        median=float(p50),
        p05=float(p05),
        p25=float(p25),
        p75=float(p75),
        p95=float(p95),
    )
    return res


# ---------------------------------------------------------------------------------------------
# footprints: confusion matrix, Omega, ROC
# ---------------------------------------------------------------------------------------------
def footprint(field_: Field, threshold: float = 0.0, absolute: bool = True) -> Field:
    """Boolean footprint: ``|x| > threshold`` (``x > threshold`` with ``absolute=False``).

    For a DoD the absolute value makes erosion and deposition both "affected"; for a
    thickness map either form works. MV stays MV.

    Parameters
    ----------
    field_ : Field
        Scalar.
    threshold : float
    absolute : bool
        Compare ``|x|`` (default) or ``x``.

    Returns
    -------
    Field
        Boolean.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> d = dod(post, pre, lod=0.1)
    >>> footprint(d).values
    array([[1, 0, 1, 0]], dtype=uint8)
    """
    _need(field_, "field", (S,), "footprint")
    if not threshold >= 0 and absolute:
        raise InputError(f"footprint: threshold must be >= 0 with absolute=True, got {threshold}")
    return (_abs(field_) if absolute else field_) > float(threshold)


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else math.nan


def confusion(simulated: Field, observed: Field, domain: Field | None = None) -> dict:
    """Cell-by-cell comparison of a simulated and an observed footprint (boolean Fields).

    Counted over cells where both are defined (and ``domain`` is true, if given):
    TP (both true), FP (simulated only), FN (observed only), TN (neither), their areas
    (``*_area``, map units²) and the scores

    * ``precision = TP / (TP + FP)``, ``recall = TP / (TP + FN)`` (hit rate),
    * ``f1 = 2 TP / (2 TP + FP + FN)``, ``accuracy = (TP + TN) / (TP + FP + FN + TN)``,
    * ``csi = TP / (TP + FP + FN)`` (critical success index / threat score / Jaccard),
    * ``omega = (TP - FP - FN) / (TP + FP + FN)``: Omega index (Heiser et al. 2017, as used by
      Sun et al. 2021 and in landlab's MassWastingRunout calibration, Keck et al. 2024):
      Omega = alpha - beta - gamma with alpha, beta, gamma the true-positive, over-estimated
      and under-estimated areas as fractions of the union of the two footprints; 1 for a
      perfect match, -1 when they do not overlap. (landlab reports Omega + 1, in [0, 2].)

    A score whose denominator is zero is NaN. TN, and so accuracy, depend on how much of the
    map lies outside both footprints; the other scores do not.

    Parameters
    ----------
    simulated, observed : Field
        Boolean footprints.
    domain : Field, optional
        Boolean cells to count.

    Returns
    -------
    dict
        Counts, areas and scores.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> d = dod(post, pre, lod=0.1)
    >>> obs = footprint(d)
    >>> sim = Field.from_numpy(np.array([[True, False, True, True]]), like=g)
    >>> c = confusion(sim, obs)
    >>> c["TP"], c["FP"], c["FN"], c["TN"], c["f1"]
    (2, 1, 0, 1, 0.8)
    """
    _need(simulated, "simulated", (B,), "confusion")
    _need(observed, "observed", (B,), "confusion")
    _same(simulated, observed, "simulated and observed", "confusion")
    s, o = simulated.values, observed.values
    ok = (s != 255) & (o != 255)
    if domain is not None:
        _need(domain, "domain", (B,), "confusion")
        _same(simulated, domain, "simulated and domain", "confusion")
        ok &= domain.values == 1
    s1 = (s == 1) & ok
    o1 = (o == 1) & ok
    tp = int(np.count_nonzero(s1 & o1))
    fp = int(np.count_nonzero(s1 & ~o1))
    fn = int(np.count_nonzero(~s1 & o1))
    tn = int(np.count_nonzero(ok)) - tp - fp - fn
    area = simulated.grid.cellarea
    union = tp + fp + fn
    return {
        "TP": tp,
        "FP": fp,
        "FN": fn,
        "TN": tn,
        "TP_area": tp * area,
        "FP_area": fp * area,
        "FN_area": fn * area,
        "TN_area": tn * area,
        "observed_area": (tp + fn) * area,
        "simulated_area": (tp + fp) * area,
        "precision": _ratio(tp, tp + fp),
        "recall": _ratio(tp, tp + fn),
        "f1": _ratio(2 * tp, 2 * tp + fp + fn),
        "accuracy": _ratio(tp + tn, tp + fp + fn + tn),
        "csi": _ratio(tp, union),
        "omega": _ratio(tp - fp - fn, union),
    }


def confusion_map(simulated: Field, observed: Field) -> Field:
    """Nominal map of the comparison: 0 TN, 1 TP, 2 FP (simulated only), 3 FN (observed only).

    MV where either input is MV.

    Parameters
    ----------
    simulated, observed : Field
        Boolean footprints.

    Returns
    -------
    Field
        Nominal codes 0..3.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> d = dod(post, pre, lod=0.1)
    >>> obs = footprint(d)
    >>> sim = Field.from_numpy(np.array([[True, False, True, True]]), like=g)
    >>> confusion_map(sim, obs).values
    array([[1, 0, 1, 2]], dtype=int32)
    """
    _need(simulated, "simulated", (B,), "confusion_map")
    _need(observed, "observed", (B,), "confusion_map")
    _same(simulated, observed, "simulated and observed", "confusion_map")
    s, o = simulated.values, observed.values
    code = np.select(
        [(s == 1) & (o == 1), (s == 1) & (o == 0), (s == 0) & (o == 1)], [1, 2, 3], 0
    ).astype(np.int32)
    code[(s == 255) | (o == 255)] = N.mv
    return Field(code, simulated.grid, N)


def roc(probability: Field, observed: Field, domain: Field | None = None) -> dict:
    """ROC curve and AUC of a probability map against an observed footprint.

    probability: scalar Field with values in [0, 1] (ValueError otherwise); observed: boolean.
    Cells where both are defined (and ``domain`` is true) are used. For each distinct
    probability t, taken as a threshold from high to low, cells with ``p >= t`` are called
    positive; ``tpr = TP / P``, ``fpr = FP / N``. The curve starts at (0, 0) and ends at
    (1, 1); ``auc`` is the trapezoid integral of tpr over fpr, which equals the probability
    that a random observed cell has a higher probability than a random unaffected cell, ties
    counted one half (Mann–Whitney). Both classes must be present (ValueError otherwise).

    Returns ``{"fpr", "tpr", "thresholds"}`` (NumPy arrays; ``thresholds[0]`` is +inf for the
    (0, 0) point) and ``auc``, ``positives``, ``negatives``.

    Parameters
    ----------
    probability : Field
        Scalar in [0, 1].
    observed : Field
        Boolean footprint.
    domain : Field, optional
        Boolean cells to use.

    Returns
    -------
    dict

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4))  # 10 m cells
    >>> pre = Field.from_numpy(np.array([[10.0, 10, 10, 10]]), like=g)
    >>> post = Field.from_numpy(np.array([[9.0, 10.05, 11.5, 10]]), like=g)
    >>> d = dod(post, pre, lod=0.1)
    >>> obs = footprint(d)
    >>> sim = Field.from_numpy(np.array([[True, False, True, True]]), like=g)
    >>> p = Field.from_numpy(np.array([[0.9, 0.2, 0.7, 0.4]]), like=g)
    >>> roc(p, obs)["auc"]  # both observed cells rank above both others
    1.0
    """
    _need(probability, "probability", (S,), "roc")
    _need(observed, "observed", (B,), "roc")
    _same(probability, observed, "probability and observed", "roc")
    p, o = probability.values, observed.values
    ok = ~np.isnan(p) & (o != 255)
    if domain is not None:
        _need(domain, "domain", (B,), "roc")
        _same(probability, domain, "probability and domain", "roc")
        ok &= domain.values == 1
    pv, yv = p[ok], o[ok] == 1
    bad = (pv < 0) | (pv > 1)
    if bad.any():
        raise InputError(
            f"roc: probability must lie in [0, 1]; {int(bad.sum())} cells outside "
            f"(min {pv.min():g}, max {pv.max():g})"
        )
    npos = int(yv.sum())
    nneg = int(yv.size - npos)
    if npos == 0 or nneg == 0:
        raise InputError(
            f"roc: needs observed cells of both classes; got {npos} affected and {nneg} "
            "unaffected cells"
        )
    levels, inv = np.unique(pv, return_inverse=True)  # ascending
    pos_at = np.bincount(inv, weights=yv, minlength=levels.size)[::-1]
    neg_at = np.bincount(inv, weights=~yv, minlength=levels.size)[::-1]
    tpr = np.concatenate([[0.0], np.cumsum(pos_at) / npos])
    fpr = np.concatenate([[0.0], np.cumsum(neg_at) / nneg])
    thresholds = np.concatenate([[np.inf], levels[::-1]])
    auc = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2.0))
    return {
        "fpr": fpr,
        "tpr": tpr,
        "thresholds": thresholds,
        "auc": auc,
        "positives": npos,
        "negatives": nneg,
    }


# ---------------------------------------------------------------------------------------------
# paths: thalweg from an ldd, polylines, sampling, runout
# ---------------------------------------------------------------------------------------------
# PCRaster ldd codes (numeric keypad): row and column step of each direction, 5 = pit
_DROW = np.array([0, 1, 1, 1, 0, 0, 0, -1, -1, -1], dtype=np.int64)
_DCOL = np.array([0, -1, 0, 1, -1, 0, 1, -1, 0, 1], dtype=np.int64)


@njit(cache=True)
def _trace_ldd(lddv, r0, c0, drow, dcol, rows, cols):
    """Follow ldd codes from (r0, c0); fill rows/cols; return (n, status).

    status 0: ended in a pit, 1: ended on an MV cell's upstream neighbour, 2: left the map,
    3: a cycle (a cell visited twice).
    """
    nr, nc = lddv.shape
    seen = np.zeros((nr, nc), dtype=np.bool_)
    r, c = r0, c0
    n = 0
    while True:
        rows[n] = r
        cols[n] = c
        n += 1
        seen[r, c] = True
        code = lddv[r, c]
        if code == 5:
            return n, 0
        rn = r + drow[code]
        cn = c + dcol[code]
        if rn < 0 or rn >= nr or cn < 0 or cn >= nc:
            return n, 2
        if lddv[rn, cn] == 255:
            return n, 1
        if seen[rn, cn]:
            return n, 3
        r, c = rn, cn


def thalweg(ldd_map: Field, start) -> np.ndarray:
    """Flow path down an ldd from the cell holding map point ``start = (x, y)``.

    Follows PCRaster's drain directions (keypad codes, 5 = pit) cell by cell until a pit, an
    MV cell or the map edge. Returns an (n, 2) array of cell-centre (x, y), first row the
    start cell. Raises ValueError when ``start`` is off the map or on an MV cell, and when
    the ldd holds a cycle (an unsound ldd).

    Parameters
    ----------
    ldd_map : Field
        Ldd.
    start : (float, float)
        Map coordinates of the start.

    Returns
    -------
    numpy.ndarray
        (n, 2) cell centres.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, ldd
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> east = ldd(Field.from_numpy(np.array([[6, 6, 6, 5]]), like=g))  # east to a pit
    >>> thalweg(east, (15.0, 5.0)).tolist()
    [[15.0, 5.0], [25.0, 5.0], [35.0, 5.0]]
    """
    _need(ldd_map, "ldd", (L,), "thalweg")
    g = ldd_map.grid
    x0, y0 = (float(v) for v in start)
    try:
        r0, c0 = g.index(x0, y0)
    except ValueError as exc:
        raise InputError(f"thalweg: start point {exc}") from None
    lddv = ldd_map.values
    if lddv[r0, c0] == 255:
        raise InputError(f"thalweg: start point ({x0}, {y0}) lies on an MV cell of the ldd")
    n = g.nrows * g.ncols
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    k, status = _trace_ldd(lddv, r0, c0, _DROW, _DCOL, rows, cols)
    if status == 3:
        raise InputError(
            f"thalweg: the ldd has a cycle through row {rows[k - 1]}, col {cols[k - 1]}; "
            "it is not a sound ldd (use lddrepair / lddcreate)"
        )
    return np.column_stack([g.xcoords()[cols[:k]], g.ycoords()[rows[:k]]])


def _as_vertices(path_xy, grid: Grid, func: str) -> np.ndarray:
    xy = np.asarray(path_xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 2:
        raise InputError(f"{func}: path must be at least two (x, y) points, got shape {xy.shape}")
    if not np.isfinite(xy).all():
        raise InputError(f"{func}: path has non-finite coordinates")
    col, row = ~grid.transform @ (xy[:, 0], xy[:, 1])
    out = (col < 0) | (col > grid.ncols) | (row < 0) | (row > grid.nrows)
    if out.any():
        i = int(np.argmax(out))
        w, s, e, n = grid.bounds
        raise InputError(
            f"{func}: {int(out.sum())} of {len(xy)} path vertices lie outside the map, first "
            f"vertex {i} at ({xy[i, 0]:.3f}, {xy[i, 1]:.3f}); map bounds are "
            f"x {w:.3f}..{e:.3f}, y {s:.3f}..{n:.3f}"
        )
    return xy


def _densify(xy: np.ndarray, spacing: float):
    seg = np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))
    s_v = np.concatenate([[0.0], np.cumsum(seg)])
    total = s_v[-1]
    if total <= 0:
        raise InputError("profile: path has zero length")
    n = int(math.ceil(total / spacing)) + 1
    s = np.linspace(0.0, total, n)
    return s, np.interp(s, s_v, xy[:, 0]), np.interp(s, s_v, xy[:, 1])


def _bilinear(values: np.ndarray, grid: Grid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear interpolation between cell centres; NaN outside the map or next to MV.

    Between the outermost cell centres and the map edge the value of the edge cells is used
    (constant extrapolation over the half cell). A neighbour with zero weight does not count,
    so a point exactly on a cell centre takes that cell's value even beside MV.
    """
    v = values.astype(np.float64)
    nr, nc = v.shape
    col, row = ~grid.transform @ (x, y)
    outside = (col < 0) | (col > nc) | (row < 0) | (row > nr)
    fc = np.clip(np.asarray(col) - 0.5, 0.0, nc - 1.0)
    fr = np.clip(np.asarray(row) - 0.5, 0.0, nr - 1.0)
    c0 = np.minimum(np.floor(fc).astype(np.int64), max(nc - 2, 0))
    r0 = np.minimum(np.floor(fr).astype(np.int64), max(nr - 2, 0))
    c1 = np.minimum(c0 + 1, nc - 1)
    r1 = np.minimum(r0 + 1, nr - 1)
    tc, tr = fc - c0, fr - r0
    out = np.zeros(np.shape(x))
    bad = np.zeros(np.shape(x), dtype=bool)
    for rr, cc, w in (
        (r0, c0, (1 - tr) * (1 - tc)),
        (r0, c1, (1 - tr) * tc),
        (r1, c0, tr * (1 - tc)),
        (r1, c1, tr * tc),
    ):
        val = v[rr, cc]
        use = w > 0
        bad |= use & np.isnan(val)
        out += np.where(use & ~np.isnan(val), w * np.nan_to_num(val), 0.0)
    out[bad | outside] = np.nan
    return out


@dataclass
class Profile:
    """Fields sampled along a path (made by :func:`profile`).

    Parameters
    ----------
    s : numpy.ndarray
        Distance along the path from its first vertex, map units.
    x, y : numpy.ndarray
        The sample points.
    values : dict of str to numpy.ndarray
        Name -> samples on the path's centre line.
    cross_max : dict of str to numpy.ndarray
        Name -> maximum over the cross-section of ``width`` centred on the path (AIMEC's
        "max across the path"; equal to ``values`` when width is 0).
    width : float
        Cross-section width used, map units.

    Examples
    --------
    See :func:`profile`.
    """

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    values: dict = field(default_factory=dict)
    cross_max: dict = field(default_factory=dict)
    width: float = 0.0


def profile(fields: dict, path_xy, spacing: float | None = None, width: float = 0.0) -> Profile:
    """Sample scalar Fields along a path at about ``spacing`` (default: the cell size).

    fields: name -> scalar Field, all on one grid. path_xy: (n, 2) vertices in map units, e.g.
    from :func:`thalweg` or :func:`read_polyline`; every vertex must lie on the map
    (ValueError naming the first one that does not). The path is resampled at equal steps
    of at most ``spacing`` and each Field is interpolated bilinearly between cell centres
    (NaN next to MV). With ``width > 0`` each Field is also sampled on lines normal to the
    path, ``width`` long, at the same spacing, and ``cross_max`` holds the maximum across
    each such line (points off the map ignored), as AvaFrame's AIMEC does in its
    path-following coordinate system.

    Parameters
    ----------
    fields : dict
        name -> scalar Field.
    path_xy : array_like
        (n, 2) vertices.
    spacing : float, optional
        Sample step, map units.
    width : float
        Cross-section width, map units.

    Returns
    -------
    Profile

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 20.0, 10.0, (2, 4), crs="EPSG:32643")
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 2.0, 0.0], [0.0, 3.0, 0.0, 0.0]]), like=g)
    >>> p = profile({"h": h}, [(5, 15), (35, 15)], width=20.0)  # along row 0, 20 m wide
    >>> p.s.tolist(), p.values["h"].tolist(), p.cross_max["h"].tolist()
    ([0.0, 10.0, 20.0, 30.0], [0.0, 1.0, 2.0, 0.0], [0.0, 3.0, 2.0, 0.0])
    """
    if not fields:
        raise InputError("profile: give at least one Field to sample")
    names = list(fields)
    first = _need(fields[names[0]], names[0], (S,), "profile")
    for nm in names[1:]:
        _need(fields[nm], nm, (S,), "profile")
        _same(first, fields[nm], f"{names[0]} and {nm}", "profile")
    grid = first.grid
    step = grid.cellsize if spacing is None else float(spacing)
    if not step > 0:
        raise InputError(f"profile: spacing must be > 0, got {spacing}")
    if not width >= 0:
        raise InputError(f"profile: width must be >= 0, got {width}")
    xy = _as_vertices(path_xy, grid, "profile")
    s, x, y = _densify(xy, step)
    prof = Profile(s=s, x=x, y=y, width=float(width))
    if width > 0:
        tx, ty = np.gradient(x, s), np.gradient(y, s)
        norm = np.hypot(tx, ty)
        norm[norm == 0] = 1.0
        nx, ny = -ty / norm, tx / norm
        m = int(math.ceil(width / step)) + 1
        off = np.linspace(-width / 2, width / 2, m)
        xs = x[:, None] + nx[:, None] * off[None, :]
        ys = y[:, None] + ny[:, None] * off[None, :]
    for nm in names:
        vals = fields[nm].values
        prof.values[nm] = _bilinear(vals, grid, x, y)
        if width > 0:
            cross = _bilinear(vals, grid, xs, ys)
            prof.cross_max[nm] = np.fmax.reduce(cross, axis=1)
        else:
            prof.cross_max[nm] = prof.values[nm].copy()
    return prof


def runout(
    prof: Profile,
    thickness: str,
    threshold: float,
    velocity: str | None = None,
    elevation: str | None = None,
    cross: bool = True,
) -> dict:
    """Runout along a sampled path, AvaFrame-AIMEC style.

    ``runout_length`` is the distance ``s`` (from the path's first vertex, the release/top
    end) of the last sample where the thickness exceeds ``threshold``; NaN (and
    ``reached = False``) when it never does. Uses the cross-section maxima when
    ``cross=True`` (the default; equals the centre line when the profile has no width).
    Also ``max_thickness`` and where it occurs (``s_max_thickness``), ``max_velocity`` and
    ``s_max_velocity`` when a velocity Field was sampled, and with an ``elevation`` Field the
    travel angle ``alpha = atan((z(0) - z(runout)) / runout_length)`` in degrees.

    Parameters
    ----------
    prof : Profile
    thickness : str
        Name of the sampled thickness.
    threshold : float
        Thickness that counts as reached.
    velocity, elevation : str, optional
        Names of sampled velocity and elevation.
    cross : bool
        Use the cross-section maxima.

    Returns
    -------
    dict
        ``runout_length``, ``reached``, ``max_thickness``, ... (see above).

    Raises
    ------
    KeyError
        A named Field was not sampled on the profile.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 2.0, 0.0]]), like=g)
    >>> r = runout(profile({"h": h}, [(5, 5), (35, 5)]), "h", threshold=0.5)
    >>> r["reached"], r["runout_length"], r["max_thickness"], r["s_max_thickness"]
    (True, 20.0, 2.0, 20.0)
    """
    src = prof.cross_max if cross else prof.values
    for nm in (thickness, velocity, elevation):
        if nm is not None and nm not in src:
            raise KeyError(f"runout: {nm!r} was not sampled on this profile ({sorted(src)})")
    h = src[thickness]
    above = np.nan_to_num(h, nan=-np.inf) > threshold
    res = {"threshold": float(threshold), "path_length": float(prof.s[-1])}
    if above.any():
        i = int(np.flatnonzero(above)[-1])
        res.update(
            reached=True,
            runout_length=float(prof.s[i]),
            runout_x=float(prof.x[i]),
            runout_y=float(prof.y[i]),
        )
    else:
        i = None
        res.update(reached=False, runout_length=math.nan, runout_x=math.nan, runout_y=math.nan)
    for key, nm in (("thickness", thickness), ("velocity", velocity)):
        if nm is None:
            continue
        v = src[nm]
        if np.isnan(v).all():
            res[f"max_{key}"], res[f"s_max_{key}"] = math.nan, math.nan
        else:
            j = int(np.nanargmax(v))
            res[f"max_{key}"], res[f"s_max_{key}"] = float(v[j]), float(prof.s[j])
    if elevation is not None:
        z = prof.values[elevation]
        if i is not None and i > 0 and not (np.isnan(z[0]) or np.isnan(z[i])):
            res["travel_angle_deg"] = math.degrees(math.atan2(z[0] - z[i], prof.s[i]))
        else:
            res["travel_angle_deg"] = math.nan
    return res
