"""Self-contained HTML reports of runout results (``report.html``), rendered with Jinja2.

Two reports, both opening from the file system with no server: every figure is embedded in
the HTML as a base64 ``data:`` URI (PNG), and every GeoTIFF in the folder is linked by its
relative name (with the QGIS ``.qml`` style beside it, see :mod:`maplang.qml`).

* :func:`write_mc_report` — a Monte Carlo output folder (``models/runout_mc.py``): the case
  and its parameters, the sampled distributions, the Table-4.3 comparison with the thesis,
  the zone shares against the thesis's, probability maps over a hillshade, histograms with
  their normal fits, CDFs, the mass balance, links to the GeoTIFFs.
* :func:`write_run_report` — a single runout run's folder (``models/runout.py``): its
  parameters, a few results (volumes, maximum height and speed, stop time), maps of the
  GeoTIFFs it finds and the mass balance over time from ``mass_balance.csv``.

``maplang.report`` is also the name of the map writer ``maplang.report(field, path)``
(:func:`maplang.io.report`). Importing this subpackage rebinds the package attribute
``maplang.report`` to it, so the subpackage module is made callable and forwards a call to
:func:`maplang.io.report`: ``from maplang import report; report(field, path)`` works whatever
was imported first.

Templates are in ``maplang/report/templates`` (``base.html.j2`` holds the page, the file list
and a small script that records on ``<body data-figures-loaded="n/m">`` how many figures
decoded, which the headless-browser test reads).
"""

from __future__ import annotations

import base64
import csv
import math
import sys
import types
from pathlib import Path

import numpy as np
from jinja2 import Environment, FileSystemLoader, select_autoescape

from .. import __version__ as _version
from .. import io as _io
from ..atomic import atomic_write_text
from ..qml import style_for, write_qml


class _CallableModule(types.ModuleType):
    """This package, callable as the map writer it shadows (see the module docstring)."""

    def __call__(self, *args, **kwargs):
        return _io.report(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

__all__ = ["embed_png", "write_mc_report", "write_run_report", "style_geotiffs"]

_TEMPLATES = Path(__file__).with_name("templates")


def _env() -> Environment:
    return Environment(
        loader=FileSystemLoader(_TEMPLATES),
        autoescape=select_autoescape(),
        trim_blocks=True,
        lstrip_blocks=True,
    )


def embed_png(path) -> str:
    """``data:image/png;base64,...`` URI of a PNG file (so the HTML needs no other file).

    Parameters
    ----------
    path : str or os.PathLike
        A PNG file (checked by its 8-byte signature).

    Returns
    -------
    str
        The data URI, for an ``<img src=...>``.

    Raises
    ------
    ValueError
        The file is not a PNG.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from maplang.plot import roc_figure, save
    >>> with tempfile.TemporaryDirectory() as d:
    ...     png = save(roc_figure([0.0, 1.0], [0.0, 1.0]), Path(d) / "roc.png", dpi=20)
    ...     embed_png(png)[:22]
    'data:image/png;base64,'
    """
    data = Path(path).read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"embed_png: {path} is not a PNG file")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _fig(path, caption: str) -> dict:
    return {"src": embed_png(path), "caption": caption}


def _fmt(x, nd: int = 3) -> str:
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    if isinstance(x, float) and not math.isfinite(x):
        return "–"
    if isinstance(x, bool | np.bool_):
        return str(bool(x))
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, list | tuple):  # a List or Points value: "1; 2" or "D:x:y; R:x:y"
        return "; ".join(
            ":".join(e if isinstance(e, str) else f"{float(e):.10g}" for e in v)
            if isinstance(v, list | tuple)
            else _fmt(v, nd)
            for v in x
        )
    x = float(x)
    if x.is_integer() and abs(x) < 1e9:
        return str(int(x))
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.{nd}g}"


def style_geotiffs(folder, depth_max: dict | None = None) -> list[dict]:
    """Write a ``.qml`` beside every probability / depth / speed GeoTIFF in ``folder``;
    returns ``[{name, href, qml, description}]`` for every GeoTIFF (qml None when unstyled).

    The style kind comes from the file stem (:func:`maplang.qml.style_for`); ramp limits from
    the raster unless ``depth_max`` gives them.

    Parameters
    ----------
    folder : str or os.PathLike
        Folder whose ``*.tif`` files are styled (not recursive).
    depth_max : dict, optional
        ``{stem: vmax}``: ramp 0 to ``vmax`` for those maps instead of the raster's range.

    Returns
    -------
    list of dict
        One row per GeoTIFF, sorted by name: ``name`` and ``href`` (the file name), ``qml``
        (the style's file name, or None) and ``description`` (of the known runout maps, else
        empty).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> import maplang
    >>> from maplang import Field, Grid
    >>> h = Field.from_numpy(np.array([[0.0, 0.5], [1.0, np.nan]]),
    ...                      like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = maplang.report(h, Path(d) / "h_max.tif")
    ...     _ = maplang.report(h, Path(d) / "dem.tif")
    ...     rows = style_geotiffs(d)
    >>> [(r["name"], r["qml"]) for r in rows]
    [('dem.tif', None), ('h_max.tif', 'h_max.qml')]
    """
    folder = Path(folder)
    rows = []
    for tif in sorted(folder.glob("*.tif")):
        kind = style_for(tif.stem)
        qml = None
        if kind is not None:
            vmax = (depth_max or {}).get(tif.stem)
            qml = write_qml(tif, kind, vmin=0.0 if vmax is not None else None, vmax=vmax).name
        rows.append(
            {
                "name": tif.name,
                "href": tif.name,
                "qml": qml,
                "description": _DESCRIPTIONS.get(tif.stem, ""),
            }
        )
    return rows


_DESCRIPTIONS = {
    "p_reach": "probability that the runout reaches the cell",
    "p_depth_0_2": "probability of a deposit of 0-2 m",
    "p_depth_2_4": "... 2-4 m",
    "p_depth_4_6": "... 4-6 m",
    "p_depth_gt_6": "... more than 6 m",
    "h_max_mean": "mean of the maximum flow height (m)",
    "h_max_sd": "its sd (m)",
    "v_max_mean": "mean of the maximum speed (m/s)",
    "v_max_sd": "its sd (m/s)",
    "dod_mean": "mean DEM of difference (m)",
    "dod_sd": "its sd (m)",
    "h_max": "maximum flow height (m)",
    "v_max": "maximum speed (m/s)",
    "h_final": "final flow thickness (m)",
    "deposit": "final thickness at rest (m)",
    "erosion": "bed lowering (m)",
    "dem_final": "eroded bed + final thickness (m)",
    "dod": "DEM of difference (m)",
}


def _render(template: str, out: Path, **ctx) -> Path:
    ctx.setdefault("version", _version)
    html = _env().get_template(template).render(**ctx)
    atomic_write_text(out, html)
    return out


def _zone_rows(zones: list[dict], thesis: dict | None, any_gt6: float | None) -> list[dict]:
    thesis = thesis or {}
    labels = {
        "p_reach": "P(reach) ≥ 0.8",
        "p_depth_0_2": "P(deposit 0–2 m) ≥ 0.8",
        "p_depth_2_4": "P(deposit 2–4 m) ≥ 0.8",
        "p_depth_4_6": "P(deposit 4–6 m) ≥ 0.8",
        "p_depth_gt_6": "P(deposit > 6 m) ≥ 0.8",
    }
    rows = []
    for z in zones:
        t = thesis.get(z["map"])
        rows.append(
            {
                "label": labels.get(z["map"], z["map"]),
                "ours": _pct(z["share"]),
                "thesis": _pct(t) if t is not None else "–",
            }
        )
    if any_gt6 is not None:
        t = thesis.get("p_depth_gt_6_any")
        rows.append(
            {
                "label": "any P(deposit > 6 m) > 0",
                "ours": _pct(any_gt6),
                "thesis": ("< " + _pct(t)) if t is not None else "–",
            }
        )
    return rows


def _pct(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{100 * float(x):.1f} %"


def write_mc_report(
    out_dir,
    summary: dict,
    *,
    figures: dict,
    parameters: dict | None = None,
    units: dict | None = None,
    distributions: dict | None = None,
    thesis_zones: dict | None = None,
    notes: list[str] | None = None,
    synthetic: str | None = None,
    config: str = "",
    depth_max: dict | None = None,
) -> Path:
    """Write ``out_dir/report.html`` for a Monte Carlo output folder; returns its path.

    summary: the ``summary.json`` dict of ``models/runout_mc.py`` (``table``, ``zones``,
    ``sampled_*``, ``p_h_max_D_ge_observed``, ``case``, ``samples``, ``h_reach_m``, and
    optionally ``zone_any_gt_6``); figures: ``{key: png path}`` as written by its
    ``_figures`` (keys ``p_*`` maps, ``hist_*``, ``cdf_*``, ``scatter_xi_delta``, ``mass_*``);
    parameters / units: ``{name: value}`` / ``{name: unit}`` of the model's parameters;
    distributions: ``{name: text}`` of the sampled parameters; thesis_zones: the thesis's
    shares ``{p_reach: 0.42, ...}``; notes: why rows stay off; synthetic: the SYNTHETIC
    banner's text. Writes the ``.qml`` styles of the folder's GeoTIFFs too.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The Monte Carlo output folder (its GeoTIFFs, CSV, Markdown and JSON files are listed).
    summary : dict
        The run's ``summary.json`` content (missing keys leave their sections empty).
    figures : dict
        ``{key: PNG path}`` of the figures to embed.
    parameters : dict, optional
        ``{name: value}`` of the model parameters.
    units : dict, optional
        ``{name: unit}`` of those parameters.
    distributions : dict, optional
        ``{name: description}`` of the sampled parameters' distributions.
    thesis_zones : dict, optional
        The thesis's zone shares, ``{map stem: share}``.
    notes : list of str, optional
        Remarks shown under the comparison tables.
    synthetic : str, optional
        Text of a banner marking synthetic input data.
    config : str, optional
        The case configuration, shown verbatim.
    depth_max : dict, optional
        ``{stem: vmax}`` ramp maxima for :func:`style_geotiffs`.

    Returns
    -------
    pathlib.Path
        ``out_dir/report.html``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     html = write_mc_report(d, {"case": "demo", "samples": 2}, figures={})
    ...     html.name, "Monte Carlo runout: demo" in html.read_text()
    ('report.html', True)
    """
    out_dir = Path(out_dir)
    geotiffs = style_geotiffs(out_dir, depth_max)
    units = units or {}
    table = []
    for r in summary.get("table", []):
        tm = r.get("thesis_mean")
        ratio = (r["mean"] / tm) if tm else None
        table.append(
            {
                "description": r["description"],
                "unit": r["unit"],
                "mean": _fmt(r["mean"]),
                "sd": _fmt(r["sd"]),
                "thesis_mean": _fmt(tm),
                "thesis_sd": _fmt(r.get("thesis_sd")),
                "ratio": _fmt(ratio, 2),
            }
        )
    dists = []
    for name, text in (distributions or {}).items():
        s = summary.get(f"sampled_{name}", {})
        dists.append(
            {
                "name": name,
                "dist": text,
                **{k: _fmt(s.get(k)) for k in ("mean", "sd", "min", "max")},
            }
        )
    p_obs = summary.get("p_h_max_D_ge_observed")
    if p_obs:
        p_obs = {k: _fmt(v) if k != "thesis" else v for k, v in p_obs.items()}
    titles = {
        "p_reach": "P(runout reaches)",
        "p_depth_0_2": "P(deposit 0–2 m)",
        "p_depth_2_4": "P(deposit 2–4 m)",
        "p_depth_4_6": "P(deposit 4–6 m)",
        "p_depth_gt_6": "P(deposit > 6 m)",
        "h_max_mean": "mean of max flow height",
        "v_max_mean": "mean of max speed",
    }
    maps = [_fig(figures[k], t) for k, t in titles.items() if k in figures]
    hist = [_fig(p, k[5:].replace("_", " ")) for k, p in figures.items() if k.startswith("hist_")]
    cdfs = [_fig(p, k[4:].replace("_", " ")) for k, p in figures.items() if k.startswith("cdf_")]
    scatter = (
        [_fig(figures["scatter_xi_delta"], "sampled xi and delta")]
        if "scatter_xi_delta" in figures
        else []
    )
    mass = [_fig(p, k[5:].replace("_", " ")) for k, p in figures.items() if k.startswith("mass_")]
    n_fig = len(maps) + len(hist) + len(cdfs) + len(scatter) + len(mass)
    params = [
        {"name": k, "value": _fmt(v) if not isinstance(v, str) else v, "unit": units.get(k, "")}
        for k, v in (parameters or {}).items()
    ]
    others = [
        p.name
        for p in sorted(out_dir.glob("*.csv"))
        + sorted(out_dir.glob("*.md"))
        + sorted(out_dir.glob("*.json"))
        if p.name != "report.html"
    ]
    return _render(
        "mc_report.html.j2",
        out_dir / "report.html",
        title=f"Monte Carlo runout: {summary.get('case', '')}",
        synthetic=synthetic,
        samples=summary.get("samples"),
        h_reach=summary.get("h_reach_m"),
        config=config,
        parameters=params,
        distributions=dists,
        table=table,
        p_obs=p_obs,
        zone_rows=_zone_rows(summary.get("zones", []), thesis_zones, summary.get("zone_any_gt_6")),
        notes=notes or [],
        maps=maps,
        histograms=hist,
        cdfs=cdfs,
        scatter=scatter,
        mass=mass,
        mass_text=summary.get("mass_text", ""),
        n_figures=n_fig,
        geotiffs=geotiffs,
        other_files=others,
        generator="models/runout_mc.py",
    )


def write_run_report(
    out_dir,
    dem=None,
    *,
    title: str = "Runout run",
    parameters: dict | None = None,
    release=None,
    points: dict | None = None,
    synthetic: str | None = None,
) -> Path:
    """Write ``out_dir/report.html`` for one runout run's folder; returns its path.

    Reads what ``models/runout.py`` wrote there: ``h_max.tif``, ``v_max.tif``, ``deposit.tif``,
    ``erosion.tif``, ``dod.tif`` (those present are mapped over the hillshade of ``dem``, a
    Field or a raster path, default none) and ``mass_balance.csv`` (volumes over time:
    volume_current, entrained_flow, outflow, and the relative error). Writes ``.qml`` styles
    beside the depth and speed GeoTIFFs. parameters: ``{name: value}`` shown in a table;
    release: thickness Field (outlined); points: ``{name: (x, y)}`` drawn on the maps.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The run's output folder; the figures go to ``out_dir/figures``.
    dem : Field or str or os.PathLike, optional
        Elevation under the maps (a path is read with :func:`maplang.readmap`).
    title : str, optional
        Page title and figure-title prefix (default ``"Runout run"``).
    parameters : dict, optional
        ``{name: value}`` of the run's parameters.
    release : Field, optional
        Release thickness (m), outlined on the maps.
    points : dict, optional
        ``{name: (x, y)}`` labelled points in map coordinates.
    synthetic : str, optional
        Text of a banner marking synthetic input data.

    Returns
    -------
    pathlib.Path
        ``out_dir/report.html``.

    Examples
    --------
    A folder without results gives a report with empty sections:

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     html = write_run_report(d, title="demo run")
    ...     html.name, "demo run" in html.read_text()
    ('report.html', True)
    """
    from .. import plot, readmap

    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    if isinstance(dem, str | Path):
        dem = readmap(dem)
    results = []
    maps = []
    for stem, label, cmap in (
        ("h_max", "maximum flow height (m)", "viridis_r"),
        ("v_max", "maximum speed (m/s)", "plasma"),
        ("deposit", "deposit thickness at rest (m)", "viridis_r"),
        ("erosion", "bed lowering by erosion (m)", "Blues"),
        ("dod", "DEM of difference (m)", "RdBu_r"),
    ):
        tif = out_dir / f"{stem}.tif"
        if not tif.exists():
            continue
        f = readmap(tif)
        a = f.to_numpy(mv=np.nan).astype(float)
        if np.isfinite(a).any():
            results.append({"name": f"largest {label}", "value": _fmt(float(np.nanmax(a)))})
        path = fig_dir / f"{stem}.png"
        plot.map_figure(
            f,
            dem,
            title=f"{title}: {label}",
            label=label,
            cmap=cmap,
            transparent=0.0,
            diverging=stem == "dod",
            release=release,
            points=points,
            path=path,
        )
        maps.append(_fig(path, label))
    mass = []
    mb = out_dir / "mass_balance.csv"
    if mb.exists():
        with open(mb, newline="") as fh:
            rows = list(csv.DictReader(fh))
        if rows:
            t = [float(r["t"]) for r in rows]
            series = {
                k: [float(r[k]) for r in rows]
                for k in ("volume_current", "entrained_flow", "outflow")
                if k in rows[0]
            }
            path = fig_dir / "mass_balance.png"
            plot.curves(
                t,
                series,
                xlabel="time (s)",
                ylabel="volume (m3 of flow)",
                title=f"{title}: mass balance",
                path=path,
            )
            mass.append(_fig(path, "volume of flow, entrained and outflow over time"))
            last = rows[-1]
            results += [
                {"name": "simulated time (s)", "value": _fmt(float(last["t"]))},
                {"name": "initial volume (m3)", "value": _fmt(float(last["volume_initial"]))},
                {"name": "final volume (m3)", "value": _fmt(float(last["volume_current"]))},
                {
                    "name": "largest relative mass error",
                    "value": _fmt(max(abs(float(r["rel_error"])) for r in rows)),
                },
            ]
    geotiffs = style_geotiffs(out_dir)
    params = [
        {"name": k, "value": _fmt(v) if not isinstance(v, str) else v}
        for k, v in (parameters or {}).items()
    ]
    others = [p.name for p in sorted(out_dir.glob("*.csv"))]
    return _render(
        "run_report.html.j2",
        out_dir / "report.html",
        title=title,
        synthetic=synthetic,
        parameters=params,
        results=results,
        maps=maps,
        mass=mass,
        n_figures=len(maps) + len(mass),
        geotiffs=geotiffs,
        other_files=others,
        generator="models/runout.py",
    )
