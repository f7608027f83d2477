"""QGIS layer styles (``.qml``) written beside probability and depth GeoTIFFs.

QGIS loads ``name.qml`` automatically when it opens ``name.tif`` from the same folder, so the
Monte Carlo maps open already styled: a single-band pseudocolour renderer on band 1 with an
interpolated colour ramp between a fixed minimum and maximum (probability 0-1, depth 0 to the
raster's maximum in m). Values at or below ``transparent_below`` are drawn fully transparent
(no material / probability 0), like the report's figures.

The file is QGIS's XML style format (``<qgis>`` root, ``pipe/rasterrenderer`` of type
``singlebandpseudocolor``, ``rastershader/colorrampshader`` with one ``item`` per ramp stop),
built with :mod:`xml.etree.ElementTree`; the ramp's colours are sampled from a Matplotlib
colormap. The band's name, quantity and unit are recorded in the renderer's legend settings
and in ``customproperties`` (``maplang:band_name``, ``maplang:unit``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from matplotlib import colormaps, colors

from .atomic import atomic_write_text

__all__ = ["KINDS", "write_qml", "style_for"]

#: default styles: (colormap, unit, label)
KINDS = {
    "probability": ("YlOrRd", "", "probability"),
    "depth": ("viridis_r", "m", "depth (m)"),
    "speed": ("plasma", "m/s", "speed (m/s)"),
}


def style_for(name: str) -> str | None:
    """The style kind of a Monte Carlo/runout map name (``p_*`` probability; ``h_*``,
    ``deposit*``, ``dod*``, ``erosion*`` depth; ``v_*`` speed), or None.

    Parameters
    ----------
    name : str
        The map's file stem (no folder, no suffix).

    Returns
    -------
    str or None
        A key of :data:`KINDS`, or None for a map that gets no style.

    Examples
    --------
    >>> [style_for(n) for n in ("p_runout", "deposit_mean", "v_max", "dem")]
    ['probability', 'depth', 'speed', None]
    """
    if name.startswith("p_"):
        return "probability"
    if name.startswith(("h_", "deposit", "dod", "erosion")):
        return "depth"
    if name.startswith("v_"):
        return "speed"
    return None


def write_qml(
    tif,
    kind: str,
    vmin: float | None = None,
    vmax: float | None = None,
    *,
    band: int = 1,
    band_name: str | None = None,
    stops: int = 6,
    transparent_below: float | None = 0.0,
) -> Path:
    """Write ``<tif stem>.qml`` beside ``tif``; returns its path.

    kind: ``"probability"`` (ramp 0-1 unless told), ``"depth"`` (m) or ``"speed"`` (m/s);
    vmin/vmax: ramp limits (default: 0-1 for probability, else 0 and the raster's maximum,
    read with rasterio); band: band number; band_name: the band's name in the style (default
    the file's stem); stops: colour-ramp stops; transparent_below: values <= this are drawn
    transparent (None: none).

    Parameters
    ----------
    tif : str or os.PathLike
        The GeoTIFF to style; it is read (rasterio) only when ``vmin`` or ``vmax`` is None.
    kind : {"probability", "depth", "speed"}
        Style kind (colour map, unit and label from :data:`KINDS`).
    vmin, vmax : float, optional
        Ramp limits in the map's unit; default 0-1 for probability, otherwise
        ``min(0, raster minimum)`` and the raster maximum. Equal limits are widened
        (by 1 for probability, 1e-3 otherwise).
    band : int, optional
        Band number styled (default 1).
    band_name : str, optional
        Band name recorded in the style (default the file's stem).
    stops : int, optional
        Colour-ramp stops, evenly spaced from ``vmin`` to ``vmax`` (at least 2; default 6).
    transparent_below : float or None, optional
        Stops at or below this value are fully transparent (default 0; None: none).

    Returns
    -------
    pathlib.Path
        ``tif`` with the suffix ``.qml``.

    Raises
    ------
    ValueError
        ``kind`` is not a key of :data:`KINDS`.

    Examples
    --------
    >>> import tempfile
    >>> import xml.etree.ElementTree as ET
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     q = write_qml(Path(d) / "p_runout.tif", "probability", 0.0, 1.0, stops=3)
    ...     stops = [(i.get("value"), i.get("alpha")) for i in ET.parse(q).iter("item")]
    >>> q.name, stops  # the stop at 0 is transparent
    ('p_runout.qml', [('0', '0'), ('0.5', '255'), ('1', '255')])
    """
    if kind not in KINDS:
        raise ValueError(f"write_qml: kind must be one of {sorted(KINDS)}, got {kind!r}")
    tif = Path(tif)
    cmap_name, unit, label = KINDS[kind]
    if vmin is None or vmax is None:
        lo, hi = _raster_range(tif, band)
        if kind == "probability":
            lo, hi = 0.0, 1.0
        vmin = lo if vmin is None else vmin
        vmax = hi if vmax is None else vmax
    vmin, vmax = float(vmin), float(vmax)
    if not vmax > vmin:
        vmax = vmin + (1.0 if kind == "probability" else 1e-3)
    band_name = band_name or tif.stem
    cmap = colormaps[cmap_name]

    root = ET.Element("qgis", version="3.28.0", styleCategories="AllStyleCategories")
    props = ET.SubElement(ET.SubElement(root, "customproperties"), "Option", type="Map")
    for key, val in (
        ("maplang:band_name", band_name),
        ("maplang:unit", unit),
        ("maplang:kind", kind),
    ):
        ET.SubElement(props, "Option", name=key, type="QString", value=val)
    pipe = ET.SubElement(root, "pipe")
    rr = ET.SubElement(
        pipe,
        "rasterrenderer",
        type="singlebandpseudocolor",
        band=str(band),
        opacity="1",
        alphaBand="-1",
        nodataColor="",
        classificationMin=_num(vmin),
        classificationMax=_num(vmax),
    )
    ET.SubElement(rr, "rasterTransparency")
    ET.SubElement(rr, "minMaxOrigin")  # fixed limits: QGIS keeps classificationMin/Max
    shader = ET.SubElement(
        ET.SubElement(rr, "rastershader"),
        "colorrampshader",
        colorRampType="INTERPOLATED",
        classificationMode="1",
        clip="0",
        minimumValue=_num(vmin),
        maximumValue=_num(vmax),
        labelPrecision="2",
    )
    ET.SubElement(
        shader,
        "legendSettings",
        useContinuousLegend="1",
        prefix="",
        suffix=f" {unit}" if unit else "",
        title=f"{band_name}: {label}",
    )
    for v in np.linspace(vmin, vmax, max(2, int(stops))):
        frac = (v - vmin) / (vmax - vmin)
        alpha = 0 if transparent_below is not None and v <= transparent_below else 255
        ET.SubElement(
            shader,
            "item",
            value=_num(v),
            label=f"{v:.3g}",
            color=colors.to_hex(cmap(frac)),
            alpha=str(alpha),
        )
    ET.SubElement(pipe, "brightnesscontrast", brightness="0", contrast="0")
    ET.SubElement(pipe, "huesaturation", saturation="0", grayscaleMode="0", colorizeOn="0")
    ET.SubElement(root, "blendMode").text = "0"
    ET.indent(root)
    out = tif.with_suffix(".qml")
    atomic_write_text(
        out,
        "<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n"
        + ET.tostring(root, encoding="unicode")
        + "\n",
    )
    return out


def _raster_range(tif: Path, band: int) -> tuple[float, float]:
    import rasterio

    with rasterio.open(tif) as ds:
        a = ds.read(band, masked=True).astype(float).filled(np.nan)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 0.0, 1.0
    return min(0.0, float(a.min())), float(a.max())


def _num(v: float) -> str:
    return f"{v:.6g}"
