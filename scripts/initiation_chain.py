"""Chain initiation -> runout: unstable cells of an initiation run become the release raster.

Release thickness (m) = the depth of minimum FS (``zfs``, measured vertically as the
initiation model reports it and as ``models/runout.py`` reads ``release``) where FS < 1 at the
chosen step, 0 elsewhere. The failed soil is part of the DEM's surface, so the runout runs with
``release_in_dem=true`` (its bed is the DEM minus the release). Both models run through
``python -m maplang``'s entry point (in this process). Writes OUT/release.tif,
OUT/chain.json (release cells and volume, the runout's initial volume from its
``mass_balance.csv``, and the run times) and the runout outputs under OUT/runout::

    python -m maplang models/runout.py --set dem=DEM --set release=OUT/release.tif \\
        --set release_in_dem=true --out OUT/runout

Usage::

    python scripts/initiation_chain.py INIT_OUT DEM [--step N] [--out DIR] [--runout-set K=V ...]
    python scripts/initiation_chain.py --synthetic [--out DIR]   # whole chain on a test slope

``--synthetic`` builds a 24 x 10 DEM (5 m cells): a 40 degree slope above a 5 degree runout
apron, one soil zone (c' 4 kPa, phi' 35 deg, 20 kN/m3, K_s 1e-5 m/s, D0 1e-4 m2/s, 1.5 m with
the water table at its base), rain 0.9 K_s for 12 h in 1 h steps with the Iverson method;
then the release raster and the runout (Voellmy, t_end 60 s). About a minute on one core.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from maplang import Field, Grid, readmap, report
from maplang.__main__ import main as maplang_main

REPO = Path(__file__).resolve().parents[1]
INITIATION = REPO / "models" / "initiation.py"
RUNOUT = REPO / "models" / "runout.py"

SYNTHETIC_ZONES = """# one soil zone of the synthetic chain case (scripts/initiation_chain.py)
[zones.1]
cohesion = 4000.0
phi = 35.0
gamma_s = 20000.0
ks = 1.0e-5
d0 = 1.0e-4
"""


def release_from(init_out: Path, step: int) -> Field:
    """Release thickness: zfs where fs < 1 at ``step``, 0 elsewhere (MV where fs is MV)."""
    fs = readmap(init_out / f"fs_{step:04d}.tif")
    zfs = readmap(init_out / f"zfs_{step:04d}.tif")
    fs.grid.check_same(zfs.grid, "fs vs zfs")
    h = np.where(fs.values < 1.0, zfs.values, 0.0)
    return Field.from_numpy(h, like=fs, mask=fs.mask)


def synthetic_dem(
    path: Path, rows=24, cols=10, cell=5.0, slope_deg=40.0, apron_deg=5.0, slope_rows=14
) -> Path:
    """A planar slope steepest at the top, draining south onto a gentle apron; GeoTIFF (m)."""
    drop = (
        np.where(
            np.arange(rows) < slope_rows,
            np.tan(np.radians(slope_deg)),
            np.tan(np.radians(apron_deg)),
        )
        * cell
    )
    z = 500.0 - np.concatenate([[0.0], np.cumsum(drop[:-1])])
    z = np.repeat(z[:, None], cols, axis=1) + 0.01 * np.arange(cols)[None, :]  # no exact flats
    grid = Grid.from_origin(440000.0, 1_000_000.0, cell, (rows, cols), crs="EPSG:32618")
    return report(Field.from_numpy(z, like=grid), path)


def run_initiation(dem: Path, zones_toml: Path, out: Path, steps: int, extra=()) -> float:
    sets = [
        "method=iverson",
        f"dem={dem}",
        "depth=1.5",
        f"zone_table={zones_toml}",
        "rain=0.9",
        "rain_unit=ksat",
        "dt=3600.0",
        "nz=15",
        *extra,
    ]
    args = [str(INITIATION), "--steps", str(steps), "--quiet", "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    return _maplang(args)


def _maplang(args) -> float:
    """``python -m maplang ARGS`` (its command-line entry point, in this process); seconds."""
    print("python -m maplang " + " ".join(args))
    t0 = time.perf_counter()
    rc = maplang_main(args)
    if rc:
        raise SystemExit(f"python -m maplang {args[0]} failed (exit status {rc})")
    return time.perf_counter() - t0


def run_runout(dem: Path, release: Path, out: Path, extra=()) -> float:
    args = [
        str(RUNOUT),
        "--quiet",
        "--set",
        f"dem={dem}",
        "--set",
        f"release={release}",
        "--set",
        "release_in_dem=true",
        "--out",
        str(out),
    ]
    for s in extra:
        args += ["--set", s]
    return _maplang(args)


def chain(init_out: Path, dem: Path, out: Path, step=None, runout_sets=(), seconds=None) -> dict:
    """Release from ``init_out`` (step: default the last), runout on ``dem``; returns the summary
    written to OUT/chain.json."""
    steps = sorted(int(p.stem.split("_")[-1]) for p in init_out.glob("fs_*.tif"))
    if not steps:
        raise SystemExit(f"{init_out}: no fs_NNNN.tif files (run models/initiation.py first)")
    step = steps[-1] if step is None else step
    if step not in steps:
        raise SystemExit(f"{init_out}: no fs_{step:04d}.tif (steps present: {steps})")
    rel = release_from(init_out, step)
    out.mkdir(parents=True, exist_ok=True)
    path = report(rel, out / "release.tif")
    v = rel.values[~rel.mask]
    n = int(np.count_nonzero(v > 0))
    vol = float(v.sum() * rel.grid.cellarea)
    print(f"release: {n} cells, volume {vol:.3f} m3 (step {step}) -> {path}")
    if n == 0:
        raise SystemExit("no unstable cell at that step: nothing to release")
    summary = {
        "initiation_out": str(init_out),
        "step": step,
        "release_cells": n,
        "release_volume_m3": vol,
        "seconds": dict(seconds or {}),
    }
    summary["seconds"]["runout"] = run_runout(dem, path, out / "runout", runout_sets)
    with open(out / "runout" / "mass_balance.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    summary["runout_volume_initial_m3"] = float(rows[0]["volume_initial"])
    summary["runout_last_record"] = {k: float(x) for k, x in rows[-1].items()}
    (out / "chain.json").write_text(json.dumps(summary, indent=1))
    print(
        f"runout: initial volume {summary['runout_volume_initial_m3']:.3f} m3, "
        f"t = {summary['runout_last_record']['t']:.1f} s; outputs in {out / 'runout'}"
    )
    return summary


def synthetic(out: Path, steps=12, runout_sets=("t_end=60.0",), **dem_kw) -> dict:
    """The whole chain on :func:`synthetic_dem` (``dem_kw`` resizes it)."""
    out.mkdir(parents=True, exist_ok=True)
    dem = synthetic_dem(out / "dem.tif", **dem_kw)
    zones = out / "zones.toml"
    zones.write_text(SYNTHETIC_ZONES)
    t_init = run_initiation(dem, zones, out / "initiation", steps)
    return chain(
        out / "initiation", dem, out, runout_sets=runout_sets, seconds={"initiation": t_init}
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("init_out", type=Path, nargs="?", help="output folder of models/initiation.py")
    ap.add_argument("dem", type=Path, nargs="?")
    ap.add_argument("--synthetic", action="store_true", help="run the whole chain on a test slope")
    ap.add_argument("--step", type=int, default=None, help="step to use (default: the last)")
    ap.add_argument("--out", type=Path, default=Path("out/chain"))
    ap.add_argument(
        "--runout-set",
        action="append",
        default=[],
        metavar="K=V",
        help="extra --set for models/runout.py (repeatable)",
    )
    a = ap.parse_args()
    if a.synthetic:
        synthetic(a.out, runout_sets=a.runout_set or ("t_end=60.0",))
    elif a.init_out is None or a.dem is None:
        ap.error("give INIT_OUT and DEM, or --synthetic")
    else:
        chain(a.init_out, a.dem, a.out, a.step, a.runout_set)


if __name__ == "__main__":
    main()
