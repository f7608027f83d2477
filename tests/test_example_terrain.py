"""The terrain-analysis example runs through the CLI and its outputs agree with the operators."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import load_script

import maplang as ml

ROOT = Path(__file__).resolve().parents[1]


def test_terrain_example_cli(tmp_path):
    demo_dem = load_script("scripts/make_demo_dem.py").demo_dem
    dem = demo_dem(size=40, cellsize=10.0, seed=3)
    ml.report(dem, tmp_path / "dem.tif")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "maplang",
            str(ROOT / "models/examples/terrain_analysis.py"),
            "--set",
            f"dem={tmp_path / 'dem.tif'}",
            "--set",
            "smooth=0",
            "--out",
            str(tmp_path / "out"),
            "--quiet",
        ],
        check=True,
        env=env,
        cwd=tmp_path,
    )
    s = ml.readmap(tmp_path / "out" / "slope.tif")
    np.testing.assert_allclose(s.values, ml.slope(dem).values)
    area = ml.readmap(tmp_path / "out" / "upstream_area.tif")
    # every cell drains somewhere: the areas at pits add up to the whole map
    drain = ml.readmap(tmp_path / "out" / "ldd.tif")
    pits = drain.values == 5
    assert np.isclose(area.values[pits].sum(), dem.grid.cellarea * dem.values.size)
    steep = ml.readmap(tmp_path / "out" / "steep.tif")
    np.testing.assert_array_equal(steep.values == 1, np.degrees(np.arctan(s.values)) > 30.0)
