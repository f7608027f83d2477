"""report.html (maplang/report): a tiny Monte Carlo run's report and a single run's report are
self-contained (figures embedded as PNG data URIs that decode), link every GeoTIFF (with its
.qml), carry the thesis comparison, and every figure loads in headless Chromium."""

from __future__ import annotations

import base64
import csv
import importlib.util
import json
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from maplang import Field, Grid, report
from maplang.framework.runner import RunOptions, run_model
from maplang.report import embed_png, write_run_report

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


def _builder():
    if "build_synthetic_cases" in sys.modules:
        return sys.modules["build_synthetic_cases"]
    spec = importlib.util.spec_from_file_location(
        "build_synthetic_cases", ROOT / "scripts" / "build_synthetic_cases.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["build_synthetic_cases"] = mod
    spec.loader.exec_module(mod)
    return mod


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.links, self.body = [], [], {}

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a)
        elif tag == "a":
            self.links.append(a.get("href"))
        elif tag == "body":
            self.body = a


def _page(path: Path) -> _Page:
    p = _Page()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def _check_self_contained(html: Path) -> _Page:
    page = _page(html)
    assert page.imgs and int(page.body["data-figures"]) == len(page.imgs)
    for img in page.imgs:
        src = img["src"]
        assert src.startswith("data:image/png;base64,"), src[:40]
        assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG
    for href in page.links:  # every link is a file beside the report, none remote
        assert "://" not in href and (html.parent / href).exists(), href
    return page


@pytest.fixture(scope="module")
def mc_out(tmp_path_factory):
    B = _builder()
    base = tmp_path_factory.mktemp("mc")
    folder = B.write_case(B.tiny_geometry(), base)
    meta = json.loads((folder / "case.json").read_text())
    d, r = meta["points"]["D"], meta["points"]["R"]
    toml = base / "tiny.toml"
    toml.write_text(f"""
[parameters]
case_name = "tiny SYNTHETIC"
dem = "{folder / "dem.tif"}"
release = "{folder / "release.tif"}"
erodible = "{folder / "erodible.tif"}"
zones = "{folder / "zones.tif"}"
reference = "{ROOT / "data" / "peringalam" / "case.json"}"
points = "D:{d["x"]}:{d["y"]};R:{r["x"]}:{r["y"]}"
observed_depth_D = 1.0
t_end = 15.0

[uncertain]
xi = {{ dist = "truncnormal", mean = 250.0, sd = 15.0, min = 100.0, max = 600.0 }}
delta = {{ dist = "truncnormal", mean = 30.0, sd = 4.0, min = 0.0, max = 40.0 }}
""")
    out = base / "out"
    opts = RunOptions(samples=4, seed=5, out=str(out), config=str(toml), quiet=True)
    assert run_model(ROOT / "models" / "runout_mc.py", opts) == 0
    return out


def test_mc_report_self_contained(mc_out):
    html = mc_out / "report.html"
    page = _check_self_contained(html)
    text = html.read_text(encoding="utf-8")
    run = json.loads((mc_out / "run.json").read_text())
    d, r = run["parameters"]["points"]  # the Points parameter, listed as name:x:y
    assert f"{d[0]}:{d[1]:.10g}:{d[2]:.10g}; {r[0]}:{r[1]:.10g}:{r[2]:.10g}" in text
    tifs = sorted(p.name for p in mc_out.glob("*.tif"))
    assert len(tifs) >= 11 and set(tifs) <= set(page.links)
    for t in tifs:  # every probability / depth / speed map has its style, linked
        assert (mc_out / t).with_suffix(".qml").exists() and t[:-4] + ".qml" in page.links
    # figures: 5 probability maps, 2 mean maps, histograms and CDFs, scatter, mass balance
    summary = json.loads((mc_out / "summary.json").read_text())
    assert len(page.imgs) == len(summary["figures"])
    alts = [i["alt"] for i in page.imgs]
    assert "P(runout reaches)" in alts and "sampled xi and delta" in alts
    assert any(a.startswith("mass_error") or "mass error" in a for a in alts)
    # the thesis's Table 4.3 and zone shares sit beside ours
    assert "5.39" in text and "26.5" in text and "42.0 %" in text and "28.0 %" in text
    assert "truncnormal" in text and "SYNTHETIC" in text
    md = (mc_out / "summary.md").read_text()
    assert "| thesis |" in md and "42.0 %" in md


def _chromium_figures(html: Path) -> tuple[int, int, int]:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip(
            "headless Chromium not installed (Debian package 'chromium'; .ci/run installs it)"
        )
    res = subprocess.run(
        [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=10000",
            "--dump-dom",
            html.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    body = re.search(r"<body[^>]*>", res.stdout).group(0)
    loaded = re.search(r'data-figures-loaded="(\d+)/(\d+)"', body)
    assert loaded, f"the page's load script did not run: {body}"
    expected = int(re.search(r'data-figures="(\d+)"', body).group(1))
    return int(loaded.group(1)), int(loaded.group(2)), expected


def test_mc_report_in_chromium(mc_out):
    ok, total, expected = _chromium_figures(mc_out / "report.html")
    assert total == expected > 0 and ok == total


@pytest.fixture()
def run_out(tmp_path):
    g = Grid.from_origin(700000.0, 1070000.0, 2.0, (12, 20), crs="EPSG:32643")
    x = np.arange(20) * 2.0
    dem = Field.from_numpy(np.tile(100.0 - 0.5 * x, (12, 1)) + np.zeros((12, 20)), like=g)
    h = np.zeros((12, 20))
    h[4:8, 10:16] = 1.5
    report(dem, tmp_path / "dem.tif")
    for name, a in (("h_max", h), ("v_max", 3 * h), ("deposit", 0.5 * h), ("dod", 0.5 * h)):
        report(Field.from_numpy(a, like=g), tmp_path / f"{name}.tif")
    with open(tmp_path / "mass_balance.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["t", "volume_initial", "entrained_flow", "outflow", "volume_current", "rel_error"]
        )
        for t in range(6):
            w.writerow([t, 10.0, 2.0 * t, 0.0, 10.0 + 2.0 * t, 1e-15 * t])
    return tmp_path


def test_run_report(run_out):
    html = write_run_report(
        run_out,
        run_out / "dem.tif",
        title="test run",
        parameters={"xi": 250.0, "scheme": "fv"},
        points={"D": (700031.0, 1069989.0)},
    )
    page = _check_self_contained(html)
    assert len(page.imgs) == 5  # 4 maps + mass balance
    text = html.read_text(encoding="utf-8")
    assert "final volume (m3)" in text and "<td>20</td>" in text  # 10 + 2 * 5
    for name in ("h_max", "v_max", "deposit", "dod"):
        assert (run_out / f"{name}.qml").exists() and f"{name}.qml" in page.links
    ok, total, expected = _chromium_figures(html)
    assert total == expected == 5 and ok == 5


def test_embed_png_rejects_other_files(tmp_path):
    p = tmp_path / "x.png"
    p.write_text("not a png")
    with pytest.raises(ValueError, match="not a PNG"):
        embed_png(p)
