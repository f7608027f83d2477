"""maplang.plot: figures are built headless, carry the right data and save as PNG."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from maplang import Field, Grid, GridMismatchError
from maplang import plot as P

PNG = b"\x89PNG\r\n\x1a\n"


def grid(shape=(20, 30), cell=5.0):
    return Grid.from_origin(361000.0, 71400.0, cell, shape, crs="EPSG:32610")


def test_hillshade_matches_lambert_on_planes():
    g = grid()
    x, y = np.meshgrid(g.xcoords(), g.ycoords())
    a, b = 0.4, -0.3  # rises east and south: faces north-west, towards the default sun
    z = Field.from_numpy(a * x + b * y, like=g)
    hs = P.hillshade(z)
    n = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1)
    alt, az = math.radians(45), math.radians(315)
    light = np.array([math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)])
    np.testing.assert_allclose(hs, float(n @ light), atol=1e-12)
    away = P.hillshade(Field.from_numpy(-(a * x + b * y), like=g))
    assert np.all(away < hs)
    zz = a * x + b * y
    zz[3, 4] = np.nan
    assert np.isnan(P.hillshade(Field.from_numpy(zz, like=g))[3, 4])
    # a missing column at the map edge must not shade its neighbour as a cliff
    zz = a * x + b * y
    zz[:, -1] = np.nan
    edge = P.hillshade(Field.from_numpy(zz, like=g))
    assert np.isnan(edge[:, -1]).all()
    np.testing.assert_allclose(edge[1:-1, :-2], float(n @ light), atol=1e-12)


def test_map_figure_axes_colourbar_scalebar_and_png(tmp_path):
    g = grid()
    x, y = np.meshgrid(g.xcoords(), g.ycoords())
    dem = Field.from_numpy(0.2 * x - 0.1 * y, like=g)
    d = np.zeros(g.shape)
    d[5:9, 5:12] = 2.0
    d[12:15, 20:25] = -3.0
    d[0, 0] = np.nan
    dod = Field.from_numpy(d, like=g)
    out = tmp_path / "sub" / "dod"
    fig = P.map_figure(
        dod,
        dem,
        title="DoD",
        label="elevation change (m)",
        diverging=True,
        transparent=0.0,
        outline=dod > 1.0,
        outline_label="observed",
        path=out,
    )
    assert isinstance(fig, Figure)
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == PNG and png.stat().st_size > 5000
    ax = fig.axes[0]
    w, s, e, n = g.bounds
    assert ax.get_xlim() == (w, e) and ax.get_ylim() == (s, n)
    assert ax.get_xlabel().startswith("easting x (m)") and ax.get_title() == "DoD"
    cbar_axes = [a for a in fig.axes if a is not ax]
    assert cbar_axes and cbar_axes[0].get_ylabel() == "elevation change (m)"
    images = ax.get_images()
    assert len(images) == 2  # hillshade + data
    lo, hi = images[1].get_clim()
    assert lo == -3.0 and hi == 3.0  # diverging: symmetric about 0
    shown = images[1].get_array()
    assert shown.mask[0, 0] and shown.mask[1, 1] and not shown.mask[6, 6]  # MV, 0 hidden
    bars = [a for a in ax.artists if type(a).__name__ == "AnchoredSizeBar"]
    assert len(bars) == 1
    assert bars[0].txt_label.get_text() == "20 m"  # 150 m wide map -> 1-2-5 length ~ 30 m
    assert ax.get_legend().get_texts()[0].get_text() == "observed"


def test_map_figure_categories_and_grid_check():
    g = grid((6, 8))
    codes = np.zeros(g.shape, np.int32)
    codes[1:3, 1:3] = 1
    codes[4, 4] = 2
    cm = Field.from_numpy(codes, like=g)
    cats = {0: ("TN", "white"), 1: ("TP", "green"), 2: ("FP", "orange"), 3: ("FN", "red")}
    fig = P.map_figure(cm, categories=cats, scalebar=False)
    legend = [a for a in fig.axes[0].artists if type(a).__name__ == "Legend"][0]
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["TN", "TP", "FP", "FN"]
    assert len(fig.axes) == 1  # legend, no colour bar
    with pytest.raises(GridMismatchError, match="field and dem"):
        P.map_figure(cm, Field.from_numpy(np.zeros((3, 3)), like=grid((3, 3))))


def test_histogram_fitted_normal(rng, tmp_path):
    v = rng.normal(5.39, 0.49, 2000)
    v[:5] = np.nan
    fig = P.histogram(v, xlabel="max height at D (m)", path=tmp_path / "h.png")
    assert (tmp_path / "h.png").read_bytes()[:8] == PNG
    ax = fig.axes[0]
    line = ax.get_lines()[0]
    xs, ys = line.get_data()
    fin = v[np.isfinite(v)]
    mu, sd = fin.mean(), fin.std()
    np.testing.assert_allclose(ys, np.exp(-0.5 * ((xs - mu) / sd) ** 2) / (sd * np.sqrt(2 * np.pi)))
    heights = [p.get_height() for p in ax.patches]
    widths = [p.get_width() for p in ax.patches]
    assert sum(h * w for h, w in zip(heights, widths, strict=True)) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="no finite"):
        P.histogram([np.nan])


def test_cdf_and_field_input(rng):
    g = grid((10, 10))
    a = rng.uniform(0, 1, g.shape)
    a[0] = np.nan
    fig = P.cdf(Field.from_numpy(a, like=g), xlabel="p")
    xs, fs = fig.axes[0].get_lines()[0].get_data()
    np.testing.assert_allclose(xs, np.sort(a[1:].ravel()))
    np.testing.assert_allclose(fs, np.arange(1, 91) / 90)


def test_scatter_reports_correlation():
    x = np.arange(50.0)
    y = 2 * x + np.sin(x)
    fig = P.scatter(x, y, xlabel="xi", ylabel="delta", c=x, clabel="sample")
    r = np.corrcoef(x, y)[0, 1]
    assert f"r = {r:.3f}" in fig.axes[0].get_title()
    with pytest.raises(ValueError, match="pair up"):
        P.scatter([1, 2], [1])


def test_curves_and_roc():
    s = np.linspace(0, 100, 11)
    fig = P.curves(
        s,
        {"h": s * 0.1, "v": s * 0.2},
        xlabel="s (m)",
        hlines={"thr": 0.5},
        vlines={"runout": 80.0, "none": float("nan")},
    )
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["h", "v", "thr", "runout"]
    with pytest.raises(ValueError, match="'h'"):
        P.curves(s, {"h": s[:3]})
    fig = P.roc_figure([0, 0.5, 1], [0, 0.9, 1], auc=0.7)
    assert "AUC = 0.700" in fig.axes[0].get_legend().get_texts()[0].get_text()
