"""A terrain post-analysis case: read the maps, score them, write GeoTIFFs, scores and figures.

:func:`analyse_case` is what ``models/postanalysis.py`` runs; scripts and the Monte Carlo call
it directly. Inputs are raster files (any format :func:`maplang.readmap` reads), all on one
grid (a mismatch raises :class:`~maplang.GridMismatchError` naming both files):

==============  ============================================================================
pre, post       surfaces before/after; the observed DoD is ``post - pre`` (with ``lod``)
dod             the observed DoD directly (instead of post)
observed        observed extent: a DoD/thickness raster (``|x| > footprint_threshold``) or a
                boolean raster; default: the observed DoD
simulated       simulated DoD or thickness (e.g. ``models/runout.py``'s ``dod`` or ``h_max``),
                or a boolean footprint
probability     probability map in [0, 1] (Monte Carlo), scored by ROC/AUC against observed
zones           nominal zones raster for volumes per zone
thickness,      flow-thickness (e.g. ``h_max``) and speed (``v_max``) maps sampled along the
velocity        path; runout along the path uses ``thickness`` (else the simulated map)
path            ``""`` (none), a vector file with one line, ``"x y, x y, ..."`` vertices, or
                ``"thalweg"`` (ldd flow path from ``start``; the ldd from ``ldd`` or
                ``lddcreate(pre)``)
==============  ============================================================================

The simulated DoD must be measured against the same pre-event surface as the observed one:
``final surface - pre``. A runout model that places the release on a bed lowered by the
source depth (bed = pre - depth) gives ``dem_final - pre = (dem_final - bed) - depth``; one that
stacks the release on top of ``pre`` shows no scar and cannot match an observed source area.

Footprints and profiles: a MV cell of a DoD, thickness or velocity raster inside the study
domain counts as "no change" / "no flow" (0; observed DoDs are often clipped to the affected
area); the domain is where ``pre`` is defined (or every cell without ``pre``).

Outputs in ``out_dir``: ``dod.tif`` (observed DoD, when computed from pre/post),
``observed_footprint.tif``, ``simulated_footprint.tif``, ``confusion.tif`` (0 TN, 1 TP, 2 FP,
3 FN), ``scores.json`` (NaN written as null), ``profile.csv`` (with a path) and PNG figures
(``fig_*.png``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, atomic_write_text
from ..errors import InputError
from ..field import Field, ValueScale
from ..io import readmap, report
from ..ops.local import abs as _abs
from ..ops.local import cover, defined
from . import terrain as T

__all__ = ["analyse_case", "parse_vertices"]

_CATEGORIES = {  # TN (0) is left transparent so the hillshade shows
    1: ("both (TP)", "#1a9641"),
    2: ("simulated only (FP)", "#fdae61"),
    3: ("observed only (FN)", "#d7191c"),
}


def parse_vertices(text: str) -> np.ndarray:
    """``"x y, x y, ..."`` (or ``x;y`` pairs, ``;``/``,`` separated) -> (n, 2) array."""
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


def _clean(obj):
    """JSON-safe copy: NaN/inf -> None, numpy scalars/arrays -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _write_json(data: dict, path: Path) -> None:
    atomic_write_text(path, json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")


class _Inputs:
    """Reads the given rasters and checks that all are on one grid, naming the files."""

    def __init__(self):
        self.grid = None
        self.first = None
        self.maps: dict[str, Field] = {}
        self.files: dict[str, str] = {}

    def read(self, name: str, path, scale=None) -> Field | None:
        if path is None or str(path) == "":
            return None
        f = readmap(path, scale=scale)
        if self.grid is None:
            self.grid, self.first = f.grid, f"{name} ({path})"
        else:
            self.grid.check_same(f.grid, f"{self.first} and {name} ({path})")
        self.maps[name] = f
        self.files[name] = str(path)
        return f


def _footprint(f: Field, threshold: float, name: str, domain: Field) -> Field:
    if f.scale is ValueScale.BOOLEAN:
        fp = f
    elif f.scale is ValueScale.SCALAR:
        fp = T.footprint(f, threshold)
    else:
        raise InputError(
            f"{name}: expected a scalar DoD/thickness or a boolean footprint, got a {f.scale} map"
        )
    return _inside(cover(fp, _false(f)), domain)


def _false(like: Field) -> Field:
    return Field.full(0, like, ValueScale.BOOLEAN)


def _inside(f: Field, domain: Field) -> Field:
    """``f`` where ``domain`` is true, MV outside the domain."""
    data = f.to_numpy()
    data[domain.values != 1] = f.scale.mv
    return Field(data, f.grid, f.scale)


def _change(f: Field, domain: Field) -> Field:
    """``|f|`` with MV inside the domain read as 0 (no change), MV outside it."""
    return _inside(cover(_abs(f), 0.0), domain)


def _start_point(start: str, pre: Field | None, observed: Field) -> tuple[float, float]:
    if start:
        v = parse_vertices(f"{start}, 0 0")[0]
        return float(v[0]), float(v[1])
    if pre is None:
        raise InputError("path='thalweg' needs start='x y' or a pre DEM to find the top")
    z = np.where(observed.values == 1, pre.values, np.nan)
    if np.isnan(z).all():
        raise InputError("path='thalweg': no observed footprint to start from; give start")
    r, c = np.unravel_index(np.nanargmax(z), z.shape)
    return float(pre.grid.xcoords()[c]), float(pre.grid.ycoords()[r])


def _path_vertices(path: str, inputs: _Inputs, ldd_file, start, pre, observed):
    if path == "thalweg":
        if ldd_file:
            drain = inputs.read("ldd", ldd_file, scale="ldd")
        elif pre is not None:
            from ..ops.flow import lddcreate

            big = 1e31
            drain = lddcreate(pre, big, big, big, big)
        else:
            raise InputError("path='thalweg' needs an ldd raster (ldd=...) or a pre DEM")
        xy0 = _start_point(start, pre, observed)
        return T.thalweg(drain, xy0), f"thalweg from ({xy0[0]:.2f}, {xy0[1]:.2f})"
    p = Path(path)
    if p.suffix.lower() in (".gpkg", ".shp", ".geojson", ".json", ".kml", ".gml", ".fgb"):
        xy, _crs = T.read_polyline(p, like=inputs.grid)
        return xy, str(p)
    if p.exists():
        xy, _crs = T.read_polyline(p, like=inputs.grid)
        return xy, str(p)
    return parse_vertices(path), "vertices"


def analyse_case(
    out_dir,
    *,
    pre=None,
    post=None,
    dod=None,
    observed=None,
    simulated=None,
    probability=None,
    zones=None,
    thickness=None,
    velocity=None,
    path: str = "",
    ldd=None,
    start: str = "",
    lod: float = 0.0,
    footprint_threshold: float = 0.1,
    runout_threshold: float = 0.1,
    width: float = 0.0,
    spacing: float = 0.0,
    figures: bool = True,
    title: str = "",
) -> dict:
    """Run the post-analysis of one case (see the module doc); return the scores written.

    lod: level of detection of the observed DoD (m). footprint_threshold: |change| above
    which a cell is affected (m). runout_threshold: thickness above which the path counts as
    reached (m). width: cross-section width for AIMEC-style maxima along the path (m, 0 =
    centre line only). spacing: sample step along the path (m, 0 = the cell size).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name, v in (
        ("lod", lod),
        ("footprint_threshold", footprint_threshold),
        ("runout_threshold", runout_threshold),
        ("width", width),
        ("spacing", spacing),
    ):
        if not v >= 0:
            raise InputError(f"{name} must be >= 0, got {v}")
    if dod and post:
        raise InputError("give either post (with pre) or dod, not both")
    if post and not pre:
        raise InputError("post needs pre: the DoD is post - pre")
    inp = _Inputs()
    f_pre = inp.read("pre", pre)
    f_post = inp.read("post", post)
    f_dod = inp.read("dod", dod)
    f_obs = inp.read("observed", observed)
    f_sim = inp.read("simulated", simulated)
    f_prob = inp.read("probability", probability)
    f_zones = inp.read("zones", zones, scale="nominal")
    f_h = inp.read("thickness", thickness)
    f_v = inp.read("velocity", velocity)
    if inp.grid is None:
        raise InputError("no input raster given (pre/post, dod, observed, simulated, ...)")
    scores: dict = {
        "title": title,
        "inputs": dict(inp.files),
        "grid": str(inp.grid),
        "settings": {
            "lod": lod,
            "footprint_threshold": footprint_threshold,
            "runout_threshold": runout_threshold,
            "width": width,
        },
    }
    figs: dict[str, Path] = {}

    domain = defined(f_pre) if f_pre is not None else Field.full(1, inp.grid, ValueScale.BOOLEAN)
    # observed DoD
    if f_post is not None:
        f_dod = T.dod(f_post, f_pre, lod)
        report(f_dod, out / "dod.tif", tags={"model": "postanalysis", "what": "post - pre"})
    elif f_dod is not None and lod > 0:
        f_dod = T.dod(f_dod, Field.full(0.0, f_dod), lod)
    if f_dod is not None:
        scores["observed_dod"] = _dod_scores(f_dod, f_zones)
    if f_sim is not None and f_sim.scale is ValueScale.SCALAR:
        scores["simulated_dod"] = _dod_scores(f_sim, f_zones)

    # footprints
    obs_src = f_obs if f_obs is not None else f_dod
    fp_obs = fp_sim = None
    if obs_src is not None:
        fp_obs = _footprint(obs_src, footprint_threshold, "observed", domain)
        report(fp_obs, out / "observed_footprint.tif")
        scores["observed_area"] = float((fp_obs.values == 1).sum() * inp.grid.cellarea)
    if f_sim is not None:
        fp_sim = _footprint(f_sim, footprint_threshold, "simulated", domain)
        report(fp_sim, out / "simulated_footprint.tif")
    if fp_obs is not None and fp_sim is not None:
        scores["footprint"] = T.confusion(fp_sim, fp_obs)
        cmap = T.confusion_map(fp_sim, fp_obs)
        report(cmap, out / "confusion.tif")
    if f_prob is not None:
        if fp_obs is None:
            raise InputError("probability given but no observed footprint (observed/dod/post)")
        try:
            r = T.roc(f_prob, fp_obs)
        except ValueError as exc:
            raise InputError(f"probability ({inp.files['probability']}): {exc}") from None
        scores["roc"] = {
            "auc": r["auc"],
            "positives": r["positives"],
            "negatives": r["negatives"],
            "points": len(r["fpr"]),
        }

    # path
    prof = None
    if path:
        if fp_obs is None and path == "thalweg" and not start:
            raise InputError("path='thalweg' without start needs an observed footprint")
        xy, what = _path_vertices(path, inp, ldd, start, f_pre, fp_obs)
        fields = {}
        if f_pre is not None:
            fields["elevation"] = f_pre
        if f_dod is not None:
            fields["observed_change"] = _change(f_dod, domain)  # erosion and deposit both count
        if f_sim is not None and f_sim.scale is ValueScale.SCALAR:
            fields["simulated_change"] = _change(f_sim, domain)
        if f_h is not None:
            fields["thickness"] = _inside(cover(f_h, 0.0), domain)  # MV: no flow
        if f_v is not None:
            fields["velocity"] = _inside(cover(f_v, 0.0), domain)
        if not fields:
            raise InputError("path given but no scalar map to sample along it")
        step = spacing if spacing > 0 else None
        prof = T.profile(fields, xy, spacing=step, width=width)
        path_scores = {"source": what, "vertices": len(xy), "length": float(prof.s[-1])}
        elev = "elevation" if "elevation" in fields else None
        vel = "velocity" if "velocity" in fields else None
        for key, nm in (
            ("observed", "observed_change"),
            ("simulated", "simulated_change"),
            ("thickness", "thickness"),
        ):
            if nm in fields:
                path_scores[key] = T.runout(
                    prof,
                    nm,
                    runout_threshold,
                    velocity=vel if key != "observed" else None,
                    elevation=elev,
                )
        scores["path"] = path_scores
        _write_profile_csv(prof, out / "profile.csv")

    _write_json(scores, out / "scores.json")
    if figures:
        figs = _figures(out, f_pre, f_dod, f_sim, fp_obs, fp_sim, f_prob, prof, scores, title)
        scores["figures"] = sorted(p.name for p in figs.values())
        _write_json(scores, out / "scores.json")
    return scores


def _dod_scores(d: Field, zones: Field | None) -> dict:
    vol = T.volumes(d, zones)
    return {
        "volumes": vol["total"],
        "zones": vol["zones"],
        "deposit_thickness": T.thickness_stats(d, threshold=0.0),
        "erosion_depth": T.thickness_stats(-d, threshold=0.0),
    }


def _write_profile_csv(prof: T.Profile, path: Path) -> None:
    names = list(prof.values)
    cols = ["s", "x", "y"] + names + [f"{n}_crossmax" for n in names]
    data = np.column_stack(
        [prof.s, prof.x, prof.y]
        + [prof.values[n] for n in names]
        + [prof.cross_max[n] for n in names]
    )
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.6f")


def _figures(out, pre, dod_map, sim, fp_obs, fp_sim, prob, prof, scores, title) -> dict:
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
