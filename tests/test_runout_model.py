"""The runout DynamicModel through the framework: inputs from files, outputs, balance log."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maplang import Field, Grid, readmap, report

ROOT = Path(__file__).resolve().parents[1]


def _case(tmp_path):
    n, dx = 16, 5.0
    grid = Grid.from_origin(500000.0, 4000000.0, dx, (n, n), crs="EPSG:32633")
    xx = np.mgrid[0:n, 0:n][1]
    dem = report(Field.from_numpy((n - xx) * dx * 0.5, like=grid), tmp_path / "dem.tif")
    rel = np.where((xx >= 2) & (xx < 5), 2.0, 0.0)
    rel[:2] = rel[-2:] = 0.0
    release = report(Field.from_numpy(rel, like=grid), tmp_path / "rel.tif")
    return dem, release, rel.sum() * dx * dx


@pytest.mark.parametrize("scheme", ["fv", "massmov2d"])
def test_model_cli_writes_outputs_and_balance(tmp_path, scheme):
    dem, release, vol0 = _case(tmp_path)
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "maplang",
        str(ROOT / "models" / "runout.py"),
        "--quiet",
        "--set",
        f"dem={dem}",
        "--set",
        f"release={release}",
        "--set",
        "erodible=0.5",
        "--set",
        f"scheme={scheme}",
        "--set",
        "t_end=6",
        "--set",
        "dt_report=2",
        "--set",
        "delta=20",
        "--set",
        "stop_speed=0",
        "--set",
        "stack_every=2",
        "--set",
        "outlet=edges",
        "--set",
        "points=P:500037.5:3999962.5",
        "--out",
        str(out),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    for name in ("h_max", "v_max", "h_final", "deposit", "erosion", "dem_final", "dod"):
        assert (out / f"{name}.tif").exists(), name
    rows = list(csv.DictReader(open(out / "mass_balance.csv")))
    assert len(rows) == 4 and float(rows[0]["volume_initial"]) == vol0
    assert max(abs(float(r["rel_error"])) for r in rows) < 1e-9
    h = readmap(out / "h_final.tif").to_numpy(mv=0.0)
    last = rows[-1]
    assert (
        h.sum() * 25.0 == float(last["volume_current"])
        or abs(h.sum() * 25.0 / float(last["volume_current"]) - 1) < 1e-12
    )
    assert any(p.name.startswith("h_") and p.name[2:6].isdigit() for p in out.iterdir())
    # point series (framework CSV): one row per master step (t = 2, 4, 6 s); the last is the
    # final state at the point's cell
    for name, tif in (("points_h", "h_final"), ("points_v", None)):
        table = list(csv.reader(open(out / f"{name}.csv")))
        assert table[0] == ["timestep", "P"] and [r[0] for r in table[1:]] == ["1", "2", "3"]
        if tif:
            final = readmap(out / f"{tif}.tif").values[7, 7]  # P: 37.5 m east, 37.5 m south
            assert float(table[-1][1]) == pytest.approx(final, rel=1e-12, abs=1e-15)


def test_model_cli_bad_parameter_names_it(tmp_path):
    dem, release, _ = _case(tmp_path)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "maplang",
            str(ROOT / "models" / "runout.py"),
            "--quiet",
            "--set",
            f"dem={dem}",
            "--set",
            f"release={release}",
            "--set",
            "xi=-5",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode != 0 and "xi" in proc.stderr
    assert not (tmp_path / "o" / "h_max.tif").exists()
