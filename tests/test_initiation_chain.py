"""scripts/initiation_chain.py: initiation -> release raster -> models/runout.py, end to end."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from maplang import readmap

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def chain_mod():
    spec = importlib.util.spec_from_file_location(
        "initiation_chain", REPO / "scripts" / "initiation_chain.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_chain_on_a_tiny_slope(tmp_path, chain_mod, monkeypatch):
    monkeypatch.chdir(REPO)
    out = tmp_path / "chain"
    # 8 x 4 cells of 5 m: 5 rows at 40 degrees above a 5 degree apron; 3 h of rain, 5 s runout
    s = chain_mod.synthetic(out, steps=3, runout_sets=("t_end=5.0",), rows=8, cols=4, slope_rows=5)
    fs = readmap(out / "initiation" / "fs_0003.tif").values
    zfs = readmap(out / "initiation" / "zfs_0003.tif").values
    rel = readmap(out / "release.tif")
    # the release is the failure depth of the unstable cells and nothing else
    expect = np.where(fs < 1.0, zfs, 0.0)
    np.testing.assert_array_equal(rel.values, expect)
    assert 0 < s["release_cells"] == np.count_nonzero(fs < 1.0) < fs.size
    vol = float(expect.sum() * 25.0)
    assert s["release_volume_m3"] == pytest.approx(vol, rel=1e-12)
    # mass handed over: the runout starts with exactly the release volume and keeps it
    with open(out / "runout" / "mass_balance.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert float(rows[0]["volume_initial"]) == pytest.approx(vol, rel=1e-12)
    assert float(rows[-1]["volume_current"]) == pytest.approx(vol, rel=1e-9)
    assert float(rows[-1]["t"]) == pytest.approx(5.0)
    for name in ("h_max", "v_max", "deposit", "h_final"):
        assert (out / "runout" / f"{name}.tif").exists()
    hmax = readmap(out / "runout" / "h_max.tif").values
    assert np.nanmax(hmax) > 0 and np.all(hmax >= expect - 1e-12)
    assert (
        json.loads((out / "chain.json").read_text())["runout_volume_initial_m3"]
        == s["runout_volume_initial_m3"]
    )


def test_chain_refuses_an_empty_folder(tmp_path, chain_mod):
    with pytest.raises(SystemExit, match="no fs_"):
        chain_mod.chain(tmp_path, tmp_path / "dem.tif", tmp_path / "out")
