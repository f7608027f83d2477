"""Terrain post-analysis of the Mt St Helens 2021 debris flow (landlab MassWastingRunout data).

Data: ``../shared/data/msh2021/`` (MIT licence, the Landlab Team; read in place, never copied):
``pre_runout_DEM.asc`` (10 m), ``DEM_of_Difference.asc`` (observed DoD, MV outside the
affected area), ``landslide_polygon.asc`` (source area) and ``landslide_depth.asc`` (source
depth, negative).

Usage::

    python scripts/postanalysis_msh2021.py [--out out/msh2021_post] [--runout DIR]

Always runs the observed-only analysis into ``OUT/observed/``: volumes eroded/deposited in
total and per zone (zone 1 = the mapped source polygon, zone 2 = the rest of the DEM), DoD
statistics, footprint area, the thalweg (ldd flow path from the top of the scar, ``lddcreate``
on the pre-event DEM) with the runout length along it, and figures.

``--runout DIR``: a folder written by the runout model (``python -m maplang models/runout.py
... --out DIR``) holding ``dod.tif`` and, if present, ``h_max.tif`` / ``v_max.tif``; it is
scored against the observed DoD into ``OUT/vs_runout/`` (confusion matrix, F1, Omega,
volumes of both, runout along the same thalweg). ``--probability FILE`` adds a ROC/AUC of a
Monte Carlo probability map against the observed footprint.

Prints a summary and writes ``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from maplang import Field, readmap, report
from maplang.atomic import atomic_write_json
from maplang.framework.runner import RunOptions, run_model

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "postanalysis.py"

DATA = REPO.parent / "shared" / "data" / "msh2021"


def make_zones(out: Path) -> Path:
    """Zones raster: 1 inside the mapped source polygon, 2 elsewhere on the DEM."""
    pre = readmap(DATA / "pre_runout_DEM.asc")
    poly = readmap(DATA / "landslide_polygon.asc")
    pre.grid.check_same(poly.grid, "pre_runout_DEM.asc and landslide_polygon.asc")
    z = np.where(~poly.mask, 1, 2).astype(np.int32)
    return report(Field.from_numpy(z, like=pre, mask=pre.mask), out / "zones.tif")


def analyse_case(out: Path, **inputs) -> dict:
    """Run models/postanalysis.py into ``out`` with ``inputs`` as parameters; its scores."""
    sets = [f"{k}={v}" for k, v in inputs.items() if v is not None]
    run_model(MODEL, RunOptions(out=str(out), set=sets, quiet=True))
    return json.loads((out / "scores.json").read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/msh2021_post", help="output folder")
    ap.add_argument("--runout", default=None, help="runout model output folder (dod.tif, ...)")
    ap.add_argument("--probability", default=None, help="Monte Carlo probability map")
    ap.add_argument(
        "--threshold",
        type=float,
        default=0.1,
        help="|DoD| (m) above which a cell is affected (default 0.1)",
    )
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(
            f"error: {DATA} not found (the ../shared folder beside the checkout)", file=sys.stderr
        )
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    zones = make_zones(out)
    common = dict(
        pre=DATA / "pre_runout_DEM.asc",
        dod=DATA / "DEM_of_Difference.asc",
        zones=zones,
        path="thalweg",
        footprint_threshold=args.threshold,
        runout_threshold=args.threshold,
    )
    summary = {
        "observed": analyse_case(
            out / "observed", title="MSH 2021 observed", probability=args.probability, **common
        )
    }
    if args.runout:
        rdir = Path(args.runout)
        sim = rdir / "dod.tif"
        if not sim.is_file():
            print(
                f"error: {sim} not found; run models/runout.py with --out {rdir} first",
                file=sys.stderr,
            )
            return 2
        names = {"thickness": "h_max.tif", "velocity": "v_max.tif"}
        extra = {k: rdir / f for k, f in names.items() if (rdir / f).is_file()}
        summary["vs_runout"] = analyse_case(
            out / "vs_runout",
            simulated=sim,
            title="MSH 2021 simulated vs observed",
            probability=args.probability,
            **extra,
            **common,
        )
    atomic_write_json(out / "summary.json", summary)
    _print(summary)
    return 0


def _print(summary: dict) -> None:
    obs = summary["observed"]
    v = obs["observed_dod"]["volumes"]
    print(
        f"observed DoD: eroded {v['eroded_volume']:.0f} m3 over {v['eroded_area']:.0f} m2, "
        f"deposited {v['deposited_volume']:.0f} m3 over {v['deposited_area']:.0f} m2, "
        f"net {v['net_volume']:.0f} m3; footprint {obs['observed_area']:.0f} m2"
    )
    for zid, zv in obs["observed_dod"]["zones"].items():
        print(
            f"  zone {zid}: eroded {zv['eroded_volume']:.0f} m3, deposited "
            f"{zv['deposited_volume']:.0f} m3"
        )
    p = obs["path"]
    print(
        f"thalweg: {p['source']}, {p['length']:.0f} m; observed runout "
        f"{p['observed']['runout_length']:.0f} m, travel angle "
        f"{p['observed']['travel_angle_deg']:.1f} deg"
    )
    if "roc" in obs:
        print(f"probability map: AUC {obs['roc']['auc']:.3f}")
    if "vs_runout" in summary:
        s = summary["vs_runout"]
        c = s["footprint"]
        sv = s["simulated_dod"]["volumes"]
        print(
            f"simulated DoD: eroded {sv['eroded_volume']:.0f} m3, deposited "
            f"{sv['deposited_volume']:.0f} m3"
        )
        print(
            f"footprint: TP {c['TP']} FP {c['FP']} FN {c['FN']} TN {c['TN']} cells; "
            f"precision {c['precision']:.3f} recall {c['recall']:.3f} F1 {c['f1']:.3f} "
            f"Omega {c['omega']:.3f}"
        )
        ps = s["path"].get("simulated")
        if ps:
            print(f"simulated runout along the thalweg {ps['runout_length']:.0f} m")


if __name__ == "__main__":
    sys.exit(main())
