"""QGIS styles (maplang/qml.py): valid XML naming the band and the value range of the raster."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from maplang import Field, Grid, report
from maplang.qml import style_for, write_qml


@pytest.fixture()
def rasters(tmp_path):
    g = Grid.from_origin(500000.0, 1000020.0, 2.0, (6, 8), crs="EPSG:32643")
    rng = np.random.default_rng(1)
    p = rng.uniform(0.0, 0.7, g.shape)
    h = rng.uniform(0.0, 3.25, g.shape)
    h[0, 0] = 4.5
    pt = report(Field.from_numpy(p, like=g), tmp_path / "p_reach.tif")
    ht = report(Field.from_numpy(h, like=g), tmp_path / "h_max_mean.tif")
    return pt, ht


def _parse(path):
    text = path.read_text()
    assert text.startswith("<!DOCTYPE qgis")
    return ET.fromstring(text.split("\n", 1)[1])


def test_probability_style(rasters):
    pt, _ = rasters
    q = write_qml(pt, "probability")
    assert q == pt.with_suffix(".qml") and q.exists()
    root = _parse(q)
    assert root.tag == "qgis"
    rr = root.find("pipe/rasterrenderer")
    assert rr.get("type") == "singlebandpseudocolor" and rr.get("band") == "1"
    # the ramp is 0-1 whatever the raster holds (its max is 0.7 here)
    assert float(rr.get("classificationMin")) == 0.0 and float(rr.get("classificationMax")) == 1.0
    shader = rr.find("rastershader/colorrampshader")
    assert float(shader.get("minimumValue")) == 0.0 and float(shader.get("maximumValue")) == 1.0
    items = shader.findall("item")
    values = [float(i.get("value")) for i in items]
    assert values[0] == 0.0 and values[-1] == 1.0 and values == sorted(values)
    assert items[0].get("alpha") == "0" and items[-1].get("alpha") == "255"  # 0: transparent
    assert all(i.get("color").startswith("#") and len(i.get("color")) == 7 for i in items)
    props = {o.get("name"): o.get("value") for o in root.iter("Option") if o.get("name")}
    assert props["maplang:band_name"] == "p_reach" and props["maplang:kind"] == "probability"


def test_depth_style_takes_the_raster_range(rasters):
    _, ht = rasters
    q = write_qml(ht, "depth", band_name="mean max flow height")
    rr = _parse(q).find("pipe/rasterrenderer")
    assert float(rr.get("classificationMin")) == 0.0
    assert float(rr.get("classificationMax")) == pytest.approx(4.5)
    legend = rr.find("rastershader/colorrampshader/legendSettings")
    assert legend.get("suffix") == " m" and "mean max flow height" in legend.get("title")
    q2 = write_qml(ht, "depth", vmin=0.0, vmax=8.0, stops=3)
    sh = _parse(q2).find("pipe/rasterrenderer/rastershader/colorrampshader")
    assert [float(i.get("value")) for i in sh.findall("item")] == [0.0, 4.0, 8.0]


def test_bad_kind_and_kinds_of_names(rasters):
    with pytest.raises(ValueError, match="kind must be one of"):
        write_qml(rasters[0], "colour")
    assert style_for("p_depth_0_2") == "probability"
    assert style_for("h_max_sd") == "depth" and style_for("dod_mean") == "depth"
    assert style_for("v_max_mean") == "speed" and style_for("dem") is None
