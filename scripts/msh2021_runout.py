"""Mt St Helens, December 2021 landslide: runout with entrainment against the observed DoD.

Data (``../shared/data/msh2021/``, 10 m): pre-event DEM (its surface holds the slide mass),
landslide depth (negative DoD inside the scar = release thickness), observed DEM of difference
(MV where no change was detected). Regolith about 1.2 m, uniform (per the data source), is the
erodible layer everywhere.

Conventions (as ``scripts/postanalysis_msh2021.py``): the pre-event DEM's surface is the top
of the slide mass, so the release sits on the bed ``pre - depth`` (``release_in_dem``) and the
simulated DoD is ``dem_final - pre``, the observed DoD's definition.

Calibration (documented, small): a grid over the basal friction angle ``delta`` (9-25 deg:
a water-rich debris flow, as the long narrow observed track says, needs a friction far below
a dry rock avalanche's), the Voellmy ``xi`` (500-2000 m/s^2) and the bed cohesion ``c_bed``
(0.5-10 kPa) of tau_res (eq 4.3, with the bed friction angle ``phi_bed = delta + 5``; with
``phi_bed = delta, c_bed = 0`` the turbulent stress always exceeds the bed strength and the
whole regolith is eroded wherever the flow moves). Each run is scored by F1 of the affected
area; the best F1 is reported together with the whole table (``calibration.csv``), so nothing
is tuned silently. Fixed: scheme ``fv``, k = 1 (phi_int = 0), rho = rho_bed = 2000 kg/m^3,
stop at 1 % of the peak kinetic energy or 0.05 m/s (``stop_energy``, ``stop_speed``), at most
300 s.

Scores: affected cells observed = DoD defined and |DoD| >= 0.1 m; simulated = max thickness
>= 0.1 m or |simulated DoD| >= 0.1 m (the footprint, primary score, ranks the calibration).
TP/FP/FN, F1 = 2TP/(2TP+FP+FN). Also ``*_dod``: simulated = |simulated DoD| >= 0.1 m only, like
for like with the observed DoD (cells the flow crossed without net change are not counted).
Volumes: eroded = sum of negative DoD (scar + entrainment), deposited = sum of positive DoD,
both x cell area.

Result (2026-12-13, 54 runs): best footprint F1 0.48 (TP 197, FP 405, FN 16) at delta 15,
xi 2000, c_bed 10 kPa (F1_dod 0.44); the best like-for-like F1_dod is 0.47 (delta 25, xi 500,
c_bed 2 kPa, footprint F1 0.45). What remains off: (1) with the friction low enough to reach
the observed fan, the flow leaves the 1-2 cell wide channel (unresolved at 10 m) and spreads
into a sheet ~20 cells wide mid-slope (the FP); (2) Voellmy cannot deposit on the 24-33 deg
channel, where the observed DoD shows deposits: at 300 s 0.2-0.8 m of flow is still draining
there at 4-7 m/s (3-4 % of the peak kinetic energy), so 52 of 54 runs end at t_end; (3)
entrainment is all or nothing in this grid: the best-F1 runs entrain only 0.1 k m^3 (observed:
~5.1 k m^3 eroded outside the scar); runs that entrain 3-10 k m^3 (c_bed 2 kPa, delta 9-12)
or 28-55 k m^3 (c_bed 0.5 kPa) do it over the whole spread sheet, and score lower.

Run: ``.venv/bin/python scripts/msh2021_runout.py [--out out/msh2021_runout] [--quick]``.
Writes ``calibration.csv``, ``scores.json``, the best run's maps and ``msh2021_runout.png``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from maplang import Field, readmap, report
from maplang.runout import simulate  # the fv scheme is the library's

ROOT = Path(__file__).resolve().parents[1]

DATA = ROOT.parent / "shared" / "data" / "msh2021"
THRESH = 0.1
REGOLITH = 1.2  # m, uniform erodible depth (data source)


def load():
    dem = readmap(DATA / "pre_runout_DEM.asc")
    depth = readmap(DATA / "landslide_depth.asc")
    dod = readmap(DATA / "DEM_of_Difference.asc")
    dem.grid.check_same(depth.grid, "pre_runout_DEM.asc and landslide_depth.asc")
    dem.grid.check_same(dod.grid, "pre_runout_DEM.asc and DEM_of_Difference.asc")
    release = np.abs(depth.to_numpy(mv=0.0))
    return dem, release, dod.to_numpy()


def scores(res, obs_dod, cell_area):
    obs = ~np.isnan(obs_dod) & (np.abs(np.nan_to_num(obs_dod)) >= THRESH)
    sd = np.nan_to_num(res.dod)
    sim = (np.nan_to_num(res.h_max) >= THRESH) | (np.abs(sd) >= THRESH)
    tp, fp, fn = int((obs & sim).sum()), int((~obs & sim).sum()), int((obs & ~sim).sum())
    simd = np.abs(sd) >= THRESH  # like for like: simulated DoD vs observed DoD
    tpd, fpd, fnd = (int((obs & simd).sum()), int((~obs & simd).sum()), int((obs & ~simd).sum()))
    o = np.nan_to_num(obs_dod)
    return dict(
        TP=tp,
        FP=fp,
        FN=fn,
        F1=2 * tp / max(2 * tp + fp + fn, 1),
        TP_dod=tpd,
        FP_dod=fpd,
        FN_dod=fnd,
        F1_dod=2 * tpd / max(2 * tpd + fpd + fnd, 1),
        obs_eroded_m3=float(-o[o < 0].sum() * cell_area),
        obs_deposited_m3=float(o[o > 0].sum() * cell_area),
        sim_eroded_m3=float(-sd[sd < 0].sum() * cell_area),
        sim_deposited_m3=float(sd[sd > 0].sum() * cell_area),
        sim_entrained_m3=float(res.mass_balance[-1]["entrained_bed"]),
        t_end_s=float(res.t),
        stop_reason=res.stop_reason,
        substeps=int(res.n_substeps),
        max_rel_mass_error=float(res.max_rel_mass_error),
    )


def run(dem, release, delta, xi, phi_bed, c_bed, t_end=300.0, stop_energy=0.01):
    return simulate(
        dem,
        release,
        erodible=REGOLITH,
        params=dict(
            scheme="fv",
            rheology="voellmy",
            delta=delta,
            xi=xi,
            phi_bed=phi_bed,
            c_bed=c_bed,
            phi_int=0.0,
            rho=2000.0,
            rho_bed=2000.0,
            t_end=t_end,
            stop_speed=0.05,
            stop_energy=stop_energy,
            dt_report=2.0,
            release_in_dem=True,
        ),
    )


def figure(path, dem, obs_dod, res, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource

    z = dem.to_numpy()
    hs = LightSource(azdeg=315, altdeg=45).hillshade(
        np.nan_to_num(z, nan=np.nanmean(z)), vert_exag=2, dx=10, dy=10
    )
    fig, axs = plt.subplots(1, 3, figsize=(13, 6), constrained_layout=True)
    lim = 8.0
    for ax, data, t in (
        (axs[0], obs_dod, "observed DoD (m)"),
        (
            axs[1],
            np.where(np.abs(np.nan_to_num(res.dod)) >= THRESH, res.dod, np.nan),
            "simulated DoD (m)",
        ),
    ):
        ax.imshow(hs, cmap="gray")
        im = ax.imshow(data, cmap="RdBu", vmin=-lim, vmax=lim)
        ax.set_title(t)
        ax.set_axis_off()
    fig.colorbar(im, ax=axs[:2], shrink=0.7, label="elevation change (m)")
    axs[2].imshow(hs, cmap="gray")
    im2 = axs[2].imshow(
        np.where(np.nan_to_num(res.h_max) >= THRESH, res.h_max, np.nan), cmap="viridis"
    )
    axs[2].set_title("simulated max thickness (m)")
    axs[2].set_axis_off()
    fig.colorbar(im2, ax=axs[2], shrink=0.7)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out" / "msh2021_runout"))
    ap.add_argument("--quick", action="store_true", help="only the best-guess parameters")
    args = ap.parse_args(argv)
    if not DATA.exists():
        print(
            f"error: {DATA} not found (the ../shared folder beside the checkout)", file=sys.stderr
        )
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    dem, release, obs = load()
    area = dem.grid.cellarea
    grid = (
        [(12.0, 500.0, 5000.0)]
        if args.quick
        else list(
            itertools.product(
                (9.0, 12.0, 15.0, 18.0, 21.0, 25.0),
                (500.0, 1000.0, 2000.0),
                (500.0, 2000.0, 10000.0),
            )
        )
    )
    rows, best = [], None
    for delta, xi, c_bed in grid:
        phi_bed = delta + 5.0
        t0 = time.perf_counter()
        res = run(dem, release, delta, xi, phi_bed, c_bed)
        sc = scores(res, obs, area)
        sc.update(delta=delta, xi=xi, phi_bed=phi_bed, c_bed=c_bed, wall_s=time.perf_counter() - t0)
        rows.append(sc)
        print(
            f"delta {delta:4.1f} xi {xi:6.0f} c_bed {c_bed:6.0f}: F1 {sc['F1']:.3f} "
            f"(DoD {sc['F1_dod']:.3f}) "
            f"eroded {sc['sim_eroded_m3']:8.0f} deposited {sc['sim_deposited_m3']:8.0f} m3 "
            f"t {sc['t_end_s']:.0f} s ({sc['stop_reason']}, {sc['wall_s']:.1f} s wall)",
            flush=True,
        )
        if best is None or sc["F1"] > best[0]["F1"]:
            best = (sc, res)
    with open(out / "calibration.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    sc, res = best
    for name in ("h_max", "v_max", "h_final", "deposit", "erosion", "dem_final", "dod"):
        report(Field.from_numpy(getattr(res, name), like=dem), out / f"{name}.tif")
    (out / "scores.json").write_text(json.dumps(sc, indent=2))
    figure(
        out / "msh2021_runout.png",
        dem,
        obs,
        res,
        f"MSH 2021, fv Voellmy delta={sc['delta']:g} xi={sc['xi']:g} "
        f"phi_bed={sc['phi_bed']:g} c_bed={sc['c_bed']:g}: F1={sc['F1']:.2f}",
    )
    print(json.dumps(sc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
