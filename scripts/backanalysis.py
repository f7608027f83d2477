"""Back-analysis of the SYNTHETIC Peringalam / Kaipalli terrains against the thesis's Table 4.2.

The thesis calibrated its runout model on surveyed terrain; here the terrain itself is
synthetic, so the back-analysis runs the other way round: with the thesis's mean parameters
held fixed (Table 4.2; Peringalam xi 250 m/s^2, delta 34 deg, phi_int 35 deg, rho 2000 kg/m^3;
Kaipalli xi 275, delta 29, phi_int 33, rho 1650 / rho_bed 2000), it searches the terrain and
erodible-layer parameters of ``scripts/build_synthetic_cases.py`` until one run reproduces the
observations. xi and delta are **not** tuned.

Search: full grids in stages (every combination of the values given per parameter,
``--grid``; the first stage's defaults per case are in ``SEARCH``; ``--append`` adds a later
stage's runs to the table, a name a stage did not search holding the value its runs used), each
point one deterministic run of the solver with the case files' scheme, ``fv``
(``--scheme massmov2d`` writes ``backanalysis_massmov2d.*``). Besides ``CaseGeometry`` fields a
massmov2d grid may search its smoothing weight (``NUMERICS``): that scheme's only dissipation,
which decides whether a run stops at all (docs/runout_mc.md). Objective (dimensionless, smaller
is better)::

    J = sum_k w_k ((sim_k - obs_k) / obs_k)^2  +  penalty

over the observations the thesis gives: ``deposit_volume`` (flow volume left in the deposition
zone when the run ends, m^3; Peringalam 1533), ``h_D`` (final deposit depth at D, m; 5.2) and
``h_dep_max`` (largest final deposit depth, m; 6.4 for Peringalam, 6.7 for Kaipalli). Kaipalli
has no observed deposit volume or depth at D (Table 4.2 gives none); its volume target is its
release volume (2276.25 m^3) and its D target the thesis's Monte Carlo mean h_max at D (Table
4.3, 5.5 m), flagged as such in the table. The release volume (437 / 2276.25 m^3) is exact by
construction. ``penalty`` is 10 when the run ended at ``t_end`` instead of by the stopping
rule, and 10 when any flow (h_max >= 0.01 m) reaches the raster's edge; a run with a penalty
cannot be chosen.

``--explore`` runs the layouts of ``EXPLORE`` once each (an incised stream across the floor, a
closed scour pool, slots and pits with steep walls, an erodible valley-floor fill, a compact
release) into ``backanalysis_explore.md``: what confines a deposit in these solvers, tried
before the grids. The geometry outside the grids (``CaseGeometry`` defaults) keeps side slopes
below delta (a film on a wall steeper than delta has no rest state) and a channel steeper than
delta to the break.

Every run's row (parameters, outputs, J, stop reason, share of the volume still moving, wall
time) goes to ``data/<case>/backanalysis.csv`` and ``.md``; the best row is printed, to be
copied into ``CASES`` of the builder. Run::

    .venv/bin/python scripts/backanalysis.py --case peringalam [--workers 2]
    .venv/bin/python scripts/backanalysis.py --case peringalam \
        --grid erodible_depth=1.0,1.4 slope_fan_top=0,30 floor_width=4,8 fan_concavity=20,50
    .venv/bin/python scripts/backanalysis.py --case peringalam --scheme massmov2d --append \
        --grid smoothing=0.05 floor_width=4,8 fan_concavity=20,50 len_floor=10,20
    .venv/bin/python scripts/backanalysis.py --case peringalam --explore
    .venv/bin/python scripts/backanalysis.py --case peringalam --resolution

``--resolution`` runs the committed case on finer grids (``RESOLUTION``: the smooth terrain,
``rough_rms`` 0, at 2, 1 and 0.5 m cells, so the same surface is refined, and the committed
roughness at 1 m) with the case files' scheme, into ``backanalysis_resolution.md``: how much
of the deposit's depth and the flow's speed the 2 m grid resolves.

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
#: solver numerics a grid may search besides the CaseGeometry fields (massmov2d's Lax-type
#: smoothing weight f per sub-step: the scheme's only dissipation, docs/runout.md)
NUMERICS = ("smoothing",)

#: observations (target, weight, source)
TARGETS = {
    "peringalam": {
        "deposit_volume": (1533.0, 1.0, "Table 4.2"),
        "h_D": (5.2, 1.0, "Table 4.2"),
        "h_dep_max": (6.4, 1.0, "Table 4.2"),
    },
    "kaipalli": {
        "deposit_volume": (2276.25, 1.0, "no observation (Table 4.2 '-'): the release volume"),
        "h_D": (5.5, 1.0, "Table 4.3 MC mean h_max at D (no observation)"),
        "h_dep_max": (6.7, 1.0, "thesis 4.7.2"),
    },
}

#: default search grids (builder CaseGeometry fields)
SEARCH = {
    "peringalam": {
        "erodible_depth": [1.0, 1.4],
        "slope_fan_top": [0.0, 30.0],
        "smoothing": [0.2, 0.1, 0.05],
    },
    "kaipalli": {
        "erodible_depth": [0.6, 1.0],
        "smoothing": [0.2, 0.1, 0.05],
    },
}


#: exploratory families tried before the grid (Peringalam; one run each, ``--explore``): what
#: confines a deposit in these solvers. Each entry: (family, scheme, changes to CASES[case]).
_HW = dict(half_width=40.0)  # a narrower raster: these layouts keep the flow near the axis
_FLAT = dict(slope_fan_top=0.0, slope_floor=0.0, fan_concavity=16.0)  # abrupt break, flat floor
_STREAM = dict(
    **_HW,
    **_FLAT,
    len_floor=50.0,
    len_tail=30.0,
    floor_width=60.0,
    side_floor=20.0,
    erodible_depth=0.9,
    stream_depth=7.0,
    stream_width=10.0,
    bank_slope=40.0,
    d_offset=17.5,
)
_POCKET = dict(**_HW, **_FLAT, blend_break=8.0, erodible_depth=1.0)
EXPLORE = {
    "peringalam": [
        ("committed terrain (open 30 deg fan)", "fv", {}),
        ("committed terrain, smoothing 0", "massmov2d", {"smoothing": 0.0}),
        ("committed terrain, smoothing 0.02", "massmov2d", {"smoothing": 0.02}),
        ("incised stream across the floor", "fv", _STREAM),
        ("incised stream across the floor", "massmov2d", _STREAM),
        ("stream, 30 deg banks", "fv", {**_STREAM, "bank_slope": 30.0, "d_offset": 23.0}),
        (
            "stream, 30 deg banks, flat bed, 4 m wide",
            "fv",
            {
                **_STREAM,
                "bank_slope": 30.0,
                "stream_slope": 0.0,
                "stream_width": 4.0,
                "blend_break": 16.0,
                "d_offset": 20.0,
            },
        ),
        (
            "closed scour pool",
            "fv",
            {
                **_STREAM,
                "erodible_depth": 1.0,
                "blend_break": 16.0,
                "stream_slope": 0.0,
                "bank_slope": 34.0,
                "stream_width": 4.0,
                "pool_length": 1.0,
                "d_offset": 17.6,
            },
        ),
        (
            "closed scour pool",
            "massmov2d",
            {
                **_STREAM,
                "erodible_depth": 1.0,
                "blend_break": 16.0,
                "stream_slope": 0.0,
                "bank_slope": 34.0,
                "stream_width": 4.0,
                "pool_length": 1.0,
                "d_offset": 17.6,
            },
        ),
        (
            "pocket, 30 deg walls",
            "fv",
            {
                **_POCKET,
                "floor_width": 8.0,
                "side_floor": 30.0,
                "len_floor": 20.0,
                "len_tail": 40.0,
            },
        ),
        (
            "pocket, 30 deg walls, 36 deg channel end",
            "fv",
            {
                **_POCKET,
                "floor_width": 8.0,
                "side_floor": 30.0,
                "len_floor": 20.0,
                "len_tail": 40.0,
                "slope_channel_end": 36.0,
            },
        ),
        (
            "slot, 42 deg walls",
            "fv",
            {
                **_POCKET,
                "floor_width": 6.0,
                "side_floor": 42.0,
                "len_floor": 24.0,
                "len_tail": 40.0,
                "d_offset": 10.0,
            },
        ),
        (
            "slot, 42 deg walls",
            "massmov2d",
            {
                **_POCKET,
                "floor_width": 6.0,
                "side_floor": 42.0,
                "len_floor": 24.0,
                "len_tail": 40.0,
                "d_offset": 10.0,
            },
        ),
        (
            "slot, 60 deg walls, 55 deg closure",
            "fv",
            {
                **_POCKET,
                "floor_width": 4.0,
                "side_floor": 60.0,
                "len_floor": 30.0,
                "len_tail": 30.0,
                "slope_tail": -55.0,
                "d_offset": 10.0,
            },
        ),
        (
            "pit, 34 deg walls and closure",
            "fv",
            {
                **_POCKET,
                "floor_width": 2.0,
                "side_floor": 34.0,
                "len_floor": 6.0,
                "len_tail": 40.0,
                "slope_tail": -34.0,
                "d_offset": 4.0,
            },
        ),
        ("compact release 20 x 12 m", "fv", {"release_length": 20.0, "release_width": 12.0}),
        (
            "compact release, narrow 5 m deep channel",
            "fv",
            {
                "release_length": 20.0,
                "release_width": 12.0,
                "incision_depth": 5.0,
                "channel_width": 4.0,
            },
        ),
        (
            "erodible valley-floor fill 3 m",
            "fv",
            {"erodible_depth": 0.6, "floor_erodible_depth": 3.0},
        ),
        (
            "erodible valley-floor fill 6 m, thin channel layer",
            "fv",
            {
                "erodible_depth": 0.2,
                "floor_erodible_depth": 6.0,
                "floor_erodible_length": 18.0,
                "floor_erodible_width": 8.0,
            },
        ),
    ]
}


#: grid refinement of the committed case (``--resolution``): (family, scheme, changes); the
#: roughness is synthesised down to 2 cells, so a finer grid would add relief: the refinement
#: is of the smooth terrain
RESOLUTION = [
    ("smooth terrain, 2 m cells", "fv", {"rough_rms": 0.0}),
    ("smooth terrain, 1 m cells", "fv", {"rough_rms": 0.0, "cellsize": 1.0}),
    ("smooth terrain, 0.5 m cells", "fv", {"rough_rms": 0.0, "cellsize": 0.5}),
    ("committed terrain, 2 m cells", "fv", {}),
    ("seeded roughness, 1 m cells (relief down to 2 m)", "fv", {"cellsize": 1.0}),
]


def run_case(g, solver: dict, keep_final: bool = False) -> dict:
    """Build ``g`` in memory, run the solver once; the outputs the objective compares.

    Returns deposit_volume (m^3 in zone 3), h_D (final depth at D, m), h_dep_max (largest final
    depth in zone 3, m), h_max_path (largest flow height outside the release, m), v_max (m/s),
    v_R, v_D, released/entrained volumes, t (s), stop_reason, edge (max h_max on the border),
    wall (s); with ``keep_final`` also ``h_final``, the final thickness array (m).
    The zone is the builder's geometric valley floor (``B.build``), not the mapped deposit.
    """
    dem, rel, ero, zones, grid, meta = B.build(g)
    params = {**COMMON, **solver}
    frac, vmove = MOVING["moving_fraction"], MOVING["moving_speed"]
    last = {"moving": 1.0}

    def stop_rule(s, rec):  # the moving-volume rule of models/runout_mc.py (RunoutMC.run_once)
        if s.stopped:
            return
        h = s.h.values
        total = float(h.sum())
        last["moving"] = float(h[s.speed().values > vmove].sum()) / total if total > 0 else 0.0
        if total <= 0 or last["moving"] < frac:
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
        "moving_end": last["moving"],
        "edge": float(border.max()),
        "cells": int(dem.size),
        "substeps": int(res.n_substeps),
        "wall": wall,
    } | ({"h_final": hf} if keep_final else {})


def objective(out: dict, targets: dict) -> tuple[float, float]:
    """(J, penalty): weighted squared relative misfit plus the infeasibility penalty."""
    j = sum(w * ((out[k] - obs) / obs) ** 2 for k, (obs, w, _) in targets.items())
    pen = 10.0 * (out["stop_reason"] == "t_end") + 10.0 * (out["edge"] >= 0.01)
    return j + pen, pen


def _one(args):
    case, changes, scheme = args
    COMMON["scheme"] = scheme  # in the worker process
    numerics = {k: v for k, v in changes.items() if k in NUMERICS}
    geometry = {k: v for k, v in changes.items() if k not in NUMERICS}
    g = replace(B.CASES[case], **geometry)
    out = run_case(g, {**SOLVER[case], **numerics})
    j, pen = objective(out, TARGETS[case])
    return {**changes, **out, "J": j, "penalty": pen}


def _explore(args):
    case, family, scheme, changes = args
    row = _one((case, changes, scheme))
    return {"family": family, "scheme": scheme, **row, "changes": changes}


_INTRO = {
    "explore": (
        "Exploratory runs",
        "One run each of layouts meant to confine the deposit (`scripts/backanalysis.py "
        "--explore`, the families in `EXPLORE`; same fixed parameters, stopping rule and "
        "objective J as backanalysis.md). `changes` are the CaseGeometry fields (and solver "
        "numerics) changed from the committed case.",
    ),
    "resolution": (
        "Grid refinement",
        "The committed case on finer grids (`scripts/backanalysis.py --resolution`, "
        "`RESOLUTION`; same fixed parameters, stopping rule and objective J as "
        "backanalysis.md, zones and D as the builder draws them at each cell size). The "
        "roughness is synthesised down to two cells, so the refinement is of the smooth "
        "terrain (`rough_rms=0`); a row with the seeded roughness synthesised at 1 m is for scale. "
        "`changes` are the CaseGeometry fields changed from the committed case.",
    ),
}


def write_explore(case: str, rows: list[dict], folder: Path, kind: str = "explore") -> None:
    """backanalysis_<kind>.csv / .md: one row per run, in EXPLORE's (RESOLUTION's) order."""
    cols = [
        "family",
        "scheme",
        "changes",
        "deposit_volume",
        "h_D",
        "h_dep_max",
        "h_max_path",
        "v_max",
        "v_R",
        "entrained",
        "t",
        "stop_reason",
        "moving_end",
        "edge",
        "J",
        "penalty",
    ]
    with open(folder / f"backanalysis_{kind}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows([{**r, "changes": json.dumps(r["changes"])} for r in rows])
    title, intro = _INTRO[kind]
    lines = [
        f"# {title} of the SYNTHETIC {case} back-analysis ({len(rows)} runs)",
        "",
        intro,
        "",
        "| family | scheme | deposit m3 | h_D m | h_dep_max m | h_max_path m | v_max m/s | "
        "v_R m/s | t s | stop | moving at end | edge h m | J | changes |",
        "|" + "---|" * 14,
    ]
    for r in rows:
        ch = ", ".join(f"{k}={v:g}" for k, v in r["changes"].items()) or "-"
        lines.append(
            f"| {r['family']} | {r['scheme']} | {r['deposit_volume']:.0f} | {r['h_D']:.2f} | "
            f"{r['h_dep_max']:.2f} | {r['h_max_path']:.2f} | {r['v_max']:.1f} | "
            f"{r['v_R']:.1f} | {r['t']:.0f} | "
            f"{r['stop_reason']} | {r['moving_end']:.0%} | {r['edge']:.2f} | {r['J']:.3f} | "
            f"{ch} |"
        )
    (folder / f"backanalysis_{kind}.md").write_text("\n".join(lines) + "\n")


def _default(case: str, name: str) -> float:
    """The value a run used for ``name`` when its grid did not search it."""
    if name in NUMERICS:
        return float(getattr(MC.RunoutMC, name).default)
    return float(getattr(B.CASES[case], name))


def _merge(case: str, path: Path, rows: list[dict], names: list[str]):
    """The rows of an earlier stage (``path``) and this stage's, every searched name filled in
    (a name one stage did not search holds the value its runs used: the committed case's, so
    append a stage before changing ``CASES``), each row with its ``stage`` number."""
    old = list(csv.DictReader(open(path, newline="")))
    old_names = [k for k in old[0] if k in B.CaseGeometry.__dataclass_fields__ or k in NUMERICS]
    merged = old_names + [n for n in names if n not in old_names]
    text = ("stop_reason",)
    for r in old:
        for k, v in r.items():
            if k not in text and v != "":
                r[k] = float(v)
    stage = max(r.get("stage", 1.0) for r in old) + 1
    for r in old:
        r.setdefault("stage", 1.0)
    for r in rows:
        r["stage"] = stage
    for r in old + rows:
        for n in merged:
            r.setdefault(n, _default(case, n))
    return old + rows, merged


def _parse_grid(items) -> dict:
    grid = {}
    for item in items or []:
        name, _, vals = item.partition("=")
        if (name not in B.CaseGeometry.__dataclass_fields__ and name not in NUMERICS) or not vals:
            raise SystemExit(
                f"--grid: expected FIELD=v1,v2 with FIELD a CaseGeometry field or one of "
                f"{', '.join(NUMERICS)}, got {item!r}"
            )
        grid[name] = [float(v) for v in vals.split(",")]
    return grid


def write_tables(
    case: str, rows: list[dict], names: list[str], folder: Path, suffix: str = ""
) -> None:
    """backanalysis<suffix>.csv (every run) and backanalysis<suffix>.md (the same, best
    first)."""
    folder.mkdir(parents=True, exist_ok=True)
    for r in rows:
        r.setdefault("stage", 1)
    cols = (
        ["stage"]
        + names
        + [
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
            "moving_end",
            "edge",
            "J",
            "penalty",
            "wall",
        ]
    )
    with open(folder / f"backanalysis{suffix}.csv", "w", newline="") as f:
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
        "at t_end, + 10 if flow reached the raster edge. Search: a full grid per stage over "
        + ", ".join(names)
        + " (a name a stage did not search holds the committed case's value, or the scheme "
        "default: `smoothing` is massmov2d's Lax-type smoothing weight, default 0.2). "
        "`moving at end`: share of the volume faster than 0.3 m/s at the last step. "
        "Rows best first.",
        "",
        "| stage | " + " | ".join(names) + " | deposit m3 | h_D m | h_dep_max m | h_max_path m | "
        "v_max m/s | entrained m3 | t s | stop | moving at end | edge h m | J |",
        "|" + "---|" * (len(names) + 12),
    ]
    if "smoothing" in names:  # how the scheme's numerical smoothing shapes stop and depth
        per = {}
        for r in rows:
            per.setdefault(float(r["smoothing"]), []).append(r)
        lines[-2:-2] = [
            "By massmov2d smoothing weight (runs that stop by the rule inside the raster / "
            "runs; deepest h_D and h_dep_max among them): "
            + "; ".join(
                f"{f:g}: {sum(r['penalty'] == 0 for r in rs)}/{len(rs)}, "
                + (
                    f"h_D <= {max(r['h_D'] for r in rs if r['penalty'] == 0):.2f} m, "
                    f"h_dep_max <= {max(r['h_dep_max'] for r in rs if r['penalty'] == 0):.2f} m"
                    if any(r["penalty"] == 0 for r in rs)
                    else "none"
                )
                for f, rs in sorted(per.items(), reverse=True)
            )
            + ".",
            "",
        ]
    for r in sorted(rows, key=lambda r: r["J"]):
        lines.append(
            f"| {r['stage']:g} | "
            + " | ".join(f"{r[n]:g}" for n in names)
            + f" | {r['deposit_volume']:.0f} | {r['h_D']:.2f} | {r['h_dep_max']:.2f} | "
            f"{r['h_max_path']:.2f} | {r['v_max']:.1f} | {r['entrained']:.0f} | "
            f"{r['t']:.0f} | {r['stop_reason']} | {r['moving_end']:.0%} | {r['edge']:.2f} | "
            f"{r['J']:.4f} |"
        )
    (folder / f"backanalysis{suffix}.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(B.CASES), required=True)
    ap.add_argument("--grid", nargs="*", help="FIELD=v1,v2,... (replaces the default grid)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--scheme",
        choices=("massmov2d", "fv"),
        default=COMMON["scheme"],
        help="solver scheme (default fv, the case files' scheme); massmov2d tables get _massmov2d",
    )
    ap.add_argument("--out", default=None, help="folder of the tables (default data/<case>/)")
    ap.add_argument(
        "--explore", action="store_true", help="run the EXPLORE families instead of the grid"
    )
    ap.add_argument(
        "--resolution",
        action="store_true",
        help="run the committed case on the finer grids of RESOLUTION instead of the grid",
    )
    ap.add_argument(
        "--append",
        action="store_true",
        help="add this grid's runs to the existing table (a second search stage)",
    )
    args = ap.parse_args(argv)
    folder = Path(args.out) if args.out else ROOT / "data" / args.case
    if args.explore or args.resolution:
        kind = "explore" if args.explore else "resolution"
        runs = EXPLORE.get(args.case, []) if args.explore else RESOLUTION
        jobs = [(args.case, *e) for e in runs]
        with ProcessPoolExecutor(max_workers=max(1, args.workers)) as ex:
            rows = list(ex.map(_explore, jobs))
        folder.mkdir(parents=True, exist_ok=True)
        write_explore(args.case, rows, folder, kind)
        print(f"{len(rows)} {kind} runs -> {folder / f'backanalysis_{kind}.md'}")
        return 0
    grid = _parse_grid(args.grid) or SEARCH[args.case]
    names = list(grid)
    COMMON["scheme"] = args.scheme
    jobs = [
        (args.case, dict(zip(names, vals, strict=True)), args.scheme)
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
    suffix = "" if args.scheme == "fv" else "_massmov2d"
    if args.append and (folder / f"backanalysis{suffix}.csv").exists():
        rows, names = _merge(args.case, folder / f"backanalysis{suffix}.csv", rows, names)
    write_tables(args.case, rows, names, folder, suffix)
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
