"""Back-analysis of the SYNTHETIC Peringalam / Kaipalli terrains against the thesis's Table 4.2.

The thesis calibrated its runout model on surveyed terrain; here the terrain itself is
synthetic, so the back-analysis runs the other way round: with the thesis's mean parameters
held fixed (Table 4.2; Peringalam xi 250 m/s^2, delta 34 deg, phi_int 35 deg, rho 2000 kg/m^3;
Kaipalli xi 275, delta 29, phi_int 33, rho 1650 / rho_bed 2000), it searches the terrain and
erodible-layer parameters of ``scripts/build_synthetic_cases.py`` until one run reproduces the
observations. xi and delta are **not** tuned.

Search: a full grid (every combination of the values given per parameter, ``--grid``; the
defaults per case are in ``SEARCH``), each point one deterministic run of the solver. Objective
(dimensionless, smaller is better)::

    J = sum_k w_k ((sim_k - obs_k) / obs_k)^2  +  penalty

over the observations the thesis gives: ``deposit_volume`` (flow volume left in the deposition
zone when the run ends, m^3; Peringalam 1533), ``h_D`` (final deposit depth at D, m; 5.2) and
``h_dep_max`` (largest final deposit depth, m; 6.4 for Peringalam, 6.7 for Kaipalli). Kaipalli
has no observed deposit volume or depth at D (Table 4.2 gives none); its D target is the
thesis's Monte Carlo mean h_max at D (Table 4.3, 5.5 m), flagged as such in the table. The
release volume (437 / 2276.25 m^3) is exact by construction. ``penalty`` is 10 when the run
ended at ``t_end`` instead of by the stopping rule, and 10 when any flow (h_max >= 0.01 m)
reaches the raster's edge; a run with a penalty cannot be chosen.

The geometry outside the grid (``CaseGeometry`` defaults) follows from what the solver needs
for a run to stop by the rule at all, found in exploratory runs on the same objective: side
slopes below delta (a film on a wall steeper than delta has no rest state and keeps the moving
volume above the rule's 2 %), a channel steeper than delta all the way to the break (a pile
backing up onto a bed steeper than delta creeps for minutes), and a fan apex just below delta
easing to a flat floor closed by a counter-slope (the flow decelerates over tens of metres
instead of stopping at the break). Within that family the deposit stays about as thick as the
arriving flow (2-3 m), below the observed 5.2 / 6.4 m; the tables show by how much.

Every run's row (parameters, outputs, J, stop reason, wall time) goes to
``data/<case>/backanalysis.csv`` and ``.md``; the best row is printed, to be copied into
``CASES`` of the builder. Run::

    .venv/bin/python scripts/backanalysis.py --case peringalam [--workers 2]
    .venv/bin/python scripts/backanalysis.py --case kaipalli --grid erodible_depth=0.8,1.0

The runs go through :func:`run_case`, the one place that calls the solver (the same
``simulate`` and moving-volume stopping rule as ``models/runout_mc.py``).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import itertools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from maplang import Field

ROOT = Path(__file__).resolve().parents[1]


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


B = _load(ROOT / "scripts" / "build_synthetic_cases.py", "build_synthetic_cases")
#: the Monte Carlo model module: its ``simulate`` is the solver entry point used here
MC = _load(ROOT / "models" / "runout_mc.py", "runout_mc")

#: fixed solver parameters (thesis Table 4.2 means) and the stopping rule of the case files
SOLVER = {
    "peringalam": dict(xi=250.0, delta=34.0, phi_int=35.0, rho=2000.0, rho_bed=2000.0),
    "kaipalli": dict(xi=275.0, delta=29.0, phi_int=33.0, rho=1650.0, rho_bed=2000.0),
}
COMMON = dict(
    scheme="fv",
    rheology="voellmy",
    t_end=300.0,
    stop_speed=0.05,
    stop_energy=0.01,
    dt_report=1.0,
    cfl=0.45,
)
MOVING = dict(moving_speed=0.3, moving_fraction=0.02)

#: observations (target, weight, source)
TARGETS = {
    "peringalam": {
        "deposit_volume": (1533.0, 1.0, "Table 4.2"),
        "h_D": (5.2, 1.0, "Table 4.2"),
        "h_dep_max": (6.4, 1.0, "Table 4.2"),
    },
    "kaipalli": {
        "h_D": (5.5, 1.0, "Table 4.3 MC mean h_max at D (no observation)"),
        "h_dep_max": (6.7, 1.0, "thesis 4.7.2"),
    },
}

#: default search grids (builder CaseGeometry fields)
SEARCH = {
    "peringalam": {
        "erodible_depth": [1.0, 1.2, 1.4],
        "floor_width": [4.0, 8.0],
        "incision_depth": [3.0, 5.0],
        "slope_fan_top": [30.0, 33.0],
    },
    "kaipalli": {
        "erodible_depth": [0.6, 0.8],
        "floor_width": [6.0, 10.0, 14.0],
        "incision_depth": [3.0, 5.0],
    },
}


def run_case(g, solver: dict) -> dict:
    """Build ``g`` in memory, run the solver once; the outputs the objective compares.

    Returns deposit_volume (m^3 in zone 3), h_D (final depth at D, m), h_dep_max (largest final
    depth in zone 3, m), h_max_path (largest flow height outside the release, m), v_max (m/s),
    v_R, v_D, released/entrained volumes, t (s), stop_reason, edge (max h_max on the border),
    wall (s).
    """
    dem, rel, ero, zones, grid, meta = B.build(g)
    params = {**COMMON, **solver}
    frac, vmove = MOVING["moving_fraction"], MOVING["moving_speed"]

    def stop_rule(s, rec):  # the moving-volume rule of models/runout_mc.py (RunoutMC.run_once)
        if s.stopped:
            return
        h = s.h.values
        total = float(h.sum())
        if total <= 0 or float(h[s.speed().values > vmove].sum()) < frac * total:
            s.stopped = True

    t0 = time.perf_counter()
    res = MC.simulate(Field.from_numpy(dem, like=grid), rel, ero, params=params, callback=stop_rule)
    wall = time.perf_counter() - t0
    ca = grid.cellarea
    hf = np.nan_to_num(res.h_final)
    hm = np.nan_to_num(res.h_max)
    dz = zones == B.ZONE_CODES["deposition"]
    pd, pr = meta["points"]["D"], meta["points"]["R"]
    border = np.concatenate([hm[0], hm[-1], hm[:, 0], hm[:, -1]])
    if res.stop_reason == "callback":
        reason = "moving-volume"
    else:
        reason = res.stop_reason
    return {
        "deposit_volume": float(hf[dz].sum() * ca),
        "h_D": float(hf[pd["row"], pd["col"]]),
        "h_dep_max": float(hf[dz].max()),
        "h_max_D": float(hm[pd["row"], pd["col"]]),
        "h_max_path": float(np.max(np.where(rel > 0, 0.0, hm))),
        "v_max": float(np.nanmax(res.v_max)),
        "v_R": float(res.v_max[pr["row"], pr["col"]]),
        "v_D": float(res.v_max[pd["row"], pd["col"]]),
        "released": float(rel.sum() * ca),
        "erodible": float(ero.sum() * ca),
        "entrained": float(np.nansum(res.erosion) * ca),
        "final_volume": float(hf.sum() * ca),
        "t": float(res.t),
        "stop_reason": reason,
        "edge": float(border.max()),
        "cells": int(dem.size),
        "substeps": int(res.n_substeps),
        "wall": wall,
    }


def objective(out: dict, targets: dict) -> tuple[float, float]:
    """(J, penalty): weighted squared relative misfit plus the infeasibility penalty."""
    j = sum(w * ((out[k] - obs) / obs) ** 2 for k, (obs, w, _) in targets.items())
    pen = 10.0 * (out["stop_reason"] == "t_end") + 10.0 * (out["edge"] >= 0.01)
    return j + pen, pen


def _one(args):
    case, changes = args
    g = replace(B.CASES[case], **changes)
    out = run_case(g, SOLVER[case])
    j, pen = objective(out, TARGETS[case])
    return {**changes, **out, "J": j, "penalty": pen}


def _parse_grid(items) -> dict:
    grid = {}
    for item in items or []:
        name, _, vals = item.partition("=")
        if name not in B.CaseGeometry.__dataclass_fields__ or not vals:
            raise SystemExit(
                f"--grid: expected FIELD=v1,v2 with FIELD a CaseGeometry field, got {item!r}"
            )
        grid[name] = [float(v) for v in vals.split(",")]
    return grid


def write_tables(case: str, rows: list[dict], names: list[str], folder: Path) -> None:
    """backanalysis.csv (every run) and backanalysis.md (the same, best first)."""
    folder.mkdir(parents=True, exist_ok=True)
    cols = names + [
        "deposit_volume",
        "h_D",
        "h_dep_max",
        "h_max_D",
        "h_max_path",
        "v_max",
        "v_R",
        "v_D",
        "entrained",
        "erodible",
        "t",
        "stop_reason",
        "edge",
        "J",
        "penalty",
        "wall",
    ]
    with open(folder / "backanalysis.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    tg = TARGETS[case]
    lines = [
        f"# Back-analysis of the SYNTHETIC {case} terrain ({len(rows)} runs)",
        "",
        "Fixed (thesis Table 4.2): "
        + ", ".join(f"{k} {v:g}" for k, v in SOLVER[case].items())
        + f"; scheme {COMMON['scheme']}, stopping rule: moving volume (speed > "
        f"{MOVING['moving_speed']} m/s) < {MOVING['moving_fraction']:.0%} of the flow, or "
        f"max speed < {COMMON['stop_speed']} m/s, or kinetic energy < "
        f"{COMMON['stop_energy']} of its peak; t_end {COMMON['t_end']:g} s.",
        "",
        "Targets: " + "; ".join(f"{k} = {o:g} ({src})" for k, (o, _, src) in tg.items()),
        "",
        "Objective J = sum ((sim - obs) / obs)^2 over the targets, + 10 if the run ended "
        "at t_end, + 10 if flow reached the raster edge. Search: full grid over "
        + ", ".join(names)
        + ". Rows best first.",
        "",
        "| " + " | ".join(names) + " | deposit m3 | h_D m | h_dep_max m | h_max_path m | "
        "v_max m/s | entrained m3 | t s | stop | J |",
        "|" + "---|" * (len(names) + 9),
    ]
    for r in sorted(rows, key=lambda r: r["J"]):
        lines.append(
            "| "
            + " | ".join(f"{r[n]:g}" for n in names)
            + f" | {r['deposit_volume']:.0f} | {r['h_D']:.2f} | {r['h_dep_max']:.2f} | "
            f"{r['h_max_path']:.2f} | {r['v_max']:.1f} | {r['entrained']:.0f} | "
            f"{r['t']:.0f} | {r['stop_reason']} | {r['J']:.4f} |"
        )
    (folder / "backanalysis.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(B.CASES), required=True)
    ap.add_argument("--grid", nargs="*", help="FIELD=v1,v2,... (replaces the default grid)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="folder of the tables (default data/<case>/)")
    args = ap.parse_args(argv)
    grid = _parse_grid(args.grid) or SEARCH[args.case]
    names = list(grid)
    jobs = [
        (args.case, dict(zip(names, vals, strict=True)))
        for vals in itertools.product(*grid.values())
    ]
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as ex:
        for row in ex.map(_one, jobs):
            rows.append(row)
            print(
                json.dumps(
                    {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}
                ),
                flush=True,
            )
    folder = Path(args.out) if args.out else ROOT / "data" / args.case
    write_tables(args.case, rows, names, folder)
    ok = [r for r in rows if r["penalty"] == 0]
    best = min(ok or rows, key=lambda r: r["J"])
    print(
        f"{len(rows)} runs in {time.perf_counter() - t0:.0f} s; best J {best['J']:.4f}: "
        + ", ".join(f"{n}={best[n]:g}" for n in names)
        + ("" if ok else "  (NO feasible run)")
    )
    return 0 if math.isfinite(best["J"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
