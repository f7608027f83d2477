"""Figures and summary table of the LIGGGHTS column collapses (thesis Figs 3.11-3.17 style).

For every run folder RUNS/<case>/ (made by ``scripts/run_column_collapse.py``: dumps and
``run.json``) this runs the DSL post-analysis ``models/column_collapse.py`` into
OUT/<case>/ (skipped when OUT/<case>/summary.json is newer than the run and the analysis
code), then draws into OUT:

* ``fig_runout_vs_a.png`` -- (L_f - L_i)/L_i against a, rigid vs erodible, with Lube et al.
  (2005) 2-D laws (1.2 a, a < 1.8; 1.9 a^(2/3), a > 2.8) and the Balmforth & Kerswell (2005)
  exponents (a^0.9 wide channel, a^0.65 narrow slot; their prefactors are material-dependent,
  so they are fitted here to our rigid-bed points and drawn dashed);
* ``fig_height_vs_a.png`` -- H_f/L_i against a with Lube's H_f/L_i = a (a < 1.15), a^0.4;
* ``fig_coordination.png`` -- bulk coordination number against T = t/sqrt(H_i/g)
  (erodible, rigid, and both per a: Figs 3.12-3.13);
* ``fig_kinetic.png`` -- kinetic energy / E_0,col against T (Fig 3.14);
* ``fig_energies.png`` -- potential (less the bed's initial), kinetic, dissipated energy /
  E_0,col against T, one panel per a (Fig 3.15);
* ``fig_dissipated_vs_a.png`` -- final dissipated energy / E_0,col against a (Fig 3.16);
  (E_0,col = the column's initial energy; see maplang.analysis.granular)
* ``fig_velocity.png`` -- mean speed / sqrt(g H_i) against T (Fig 3.17);
* ``fig_profiles.png`` -- final deposit surface along x / L_i;
* ``summary_table.csv`` and ``summary_table.md`` -- one row per case;
* with ``--continuum``: ``continuum.csv``/``continuum.md`` and ``fig_continuum_vs_dem.png`` --
  the same collapses (flat bed, with and without a 3 d erodible layer beyond the gate) run with
  the depth-averaged runout model ``python -m maplang models/runout.py`` (inputs written as
  GeoTIFFs under OUT/continuum/<case>/inputs): Coulomb rheology, basal and internal
  friction ``--delta`` (default 25 deg, about the repose angle of frictional spheres
  without rolling resistance),
  erodible-layer friction ``--phi-bed`` (default 20 deg), bulk density 0.57 x 2650 kg/m3,
  square cells of one grain diameter over the slab width, closed boundaries, run until the
  fastest cell is below 2 mm/s (stop_energy off) or 5 s. The continuum
  front is the end of the continuous run of cells (mean over the width) with thickness
  >= 0.25 d, the same threshold as the DEM front.

Usage::

    python scripts/figures_column_collapse.py out/column_collapse out/column_collapse_analysis
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# the analysis is redone when any of these is newer than a case's summary.json
SOURCES = (
    ROOT / "models" / "column_collapse.py",
    ROOT / "maplang" / "analysis" / "granular.py",
    ROOT / "maplang" / "analysis" / "dump.py",
)
COLORS = {0.88: "tab:blue", 2.64: "tab:orange", 5.2: "tab:green", 8.86: "tab:red"}
STYLE = {"rigid": "--", "erodible": "-", "smooth": ":"}


def analyse_runs(runs: Path, out: Path, force: bool = False) -> list[dict]:
    """Run models/column_collapse.py on every RUNS/<case> with a run.json; return records."""
    from maplang import StaticFramework
    from maplang.framework.runner import load_model_class

    ColumnCollapse = load_model_class(ROOT / "models" / "column_collapse.py")

    records = []
    for run_json in sorted(runs.glob("*/run.json")):
        info = json.loads(run_json.read_text())
        case_dir = run_json.parent
        dest = out / case_dir.name
        summ = dest / "summary.json"
        newest = max(run_json.stat().st_mtime, *(p.stat().st_mtime for p in SOURCES))
        if force or not summ.exists() or summ.stat().st_mtime < newest:
            m = ColumnCollapse()
            m.dumps = str(case_dir / "dump_*.txt")
            m.L_i = float(info["L_i"])
            m.z_floor = str(info["z_floor"])
            m.dt = float(info["dt"])
            StaticFramework(m, out=dest, quiet=True).run()
        s = json.loads(summ.read_text())
        series = _read_series(dest / "series.csv")
        profile = _read_series(dest / "profile.csv")
        records.append(
            dict(
                case=case_dir.name,
                bed=info["bed"],
                a_nominal=info["aspect_ratio"],
                run=info,
                summary=s,
                series=series,
                profile=profile,
            )
        )
    if not records:
        raise SystemExit(f"no run.json under {runs}/*/ (run scripts/run_column_collapse.py first)")
    return records


def _read_series(path: Path) -> dict[str, np.ndarray]:
    with open(path) as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    return {h: body[:, k] for k, h in enumerate(head)}


def _nan(v):
    return math.nan if v is None else v


def fit_prefactor(a, y, exponent):
    """Least-squares prefactor c of y = c a^exponent in log space."""
    a, y = np.asarray(a, float), np.asarray(y, float)
    ok = (a > 0) & (y > 0)
    return float(np.exp(np.mean(np.log(y[ok]) - exponent * np.log(a[ok]))))


def fig_runout(records, out):
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for bed, mk in (("rigid", "s"), ("erodible", "o"), ("smooth", "x")):
        rs = [r for r in records if r["bed"] == bed]
        if not rs:
            continue
        a = [r["summary"]["aspect_ratio"] for r in rs]
        y = [_nan(r["summary"]["runout_norm"]) for r in rs]
        ax.plot(
            a,
            y,
            mk,
            ms=7,
            mfc="none" if bed == "rigid" else None,
            label=f"DEM, {bed} bed",
            color="k" if bed != "erodible" else "tab:red",
        )
    aa = np.linspace(0.5, 10, 200)
    ax.plot(aa[aa < 1.8], 1.2 * aa[aa < 1.8], "b-", lw=1, label="Lube et al. 2005: 1.2 a")
    ax.plot(
        aa[aa > 2.8],
        1.9 * aa[aa > 2.8] ** (2 / 3),
        "b-.",
        lw=1,
        label="Lube et al. 2005: 1.9 a$^{2/3}$",
    )
    rig = [r for r in records if r["bed"] == "rigid"]
    if rig:
        a = [r["summary"]["aspect_ratio"] for r in rig]
        y = [_nan(r["summary"]["runout_norm"]) for r in rig]
        for ex, name in ((0.9, "wide"), (0.65, "narrow")):
            c = fit_prefactor(a, y, ex)
            ax.plot(
                aa,
                c * aa**ex,
                ":",
                lw=1,
                color="gray" if name == "wide" else "tab:purple",
                label=f"Balmforth & Kerswell 2005 ({name}): {c:.2f} a$^{{{ex}}}$ (fitted c)",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("aspect ratio a = H$_i$/L$_i$")
    ax.set_ylabel("(L$_f$ - L$_i$)/L$_i$")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig_runout_vs_a.png", dpi=150)
    plt.close(fig)


def fig_height(records, out):
    fig, ax = plt.subplots(figsize=(5, 4))
    for bed, mk in (("rigid", "s"), ("erodible", "o")):
        rs = [r for r in records if r["bed"] == bed]
        ax.plot(
            [r["summary"]["aspect_ratio"] for r in rs],
            [_nan(r["summary"]["H_f_norm"]) for r in rs],
            mk,
            label=f"DEM, {bed} bed",
        )
    aa = np.linspace(0.5, 10, 200)
    ax.plot(
        aa,
        np.where(aa < 1.15, aa, aa**0.4),
        "b-",
        lw=1,
        label="Lube et al. 2005: a (a<1.15), a$^{0.4}$",
    )
    ax.set_xlabel("aspect ratio a")
    ax.set_ylabel("H$_f$/L$_i$")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig_height_vs_a.png", dpi=150)
    plt.close(fig)


def _series_panels(records, key, ylabel, fname, transform=None):
    beds = [b for b in ("erodible", "rigid") if any(r["bed"] == b for r in records)]
    fig, axes = plt.subplots(1, len(beds) + 1, figsize=(4.2 * (len(beds) + 1), 3.6), sharey=True)
    for ax, bed in zip(axes, beds, strict=False):
        for r in sorted((r for r in records if r["bed"] == bed), key=lambda r: r["a_nominal"]):
            y = transform(r) if transform else r["series"][key]
            ax.plot(
                r["series"]["T"],
                y,
                color=COLORS.get(r["a_nominal"]),
                label=f"a = {r['a_nominal']:g}",
            )
        ax.set_title(f"{bed} bed")
        ax.set_xlabel("T = t/sqrt(H$_i$/g)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[-1]
    for r in sorted(records, key=lambda r: r["a_nominal"]):
        if r["bed"] not in ("rigid", "erodible"):
            continue
        y = transform(r) if transform else r["series"][key]
        ax.plot(
            r["series"]["T"],
            y,
            STYLE[r["bed"]],
            color=COLORS.get(r["a_nominal"]),
            label=f"a = {r['a_nominal']:g}, {r['bed']}",
        )
    ax.set_title("erodible (solid) vs rigid (dashed)")
    ax.set_xlabel("T = t/sqrt(H$_i$/g)")
    ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(fname, dpi=150)
    plt.close(fig)


def fig_energies(records, out):
    ars = sorted({r["a_nominal"] for r in records if r["bed"] in ("rigid", "erodible")})
    fig, axes = plt.subplots(1, len(ars), figsize=(3.6 * len(ars), 3.4), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, a in zip(axes, ars, strict=True):
        for r in records:
            if r["a_nominal"] != a or r["bed"] not in STYLE:
                continue
            s, e0 = r["series"], r["summary"]["E_0_column"]
            pe_bed = r["summary"]["pe_bed_initial"]
            ls = STYLE[r["bed"]]
            ax.plot(
                s["T"],
                (s["pe"] - pe_bed) / e0,
                ls,
                color="tab:blue",
                label=f"potential ({r['bed']})",
            )
            ax.plot(
                s["T"],
                (s["ke_trans"] + s["ke_rot"]) / e0,
                ls,
                color="tab:red",
                label=f"kinetic ({r['bed']})",
            )
            ax.plot(
                s["T"], s["e_diss"] / e0, ls, color="tab:green", label=f"dissipated ({r['bed']})"
            )
        ax.set_title(f"a = {a:g}")
        ax.set_xlabel("T")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("E / E$_{0,col}$ (bed's initial E$_p$ removed)")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "fig_energies.png", dpi=150)
    plt.close(fig)


def fig_dissipated(records, out):
    fig, ax = plt.subplots(figsize=(5, 4))
    for bed, mk in (("rigid", "s--"), ("erodible", "o-")):
        rs = sorted((r for r in records if r["bed"] == bed), key=lambda r: r["a_nominal"])
        ax.plot(
            [r["summary"]["aspect_ratio"] for r in rs],
            [_nan(r["summary"]["e_diss_final_norm"]) for r in rs],
            mk,
            label=f"{bed} bed",
        )
    ax.set_xlabel("aspect ratio a")
    ax.set_ylabel("E$_{diss}$ / E$_{0,col}$ at the end")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig_dissipated_vs_a.png", dpi=150)
    plt.close(fig)


def fig_profiles(records, out):
    ars = sorted({r["a_nominal"] for r in records})
    fig, axes = plt.subplots(len(ars), 1, figsize=(7, 1.8 * len(ars)), squeeze=False)
    for ax, a in zip(axes[:, 0], ars, strict=True):
        for r in records:
            if r["a_nominal"] != a:
                continue
            li = r["summary"]["L_i"]
            p = r["profile"]
            ax.plot(
                p["x"] / li,
                p["profile_surface"] / li,
                STYLE.get(r["bed"], "-"),
                label=f"{r['bed']} (surface)",
            )
            ax.axvline(r["summary"]["L_f"] / li, ls=STYLE.get(r["bed"], "-"), color="gray", lw=0.8)
        ax.set_ylabel(f"a={a:g}\nz/L$_i$")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("x / L$_i$ (vertical lines: L$_f$)")
    fig.tight_layout()
    fig.savefig(out / "fig_profiles.png", dpi=150)
    plt.close(fig)


TABLE = [
    ("case", "case"),
    ("a", "aspect_ratio"),
    ("grains (col/bed)", None),
    ("(L_f-L_i)/L_i", "runout_norm"),
    ("Lube 1.2a", "runout_norm_lube_linear"),
    ("Lube 1.9a^(2/3)", "runout_norm_lube_power"),
    ("H_f/L_i", "H_f_norm"),
    ("Lube H_f/L_i", "H_f_norm_lube"),
    ("cn0", "cn_initial"),
    ("cn_min", "cn_min"),
    ("cn_end", "cn_final"),
    ("KE_peak/E0col", "ke_peak_norm"),
    ("T(KE_peak)", "T_ke_peak"),
    ("Ediss/E0col", "e_diss_final_norm"),
    ("T_rest", "T_rest"),
    ("bed entrained", None),
]


def table_rows(records):
    rows = []
    order = {"rigid": 0, "erodible": 1, "smooth": 2}
    for r in sorted(records, key=lambda r: (order.get(r["bed"], 3), r["a_nominal"])):
        s = r["summary"]
        row = []
        for label, key in TABLE:
            if label == "case":
                row.append(r["case"])
            elif label.startswith("grains"):
                row.append(f"{s['n_column']}/{s['n_bed']}")
            elif label == "bed entrained":
                row.append(f"{s['bed_grains_entrained']} ({1e3 * s['bed_mass_entrained']:.1f} g)")
            else:
                v = _nan(s[key])
                row.append("n/a" if v != v else f"{v:.3g}")
        rows.append(row)
    return [lab for lab, _ in TABLE], rows


def write_table(records, out):
    head, rows = table_rows(records)
    with open(out / "summary_table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        w.writerows(rows)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    (out / "summary_table.md").write_text("\n".join(lines) + "\n")
    return "\n".join(lines)


def continuum_runs(records, out, delta=25.0, phi_bed=20.0):
    """Run ``models/runout.py`` on each DEM case geometry (see the module doc); returns rows."""
    import subprocess

    from maplang import Field, readmap, report
    from maplang.analysis.granular import LOCAL_FRAME, deposit_grid

    model = ROOT / "models" / "runout.py"
    if not model.exists():
        raise SystemExit(f"--continuum needs {model}")
    rows = []
    done = set()
    for r in sorted(records, key=lambda r: r["a_nominal"]):
        if r["bed"] not in ("rigid", "erodible") or (r["a_nominal"], r["bed"]) in done:
            continue
        done.add((r["a_nominal"], r["bed"]))
        s, run = r["summary"], r["run"]
        d, li, hi = s["d_mean"], s["L_i"], s["H_i"]
        grid = deposit_grid(
            0.0,
            run["length"],
            0.0,
            run["width"],
            run["width"] / max(1, round(run["width"] / d)),
            crs=LOCAL_FRAME,
        )
        cell = grid.cellsize
        x = grid.xcoords()
        rel = np.zeros(grid.shape)
        rel[:, x < li] = hi
        ero = np.zeros(grid.shape)
        if r["bed"] == "erodible":
            ero[:, x > li] = 3 * d
        case = out / "continuum" / r["case"]
        maps = {}
        for name, arr in (("dem", np.zeros(grid.shape)), ("release", rel), ("erodible", ero)):
            maps[name] = report(Field.from_numpy(arr, like=grid), case / "inputs" / f"{name}.tif")
        sets = dict(
            dem=maps["dem"],
            release=maps["release"],
            erodible=maps["erodible"],
            rheology="coulomb",
            delta=delta,
            phi_int=delta,
            rho=0.57 * 2650.0,
            rho_bed=0.57 * 2650.0,
            phi_bed=phi_bed,
            t_end=5.0,
            stop_speed=0.002,
            stop_energy=0.0,
            dt_report=0.01,
            h_min=1e-4,
        )
        cmd = [sys.executable, "-m", "maplang", str(model), "--out", str(case), "--quiet"]
        for k, v in sets.items():
            cmd += ["--set", f"{k}={v}"]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        if proc.returncode != 0:
            raise SystemExit(f"models/runout.py failed for {r['case']}: {proc.stderr[-2000:]}")
        h = readmap(case / "h_final.tif").to_numpy(mv=0.0).mean(axis=0)
        erosion = readmap(case / "erosion.tif").to_numpy(mv=0.0)
        occ = h >= 0.25 * d
        end = int(np.argmax(~occ)) if (~occ).any() else len(h)
        lf = end * cell
        with open(case / "mass_balance.csv") as fh:
            bal = list(csv.DictReader(fh))
        rel_err = max((abs(float(q.get("rel_error", 0) or 0)) for q in bal), default=0.0)
        rows.append(
            dict(
                case=r["case"],
                a=s["aspect_ratio"],
                bed=r["bed"],
                dem_runout_norm=s["runout_norm"],
                continuum_runout_norm=(lf - li) / li,
                continuum_H_f_norm=float(h.max()) / li,
                dem_H_f_norm=s["H_f_norm"],
                continuum_t_stop=float(bal[-1].get("t", "nan")) if bal else math.nan,
                eroded_volume_per_width=float(erosion.sum()) * cell * cell / run["width"],
                mass_error=rel_err,
            )
        )
    with open(out / "continuum.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    head = [
        "case",
        "a",
        "DEM (L_f-L_i)/L_i",
        "continuum (L_f-L_i)/L_i",
        "DEM H_f/L_i",
        "continuum H_f/L_i",
        "continuum eroded m3/m",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for q in rows:
        lines.append(
            f"| {q['case']} | {q['a']:.3g} | {q['dem_runout_norm']:.3g} | "
            f"{q['continuum_runout_norm']:.3g} | {q['dem_H_f_norm']:.3g} | "
            f"{q['continuum_H_f_norm']:.3g} | {q['eroded_volume_per_width']:.3g} |"
        )
    (out / "continuum.md").write_text(
        f"Coulomb, delta = phi_int = {delta} deg, phi_bed = {phi_bed} deg\n\n"
        + "\n".join(lines)
        + "\n"
    )
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for bed, mk in (("rigid", "s"), ("erodible", "o")):
        q = [q for q in rows if q["bed"] == bed]
        ax.plot([v["a"] for v in q], [v["dem_runout_norm"] for v in q], mk, label=f"DEM, {bed}")
        ax.plot(
            [v["a"] for v in q],
            [v["continuum_runout_norm"] for v in q],
            mk + "--",
            mfc="none",
            label=f"depth-averaged, {bed}",
        )
    aa = np.linspace(0.5, 10, 100)
    ax.plot(aa[aa < 1.8], 1.2 * aa[aa < 1.8], "b-", lw=1, label="Lube 2005")
    ax.plot(aa[aa > 2.8], 1.9 * aa[aa > 2.8] ** (2 / 3), "b-", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("aspect ratio a")
    ax.set_ylabel("(L$_f$ - L$_i$)/L$_i$")
    ax.set_title(f"Coulomb {delta:g} deg, bed {phi_bed:g} deg", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig_continuum_vs_dem.png", dpi=150)
    plt.close(fig)
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, help="folder of run folders (run_column_collapse.py)")
    ap.add_argument("out", type=Path, help="analysis + figure folder")
    ap.add_argument(
        "--extra-runs",
        type=Path,
        action="append",
        default=[],
        help="more run folders (e.g. the smooth-bed case), analysed and tabulated",
    )
    ap.add_argument("--force", action="store_true", help="re-run the analysis of every case")
    ap.add_argument(
        "--continuum",
        action="store_true",
        help="also run the depth-averaged solver on the same collapses",
    )
    ap.add_argument("--delta", type=float, default=25.0, help="continuum friction angle, deg")
    ap.add_argument("--phi-bed", type=float, default=20.0, help="erodible-layer friction, deg")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    records = analyse_runs(args.runs, args.out, args.force)
    for extra in args.extra_runs:
        records += analyse_runs(extra, args.out, args.force)
    main_recs = [r for r in records if r["bed"] in ("rigid", "erodible")]
    fig_runout(records, args.out)
    fig_height(main_recs, args.out)
    _series_panels(
        main_recs,
        "cn_mean",
        "bulk coordination number (column grains)",
        args.out / "fig_coordination.png",
    )
    _series_panels(
        main_recs,
        None,
        "kinetic energy / E$_{0,col}$",
        args.out / "fig_kinetic.png",
        transform=lambda r: (
            (r["series"]["ke_trans"] + r["series"]["ke_rot"]) / r["summary"]["E_0_column"]
        ),
    )
    _series_panels(main_recs, "v_mean_norm", "V / sqrt(g H$_i$)", args.out / "fig_velocity.png")
    fig_energies(main_recs, args.out)
    fig_dissipated(main_recs, args.out)
    fig_profiles(records, args.out)
    print(write_table(records, args.out))
    if args.continuum:
        print(continuum_runs(records, args.out, args.delta, args.phi_bed))


if __name__ == "__main__":
    main()
