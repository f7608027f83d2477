"""SHALSTAB against the PyPI ``shalstab`` package (1.0.3) on the Medellín DEM (722 x 1000, 2 m).

The package is installed only into a throw-away venv, ``.venv-shalstab/`` in the repository
(git-ignored), created on first use by this test (``pip install shalstab "numpy<2.3"``: its
pysheds 0.5 calls ``np.in1d``, gone in NumPy 2.4). ``scripts/shalstab_reference.py`` runs the
package there and saves its inputs and outputs as .npy under ``.venv-shalstab/ref-medellin/``,
reused by later runs. Set ``MAPLANG_SHALSTAB_PYTHON`` to use another interpreter that has
the package.

Checks: given the package's slope, contributing area, Catani thickness and rasterised geology,
maplang's ``shalstab_qcrit`` gives the same unconditional classes and critical-recharge class
in >= 99 % of the cells (measured: 100 %) and the same critical rainfall to 1e-4 relative in
99.9 % of the cells (the rest are float32 round-off where q_c is near 0). With maplang's own
Horn slope the agreement is reported (and bounded from below), and with each tool using its
own slope, flow routing and Catani depth the agreement and where it differs are reported
(``test_each_tool_with_its_own_slope_and_routing``).

Clean install (checked once: ``rm -rf .venv-shalstab``, ``PIP_NO_CACHE_DIR=1 pytest
tests/test_shalstab.py``): the venv is created, shalstab 1.0.3 and its dependencies come from
PyPI, the reference run is made and the tests pass (7.5 min on the shared 2-core machine, most
of it the install).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maplang import Field, accuflux, lddcreate, readmap, slope
from maplang.ops.stability import shalstab_class, shalstab_qcrit
from tests.conftest import shared_path

REPO = Path(__file__).resolve().parents[1]
VENV = REPO / ".venv-shalstab"
BOUNDS = (50.0, 100.0, 200.0, 400.0)  # mm/day


def _python() -> Path:
    env = os.environ.get("MAPLANG_SHALSTAB_PYTHON")
    if env:
        return Path(env)
    py = VENV / "bin" / "python"
    if not (VENV / "INSTALLED").exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        r = subprocess.run(
            [str(py), "-m", "pip", "install", "-q", "shalstab==1.0.3", "numpy<2.3"],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            pytest.fail(f"could not install the shalstab package into {VENV}:\n{r.stderr[-2000:]}")
        (VENV / "INSTALLED").write_text("shalstab==1.0.3\n")
    return py


@pytest.fixture(scope="module")
def ref():
    d = shared_path("data", "shalstab-medellin")
    out = VENV / "ref-medellin"
    if not (out / "DONE").exists():
        py = _python()
        r = subprocess.run(
            [
                str(py),
                str(REPO / "scripts" / "shalstab_reference.py"),
                str(d / "dem.tif"),
                str(d / "geology.geojson"),
                str(out),
            ],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            pytest.fail(f"shalstab reference run failed:\n{r.stderr[-3000:]}")
    arrays = {p.stem: np.load(p) for p in out.glob("*.npy")}
    arrays["dem"] = readmap(d / "dem.tif")
    return arrays


def _classes(q_mm_day, uncond):
    """Common class code: 1 uncond. stable, 2 uncond. unstable, 10 + graded q_c class."""
    graded = 10 + np.searchsorted(BOUNDS, q_mm_day, "right")
    return np.where(uncond == 1, 1, np.where(uncond == 2, 2, graded))


def _ours(ref, slope_rad):
    dem = ref["dem"]

    def f(a):
        return Field.from_numpy(a, like=dem)

    q, unc = shalstab_qcrit(
        f(np.degrees(slope_rad)),
        f(ref["area"]),
        dem.grid.cellsize,
        f(ref["thickness"]),
        f(ref["cohesion"] * 1e3),
        f(np.degrees(ref["phi"])),
        f(ref["gamma"] * 1e3 / 9.81),
        f(ref["ks"] * ref["thickness"] * np.cos(slope_rad)),
        rho_w=1000.0,
    )
    u = np.where(unc.values == 9, 1, np.where(unc.values == 1, 2, 0))
    return q.values * 86.4e6, u, q, unc


def test_same_class_given_same_slope_and_area(ref):
    q, u, qf, uf = _ours(ref, ref["slope_rad"])
    ref_u = np.nan_to_num(ref["uncond"], nan=0.0)
    valid = ~np.isnan(ref["slope_rad"]) & ~np.isnan(ref["cohesion"]) & (ref["area"] > 0)
    assert valid.sum() > 600_000
    ours = _classes(q, u)[valid]
    theirs = _classes(ref["qcrit"], ref_u)[valid]
    assert (ours == theirs).mean() >= 0.99
    assert (u[valid] == ref_u[valid]).mean() >= 0.999
    cond = valid & (ref_u == 0)
    rel = np.abs(q[cond] - ref["qcrit"][cond]) / np.abs(ref["qcrit"][cond])
    assert np.percentile(rel, 99.9) < 1e-4
    # and the module's own class map holds the same grading
    cls = shalstab_class(qf, uf, BOUNDS).values[cond]
    assert np.all(cls == 2 + np.searchsorted(BOUNDS, q[cond], "right"))


def _agreement(ref, slope_rad, area, thickness):
    """Class agreement with the package and where the differences are."""
    dem = ref["dem"]

    def f(a):
        return Field.from_numpy(a, like=dem)

    q, unc = shalstab_qcrit(
        f(np.degrees(slope_rad)),
        f(area),
        dem.grid.cellsize,
        f(thickness),
        f(ref["cohesion"] * 1e3),
        f(np.degrees(ref["phi"])),
        f(ref["gamma"] * 1e3 / 9.81),
        f(ref["ks"] * thickness * np.cos(slope_rad)),
        rho_w=1000.0,
    )
    u = np.where(unc.values == 9, 1, np.where(unc.values == 1, 2, 0))
    ref_u = np.nan_to_num(ref["uncond"], nan=0.0)
    valid = ~np.isnan(ref["slope_rad"]) & ~np.isnan(ref["cohesion"]) & (ref["area"] > 0)
    valid &= ~np.isnan(slope_rad)
    ours, theirs = _classes(q.values * 86.4e6, u), _classes(ref["qcrit"], ref_u)
    differ = valid & (ours != theirs)
    return {
        "agree": 1 - differ.sum() / valid.sum(),
        "uncond_agree": (u == ref_u)[valid].mean(),
        # share of the differing cells where either tool says "unconditional"
        "uncond_involved": ((u != 0) | (ref_u != 0))[differ].mean() if differ.any() else 0.0,
        "by_package_class": {
            int(c): float((ours == theirs)[valid & (theirs == c)].mean())
            for c in np.unique(theirs[valid])
        },
    }


def test_own_slope_agreement_reported(ref):
    """maplang's Horn slope, everything else the package's: the slope alone moves few cells."""
    r = _agreement(ref, np.arctan(slope(ref["dem"]).values), ref["area"], ref["thickness"])
    print(f"SHALSTAB, maplang Horn slope (package's area and thickness): {r}")
    assert r["agree"] > 0.97 and r["uncond_involved"] > 0.5


def test_each_tool_with_its_own_slope_and_routing(ref):
    """maplang: Horn slope, lddcreate + accuflux area, Catani thickness from its own slope (what
    ``models/initiation.py method=shalstab depth=catani`` does) vs the package's own.

    Findings (printed): with the package's slope but maplang's D8 routing the classes agree in
    ~99.99 % of the cells (pysheds D8 and lddcreate pick the same directions except on flats);
    Horn vs central-difference slope moves ~1 % (cells near a class bound: median slope
    difference ~0.5 deg there vs 0.06 deg elsewhere). The big difference is the soil depth: the
    package's Catani depth is normalised by the map's steepest slope, and its central
    differences run across the DEM's nodata border (~6800 cells steeper than 80 deg there, the
    steepest 90 deg next to nodata), so its depth is ~4.5 m nearly everywhere, while Horn's
    steepest (MV neighbours filled by the window mean) is ~70 deg (depth 0.2..4.5 m, median
    ~3.8 m); thinner soil gains relative cohesion, so the package's "unconditionally unstable"
    cells are conditional in maplang. Measured: 82.0 % of the cells agree; 97.9 % of the
    differing cells involve an unconditional class; none of the differences is at the edges.
    """
    from models.initiation import catani_depth

    dem = ref["dem"]
    pkg_slope_deg = np.degrees(np.nanmax(ref["slope_rad"]))
    ldd = lddcreate(dem)
    area = accuflux(ldd, Field.full(dem.grid.cellarea, dem)).values
    routing = _agreement(ref, ref["slope_rad"], area, ref["thickness"])
    print(f"SHALSTAB, package slope + maplang lddcreate/accuflux: {routing}")
    assert routing["agree"] > 0.999
    horn = np.arctan(slope(dem).values)
    thick = catani_depth(Field.from_numpy(np.degrees(horn), like=dem)).values
    own = _agreement(ref, horn, area, thick)
    print(
        f"SHALSTAB, each tool its own slope/routing/Catani depth: {own}; steepest slope: "
        f"package {pkg_slope_deg:.2f} deg, maplang {np.degrees(np.nanmax(horn)):.2f} deg; "
        f"median depth package {np.nanmedian(ref['thickness']):.2f} m, maplang "
        f"{np.nanmedian(thick):.2f} m"
    )
    # the documented cause: the package's steepest 'slope' is a spurious ~90 deg cell
    assert pkg_slope_deg > 89.0 > np.degrees(np.nanmax(horn))
    assert np.nanmedian(ref["thickness"]) > np.nanmedian(thick)
    assert own["agree"] < routing["agree"] and own["uncond_involved"] > 0.9
    # stable cells stay stable; the package's unconditionally unstable ones (class 2) move
    assert own["by_package_class"][1] > 0.99 and own["by_package_class"][2] < 0.5
    assert own["agree"] > 0.7
