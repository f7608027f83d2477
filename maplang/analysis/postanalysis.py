"""Post-analysis steps of a landslide case: footprints, DoD scores, path profiles, figures.

``models/postanalysis.py`` is the script that chains them (with the operators of
:mod:`maplang.analysis.terrain`: ``dod``, ``volumes``, ``confusion``, ``roc``, ``profile``,
``runout``). Conventions:

* The simulated DoD must be measured against the same pre-event surface as the observed one:
  ``final surface - pre``. A runout model that places the release on a bed lowered by the
  source depth (bed = pre - depth) gives ``dem_final - pre = (dem_final - bed) - depth``; one
  that stacks the release on top of ``pre`` shows no scar and cannot match an observed source.
* Footprints and profiles: a MV cell of a DoD, thickness or velocity raster inside the study
  domain counts as "no change" / "no flow" (0; observed DoDs are often clipped to the affected
  area); the domain is where ``pre`` is defined (or every cell without ``pre``).
* Confusion map codes: 0 TN, 1 TP, 2 FP, 3 FN.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..field import Field, ValueScale
from ..ops.local import abs as _abs
from ..ops.local import cover, ifthen
from . import terrain as T

__all__ = [
    "affected",
    "change",
    "dod_scores",
    "figures",
    "inside",
    "json_safe",
    "parse_vertices",
    "path_vertices",
    "profile_rows",
]

_CATEGORIES = {  # TN (0) is left transparent so the hillshade shows
    1: ("both (TP)", "#1a9641"),
    2: ("simulated only (FP)", "#fdae61"),
    3: ("observed only (FN)", "#d7191c"),
}


def parse_vertices(text: str) -> np.ndarray:
    """Path vertices from text.

    Parameters
    ----------
    text : str
        ``"x y, x y, ..."`` (or ``;`` separated pairs), map coordinates.

    Returns
    -------
    numpy.ndarray
        (n, 2) float64, n >= 2. Raises InputError otherwise.

    Examples
    --------
    >>> parse_vertices("0 0, 10 5")
    array([[ 0.,  0.],
           [10.,  5.]])
    """
    pairs = [p for p in text.replace(";", ",").split(",") if p.strip()]
    try:
        xy = np.array([[float(v) for v in p.split()] for p in pairs], dtype=np.float64)
    except ValueError:
        raise InputError(
            f"path: cannot read vertices from {text!r}; expected 'x y, x y, ...'"
        ) from None
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise InputError(f"path: {text!r} must give at least two 'x y' vertices")
    return xy


def json_safe(obj):
    """JSON-safe copy of ``obj``: NaN/inf -> None, numpy scalars/arrays -> Python.

    Parameters
    ----------
    obj : object
        Nested dicts, lists and tuples of numbers, strings, numpy scalars and arrays.

    Returns
    -------
    object
        The same structure with plain Python values (tuples become lists).

    Examples
    --------
    >>> json_safe({"a": np.float64("nan"), "b": np.arange(2)})
    {'a': None, 'b': [0, 1]}
    """
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def inside(f: Field, domain: Field) -> Field:
    """``f`` where the boolean ``domain`` is true, MV elsewhere (PCRaster's ``ifthen``).

    Parameters
    ----------
    f : Field
        Any map.
    domain : Field
        Boolean study domain.

    Returns
    -------
    Field
        Of ``f``'s scale.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> d = Field.from_numpy(np.array([[0.5, -2.0, np.nan, 0.05]]), like=g)  # a DoD, m
    >>> dom = Field.from_numpy(np.array([[True, True, True, False]]), like=g)
    >>> inside(d, dom).values
    array([[ 0.5, -2. ,  nan,  nan]])
    """
    return ifthen(domain, f)


def affected(f: Field, threshold: float, domain: Field, name: str = "map") -> Field:
    """Boolean footprint of a DoD/thickness map (``|f| > threshold``) or a boolean map.

    Parameters
    ----------
    f : Field
        Scalar DoD or thickness (m), or a boolean footprint.
    threshold : float
        ``|change|`` (m) above which a cell is affected.
    domain : Field
        Boolean study domain; MV in ``f`` inside it counts as not affected.
    name : str
        Names the map in the error for another value scale.

    Returns
    -------
    Field
        Boolean; MV outside the domain.

    Raises
    ------
    InputError
        ``f`` is neither scalar nor boolean.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> d = Field.from_numpy(np.array([[0.5, -2.0, np.nan, 0.05]]), like=g)  # a DoD, m
    >>> dom = Field.from_numpy(np.array([[True, True, True, False]]), like=g)
    >>> affected(d, 0.1, dom).values  # 255: MV (outside the domain)
    array([[  1,   1,   0, 255]], dtype=uint8)
    """
    if f.scale is ValueScale.BOOLEAN:
        fp = f
    elif f.scale is ValueScale.SCALAR:
        fp = T.footprint(f, threshold)
    else:
        raise InputError(
            f"{name}: expected a scalar DoD/thickness or a boolean footprint, got a {f.scale} map"
        )
    return inside(cover(fp, Field.full(0, f, ValueScale.BOOLEAN)), domain)


def change(f: Field, domain: Field) -> Field:
    """``|f|`` with MV inside the domain read as 0 (no change), MV outside it.

    Parameters
    ----------
    f : Field
        Scalar DoD or thickness, m.
    domain : Field
        Boolean study domain.

    Returns
    -------
    Field
        Scalar, m.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> d = Field.from_numpy(np.array([[0.5, -2.0, np.nan, 0.05]]), like=g)  # a DoD, m
    >>> dom = Field.from_numpy(np.array([[True, True, True, False]]), like=g)
    >>> change(d, dom).values
    array([[0.5, 2. , 0. , nan]])
    """
    return inside(cover(_abs(f), 0.0), domain)


def dod_scores(d: Field, zones: Field | None) -> dict:
    """Volumes (total and per zone) and deposit/erosion thickness statistics of a DoD.

    Parameters
    ----------
    d : Field
        Scalar DEM of difference (m).
    zones : Field or None
        Nominal zones for per-zone volumes.

    Returns
    -------
    dict
        ``volumes``, ``zones``, ``deposit_thickness``, ``erosion_depth`` (see
        :func:`maplang.analysis.terrain.volumes` and ``thickness_stats``).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> d = Field.from_numpy(np.array([[0.5, -2.0, np.nan, 0.05]]), like=g)  # a DoD, m
    >>> dom = Field.from_numpy(np.array([[True, True, True, False]]), like=g)
    >>> v = dod_scores(d, None)["volumes"]  # 100 m2 cells
    >>> v["eroded_volume"], round(v["deposited_volume"], 6), v["max_erosion_depth"]
    (200.0, 55.0, 2.0)
    """
    vol = T.volumes(d, zones)
    return {
        "volumes": vol["total"],
        "zones": vol["zones"],
        "deposit_thickness": T.thickness_stats(d, threshold=0.0),
        "erosion_depth": T.thickness_stats(-d, threshold=0.0),
    }


def _start_point(start: str, pre: Field | None, observed: Field | None) -> tuple[float, float]:
    if start:
        v = parse_vertices(f"{start}, 0 0")[0]
        return float(v[0]), float(v[1])
    if pre is None:
        raise InputError("path='thalweg' needs start='x y' or a pre DEM to find the top")
    if observed is None:
        raise InputError("path='thalweg' without start needs an observed footprint")
    z = np.where(observed.values == 1, pre.values, np.nan)  # the highest observed cell
    if np.isnan(z).all():
        raise InputError("path='thalweg': no observed footprint to start from; give start")
    r, c = np.unravel_index(np.nanargmax(z), z.shape)
    return float(pre.grid.xcoords()[c]), float(pre.grid.ycoords()[r])


def path_vertices(
    path: str,
    grid,
    ldd: Field | None = None,
    start: str = "",
    pre: Field | None = None,
    observed: Field | None = None,
):
    """The vertices of a profile path and a description of where they came from.

    Parameters
    ----------
    path : str
        ``"thalweg"`` (the ldd flow path from ``start``, or from the highest observed cell),
        a vector file with one line, or ``"x y, x y, ..."``.
    grid : Grid
        The case's grid (a vector file is reprojected to it).
    ldd : Field, optional
        Drainage for the thalweg; default ``lddcreate(pre)``.
    start : str
        ``"x y"`` start of the thalweg.
    pre, observed : Field, optional
        Pre-event DEM and observed footprint (for the default ldd and start).

    Returns
    -------
    (numpy.ndarray, str)
        (n, 2) vertices and their source.

    Raises
    ------
    InputError
        A malformed vertex list, an unreadable vector file, or no way to start a thalweg.

    Examples
    --------
    >>> from maplang import Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> xy, source = path_vertices("5 5, 35 5", g)
    >>> xy.tolist(), source
    ([[5.0, 5.0], [35.0, 5.0]], 'vertices')
    """
    if path == "thalweg":
        if ldd is None:
            if pre is None:
                raise InputError("path='thalweg' needs an ldd raster (ldd=...) or a pre DEM")
            from ..ops.flow import lddcreate

            big = 1e31
            ldd = lddcreate(pre, big, big, big, big)
        xy0 = _start_point(start, pre, observed)
        return T.thalweg(ldd, xy0), f"thalweg from ({xy0[0]:.2f}, {xy0[1]:.2f})"
    p = Path(path)
    vector = (".gpkg", ".shp", ".geojson", ".json", ".kml", ".gml", ".fgb")
    if p.suffix.lower() in vector or p.exists():
        xy, _crs = T.read_polyline(p, like=grid)
        return xy, str(p)
    return parse_vertices(path), "vertices"


def profile_rows(prof: T.Profile) -> tuple[list[str], list[list[float]]]:
    """Header and rows of a profile table: ``s, x, y``, the sampled values, their cross maxima.

    Parameters
    ----------
    prof : Profile
        From :func:`maplang.analysis.terrain.profile`.

    Returns
    -------
    (list of str, list of list of float)
        For :func:`maplang.atomic.atomic_write_csv`; values rounded to 6 decimals.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> h = Field.from_numpy(np.array([[0.0, 1.0, 2.0, 0.0]]), like=g)
    >>> header, rows = profile_rows(T.profile({"h": h}, [(5, 5), (35, 5)]))
    >>> header, rows[1]
    (['s', 'x', 'y', 'h', 'h_crossmax'], [10.0, 15.0, 5.0, 1.0, 1.0])
    """
    names = list(prof.values)
    header = ["s", "x", "y"] + names + [f"{n}_crossmax" for n in names]
    cols = (
        [prof.s, prof.x, prof.y]
        + [prof.values[n] for n in names]
        + [prof.cross_max[n] for n in names]
    )
    rows = [[round(float(v), 6) for v in row] for row in zip(*cols, strict=True)]
    return header, rows


def figures(out, pre, dod_map, sim, fp_obs, fp_sim, prob, prof, scores, title="") -> dict:
    """PNG figures of a case in ``out``: observed DoD (map, histogram), simulated map,
    confusion map, ROC curve and probability map, profile along the path (those whose inputs
    are given).

    Parameters
    ----------
    out : Path
        Output folder.
    pre : Field or None
        Pre-event DEM (hillshade under the maps).
    dod_map : Field or None
        Observed DoD, m.
    sim : Field or None
        Simulated DoD or thickness, m.
    fp_obs, fp_sim : Field or None
        Observed and simulated boolean footprints.
    prob : Field or None
        Probability of being affected (for the ROC curve).
    prof : Profile or None
        Profile along the path.
    scores : dict
        The case's scores (``scores["footprint"]`` for the confusion map's title).
    title : str
        Prefix of every figure title.

    Returns
    -------
    dict of str to Path
        Figure name -> PNG written.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 10.0, 10.0, (1, 4), crs="EPSG:32643")
    >>> d = Field.from_numpy(np.array([[0.5, -2.0, np.nan, 0.05]]), like=g)  # a DoD, m
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> sorted(figures(out, None, d, None, None, None, None, None, {}, title="case"))
    ['dod', 'dod_hist']
    """
    from .. import plot

    figs = {}
    head = f"{title}: " if title else ""
    if dod_map is not None:
        figs["dod"] = out / "fig_observed_dod.png"
        plot.map_figure(
            dod_map,
            pre,
            title=f"{head}observed DoD",
            label="elevation change (m)",
            diverging=True,
            transparent=0.0,
            path=figs["dod"],
        )
        plot.histogram(
            dod_map.values[dod_map.values != 0],
            xlabel="observed DoD (m)",
            title=f"{head}observed DoD, changed cells",
            path=out / "fig_observed_dod_hist.png",
        )
        figs["dod_hist"] = out / "fig_observed_dod_hist.png"
    if sim is not None and sim.scale is ValueScale.SCALAR:
        figs["sim"] = out / "fig_simulated.png"
        plot.map_figure(
            sim,
            pre,
            title=f"{head}simulated",
            label="simulated (m)",
            diverging=bool((sim.values < 0).any()),
            transparent=0.0,
            outline=fp_obs,
            outline_label="observed footprint",
            path=figs["sim"],
        )
    if fp_obs is not None and fp_sim is not None:
        c = scores["footprint"]
        figs["confusion"] = out / "fig_confusion.png"
        plot.map_figure(
            T.confusion_map(fp_sim, fp_obs),
            pre,
            categories=_CATEGORIES,
            transparent=0.0,
            title=f"{head}F1 {c['f1']:.2f}, Omega {c['omega']:.2f}",
            path=figs["confusion"],
        )
    if prob is not None:
        r = T.roc(prob, fp_obs)
        figs["roc"] = out / "fig_roc.png"
        plot.roc_figure(
            r["fpr"], r["tpr"], r["auc"], title=f"{head}probability vs observed", path=figs["roc"]
        )
        figs["prob"] = out / "fig_probability.png"
        plot.map_figure(
            prob,
            pre,
            label="probability",
            cmap="magma_r",
            vmin=0,
            vmax=1,
            transparent=0.0,
            outline=fp_obs,
            outline_label="observed footprint",
            path=figs["prob"],
        )
    if prof is not None:
        ys = {k: v for k, v in prof.cross_max.items() if k != "elevation"}
        if ys:
            ps = scores["path"]
            vl = {
                f"{k} runout": ps[k]["runout_length"]
                for k in ("observed", "simulated", "thickness")
                if k in ps
            }
            figs["profile"] = out / "fig_profile.png"
            ylab = "|change|, thickness (m); velocity (m/s)"
            plot.curves(
                prof.s,
                ys,
                xlabel="distance along path (m)",
                ylabel=ylab,
                title=f"{head}along {ps['source']}",
                hlines={"runout threshold": scores["settings"]["runout_threshold"]},
                vlines=vl,
                path=figs["profile"],
            )
    return figs
