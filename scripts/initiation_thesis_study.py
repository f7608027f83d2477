"""Thesis study (ch. 4.1-4.3): infinite slope 35/40/45 deg, rain 0.2/0.4/0.6 k_sat, 25 days.

Soil of thesis Table 4.1: gamma 16 kN/m3, c' 3 kPa, phi' 27 deg, k_sat 1e-5 m/s, 5 m thick,
compressibility m_v 1e-5 1/kPa. The thesis does not give its SWCC's parameters (only its figure
4.4), so the Fredlund–Xing curve here is an ASSUMPTION: theta_s 0.45, a 30 kPa, n 1.5, m 1,
psi_r 1500 kPa. Method: ``greenampt`` (Chen & Young 2006; rain < k_sat so no ponding, the
front advances at R/dtheta) with the suction kept below the front, strength by Fredlund et al.
(1978) with phi_b = phi' (upper bound) and phi_b = 15 deg. Probability of failure: suction ~
Normal(60 kPa, COV 30 %) as in the thesis, 2000 Latin-hypercube samples (each changes theta_i,
so the front speed too), and FOSM. Also the Iverson/TRIGRS answer (water table at the base,
D0 = k_sat / (m_v gamma_w)). Prints the comparison table and writes
OUT/fs_vs_time.png, OUT/pof_vs_time.png, OUT/variants_fs_vs_time.png, OUT/summary.json.

Comparison with the thesis (FS after 7 days at 0.4 k_sat, slopes 35/40/45 deg; thesis
2.1/1.916/1.72). Green–Ampt with 60 kPa: 0.81/0.68/0.59 — the front passes the 5 m base in
about a day and the wet soil has FS below 1 at 5 m (a plain infinite slope with this soil is
below 1 without suction). Nothing about suction alone can change that: in 7 days 0.4 k_sat
brings 2.42 m of water and a dry 5 m column stores at most 2.25 m. The thesis numbers are
those of a wetted zone only ~0.3 m deep (0.29/0.29/0.31 m) above soil that keeps its
strength. Variants (``thesis_variants``): A, 60 kPa with only a fraction of the rain
infiltrating: at most the t = 0 values 1.62/1.46/1.35 (60 kPa at 5 m is too little; the thesis
FS needs ~95 kPa there with phi_b = phi'); B, 750 kPa at the surface decreasing hydrostatically
with depth, all rain infiltrating: 0.81/0.68/0.59; C, B with 4.5 % of the rain infiltrating
(fitted, one number for the three slopes): 2.07/1.89/1.77 after 7 days and 1.18/1.03/0.93 after
21 days. So the thesis trend is reproduced only if ~95 % of the rain runs off (as a SEEP/W
slope surface may let it) and the suction is far above 60 kPa at depth; neither follows from
Table 4.1 with Green–Ampt or Iverson, whose runs here stay the honest baseline.

    python scripts/initiation_thesis_study.py [--out out/initiation_thesis] [--samples 2000]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402
from scipy.stats import qmc  # noqa: E402

from maplang import Field, Grid  # noqa: E402
from maplang.ops.stability import (  # noqa: E402
    fredlund_xing,
    greenampt_front,
    greenampt_fs,
    infinite_slope_fs,
    iverson_fs,
)

GAMMA, C, PHI, KS, H, MV = 16e3, 3e3, 27.0, 1e-5, 5.0, 1e-5
GW = 9.81e3
SWCC = dict(theta_s=0.45, a=30.0, n=1.5, m=1.0, psi_r=1500.0)
SLOPES = (35.0, 40.0, 45.0)
RAINS = (0.2, 0.4, 0.6)
THESIS_FS_7D = {35.0: 2.1, 40.0: 1.916, 45.0: 1.72}
DAYS = np.arange(0, 25.01, 0.25)


def row(n):
    return Grid.from_origin(0.0, float(n), 1.0, (1, n), crs="EPSG:32643")


def run_ga(beta, frac, suction, phi_b):
    """FS(t) for suction samples (kPa, 1-D array): shape (len(DAYS), n)."""
    g = row(suction.size)
    s = Field.from_numpy(suction[None, :], like=g)
    theta_i = fredlund_xing(s, SWCC["theta_s"], SWCC["a"], SWCC["n"], SWCC["m"], SWCC["psi_r"])
    dth = Field.from_numpy(SWCC["theta_s"] - theta_i.values, like=g)
    se0 = Field.from_numpy(theta_i.values / SWCC["theta_s"], like=g)
    psi0 = Field.from_numpy(-suction[None, :] * 1e3 / GW, like=g)
    sf = Field.from_numpy(suction[None, :] * 1e3 / GW, like=g)
    sl = Field.full(beta, g)
    F = Field.full(0.0, g)
    out = np.empty((DAYS.size, suction.size))
    cb = math.cos(math.radians(beta))
    for k, d in enumerate(DAYS):
        if k:
            F = greenampt_front(sl, F, (d - DAYS[k - 1]) * 86400.0, frac * KS, KS, dth, sf)
        zw = Field.from_numpy(F.values / (dth.values * cb), like=g)
        out[k] = greenampt_fs(
            sl,
            H,
            zw,
            psi0,
            C,
            PHI,
            GAMMA,
            gamma_w=GW,
            strength="phib",
            phi_b=phi_b,
            se0=se0,
            nz=100,
        )[0].values[0]
    return out


def run_iverson(beta, frac):
    g = row(1)
    d0 = KS / (MV * GW / 1e3)
    fs = []
    for d in DAYS:
        fs.append(
            iverson_fs(
                Field.full(beta, g),
                H,
                H,
                KS,
                d0,
                C,
                PHI,
                GAMMA,
                [frac * KS],
                [0.0, 1e9],
                max(d, 1e-6) * 86400.0,
                nz=50,
                gamma_w=GW,
            )[0].values[0, 0]
        )
    return np.array(fs)


def fs_wet_front(beta, z):
    """FS of the wetted zone (psi = 0) at vertical depth z: tan(phi)/tan(beta) + c/(gamma z s c)."""
    b = math.radians(beta)
    return math.tan(math.radians(PHI)) / math.tan(b) + C / (GAMMA * z * math.sin(b) * math.cos(b))


def run_runoff(beta, frac, infil_fraction, phi_b=PHI, suction=60.0):
    """Variant A: only ``infil_fraction`` of the rain infiltrates (the rest runs off, as on the
    thesis' SEEP/W slope surface); otherwise the Green–Ampt case. FS(t) over DAYS."""
    g = row(1)
    s = np.array([suction])
    theta_i = fredlund_xing(
        Field.from_numpy(s[None, :], like=g),
        SWCC["theta_s"],
        SWCC["a"],
        SWCC["n"],
        SWCC["m"],
        SWCC["psi_r"],
    )
    dth = Field.from_numpy(SWCC["theta_s"] - theta_i.values, like=g)
    psi0 = Field.full(-suction * 1e3 / GW, g)
    sf = Field.full(suction * 1e3 / GW, g)
    sl = Field.full(beta, g)
    F = Field.full(0.0, g)
    cb = math.cos(math.radians(beta))
    out = np.empty(DAYS.size)
    for k, d in enumerate(DAYS):
        if k:
            F = greenampt_front(
                sl, F, (d - DAYS[k - 1]) * 86400.0, infil_fraction * frac * KS, KS, dth, sf
            )
        zw = Field.from_numpy(F.values / (dth.values * cb), like=g)
        out[k] = greenampt_fs(
            sl,
            H,
            zw,
            psi0,
            C,
            PHI,
            GAMMA,
            gamma_w=GW,
            strength="phib",
            phi_b=phi_b,
            se0=1.0,
            nz=200,
        )[0].values[0, 0]
    return out


def run_profile(beta, frac, s_top=750.0, s_base=None, phi_b=PHI, infil_fraction=1.0, nz=500):
    """Variant B: initial suction decreasing with depth from ``s_top`` kPa at the surface
    (thesis: -750 kPa at the crest), hydrostatically (gamma_w per metre: 701 kPa at 5 m) or, with
    ``s_base``, linearly to ``s_base`` kPa at the 5 m base; water content from
    the SWCC at each depth, so the front slows where the soil is dry: it is at z_f where
    int_0^z_f (theta_s - theta_i(z)) dz = infiltrated depth (all rain below k_sat infiltrates,
    times ``infil_fraction``). Wetted zone psi = 0, below it the initial suction with phi_b.
    FS = minimum over depth (infinite_slope_fs at nz + 1 depths and at the front)."""
    z = H * np.arange(1, nz + 1) / nz
    if s_base is None:
        suction = s_top - GW * z / 1e3
    else:
        suction = s_top + (s_base - s_top) * z / H
    g = row(nz)
    theta_i = fredlund_xing(
        Field.from_numpy(suction[None, :], like=g),
        SWCC["theta_s"],
        SWCC["a"],
        SWCC["n"],
        SWCC["m"],
        SWCC["psi_r"],
    ).values[0]
    store = np.concatenate([[0.0], np.cumsum((SWCC["theta_s"] - theta_i) * H / nz)])
    zz = np.concatenate([[0.0], z])
    sl = Field.full(beta, g)
    out = np.empty(DAYS.size)
    for k, d in enumerate(DAYS):
        water = infil_fraction * frac * KS * d * 86400.0
        zf = float(np.interp(water, store, zz)) if water < store[-1] else H
        psi = np.where(z <= zf, 0.0, -suction * 1e3 / GW)
        fs = infinite_slope_fs(
            sl,
            Field.from_numpy(z[None, :], like=g),
            Field.from_numpy(psi[None, :], like=g),
            C,
            PHI,
            GAMMA,
            gamma_w=GW,
            strength="phib",
            phi_b=phi_b,
        ).values[0]
        out[k] = min(fs.min(), fs_wet_front(beta, zf) if zf > 0 else np.inf)
    return out


def thesis_variants(out: Path) -> dict:
    """Which assumptions reproduce the thesis' FS after 7 days at 0.4 k_sat (2.1/1.916/1.72)?

    Two facts bound the answer. (1) The thesis numbers fit a wetted zone (psi = 0) only ~0.3 m
    deep above soil that keeps its strength: fs_wet_front(beta, z) equals them at
    z = 0.29/0.29/0.31 m. (2) In 7 days 0.4 k_sat brings 2.42 m of water, more than the whole
    5 m column can store even if bone dry (porosity 0.45: 2.25 m): with all rain infiltrating
    (Green–Ampt says so for rain < k_sat) the front is past the base whatever the suction, and
    FS is the wet value 0.81/0.68/0.59. Variants: A, uniform 60 kPa with only a fraction of the
    rain infiltrating (the rest running off, as the thesis' SEEP/W slope surface can); B, the
    suction profile from 750 kPa at the surface decreasing hydrostatically with depth, all rain
    infiltrating; C, B with the infiltrated fraction fitted (least squares over the three
    slopes) to the thesis. A is then run with C's fraction.
    """
    k7 = int(np.searchsorted(DAYS, 7.0))
    k21 = int(np.searchsorted(DAYS, 21.0))
    res = {
        "z_front_matching_thesis_m": {},
        "rain_7d_m": 0.4 * KS * 7 * 86400,
        "max_storage_5m_m": SWCC["theta_s"] * H,
    }
    for beta in SLOPES:
        b = math.radians(beta)
        t = math.tan(math.radians(PHI)) / math.tan(b)
        res["z_front_matching_thesis_m"][beta] = C / (
            GAMMA * math.sin(b) * math.cos(b) * (THESIS_FS_7D[beta] - t)
        )
    fracs = np.geomspace(0.005, 0.5, 81)
    err = []
    for f in fracs:
        fs7 = [run_profile(beta, 0.4, infil_fraction=f, nz=200)[k7] for beta in SLOPES]
        err.append(sum((a / THESIS_FS_7D[bb] - 1) ** 2 for a, bb in zip(fs7, SLOPES, strict=True)))
    best = float(fracs[int(np.argmin(err))])
    res["infiltrated_fraction_C"] = best
    for key in ("A_runoff_60kPa", "B_profile_750kPa", "C_profile_and_runoff"):
        res[key] = {"fs_7d": {}, "fs_21d": {}}
    fig, axs = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    print(
        f"\nrain in 7 d at 0.4 k_sat: {res['rain_7d_m']:.2f} m; a dry 5 m column stores at most "
        f"{res['max_storage_5m_m']:.2f} m"
    )
    print(
        f"Variants at 0.4 k_sat. A: 60 kPa, {best:.4f} of the rain infiltrates; B: 750 kPa at "
        f"the surface, hydrostatic decrease, all rain infiltrates; C: B with {best:.4f} "
        "infiltrating (fitted)"
    )
    print(
        f"{'slope':>5} | thesis 7d | GA 7d | A 7d  | A 21d | B 7d  | C 7d  | C 21d | "
        f"z_f for thesis (m)"
    )
    for j, beta in enumerate(SLOPES):
        base = run_ga(beta, 0.4, np.array([60.0]), PHI)[:, 0]
        curves = {
            "A_runoff_60kPa": run_runoff(beta, 0.4, best),
            "B_profile_750kPa": run_profile(beta, 0.4),
            "C_profile_and_runoff": run_profile(beta, 0.4, infil_fraction=best),
        }
        for key, c in curves.items():
            res[key]["fs_7d"][beta] = float(c[k7])
            res[key]["fs_21d"][beta] = float(c[k21])
        a_, b_, c_ = curves.values()
        print(
            f"{beta:5.0f} | {THESIS_FS_7D[beta]:9.3f} | {base[k7]:5.3f} | {a_[k7]:5.3f} | "
            f"{a_[k21]:5.3f} | {b_[k7]:5.3f} | {c_[k7]:5.3f} | {c_[k21]:5.3f} | "
            f"{res['z_front_matching_thesis_m'][beta]:.3f}"
        )
        axs[j].plot(DAYS, base, label="Green–Ampt, 60 kPa, all rain infiltrates")
        axs[j].plot(DAYS, a_, label=f"A: 60 kPa, {best:.3f} of the rain infiltrates")
        axs[j].plot(DAYS, b_, "--", label="B: 750 kPa at surface, hydrostatic, all rain")
        axs[j].plot(DAYS, c_, ":", lw=2, label=f"C: B with {best:.3f} infiltrating")
        axs[j].plot([7], [THESIS_FS_7D[beta]], "k*", ms=10, label="thesis, 7 d")
        axs[j].axhline(1.0, color="k", lw=0.8)
        axs[j].set_title(f"slope {beta:.0f}°, rain 0.4 k_sat")
        axs[j].set_xlabel("rain duration (days)")
    axs[0].set_ylabel("minimum FS")
    axs[0].set_ylim(0, 4)
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "variants_fs_vs_time.png", dpi=120)
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/initiation_thesis")
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    u = qmc.LatinHypercube(d=1, seed=a.seed).random(a.samples)[:, 0]
    suction = np.maximum(stats.norm(60.0, 18.0).ppf(u), 0.5)
    summary = {"assumed_swcc": SWCC, "days": DAYS.tolist(), "cases": {}}
    g1 = row(1)
    fig, axs = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    fig2, axs2 = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    print(
        f"{'slope':>5} {'rain':>4} | FS dry 5m | FS t=0 | FS 7d (phib=phi) | FS 7d (phib=15)"
        f" | thesis 7d | t fail (d) | PoF 7d | PoF 21d | FOSM 21d | Iverson 7d"
    )
    for j, beta in enumerate(SLOPES):
        dry = infinite_slope_fs(Field.full(beta, g1), H, 0.0, C, PHI, GAMMA).values[0, 0]
        for frac in RAINS:
            det = run_ga(beta, frac, np.array([60.0]), PHI)[:, 0]
            det15 = run_ga(beta, frac, np.array([60.0]), 15.0)[:, 0]
            mc = run_ga(beta, frac, suction, PHI)
            pof = (mc < 1.0).mean(axis=1)
            # FOSM on suction (+-1 sd) around the mean
            up = run_ga(beta, frac, np.array([78.0]), PHI)[:, 0]
            dn = run_ga(beta, frac, np.array([42.0]), PHI)[:, 0]
            sig = np.abs(up - dn) / 2.0
            with np.errstate(divide="ignore", invalid="ignore"):
                fosm = np.where(
                    sig > 0,
                    stats.norm.cdf((1 - det) / np.where(sig > 0, sig, 1)),
                    (det < 1).astype(float),
                )
            iv = run_iverson(beta, frac)
            k7 = int(np.searchsorted(DAYS, 7.0))
            k21 = int(np.searchsorted(DAYS, 21.0))
            fail = DAYS[np.argmax(det < 1)] if np.any(det < 1) else None
            key = f"{beta:.0f}deg_{frac}ksat"
            summary["cases"][key] = dict(
                fs_dry_5m=dry,
                fs_t0=det[0],
                fs_7d=det[k7],
                fs_7d_phib15=det15[k7],
                thesis_fs_7d=THESIS_FS_7D[beta] if frac == 0.4 else None,
                t_fail_days=fail,
                pof_7d=pof[k7],
                pof_21d=pof[k21],
                fosm_21d=fosm[k21],
                iverson_fs_7d=iv[k7],
                fs=det.tolist(),
                pof=pof.tolist(),
            )
            th = f"{THESIS_FS_7D[beta]:.3f}" if frac == 0.4 else "  -  "
            print(
                f"{beta:5.0f} {frac:4.1f} | {dry:9.3f} | {det[0]:6.3f} | {det[k7]:16.3f} | "
                f"{det15[k7]:15.3f} | {th:>9} | {fail!s:>10} | {pof[k7]:6.3f} | "
                f"{pof[k21]:7.3f} | {fosm[k21]:8.3f} | {iv[k7]:.3f}"
            )
            axs[j].plot(DAYS, det, label=f"{frac} k_sat (phi_b = phi')")
            axs[j].plot(DAYS, det15, "--", label=f"{frac} k_sat (phi_b = 15°)")
            axs2[j].plot(DAYS, pof, label=f"{frac} k_sat MC")
            axs2[j].plot(DAYS, fosm, ":", label=f"{frac} k_sat FOSM")
        axs[j].axhline(1.0, color="k", lw=0.8)
        axs[j].plot([7], [THESIS_FS_7D[beta]], "k*", ms=10, label="thesis, 7 d, 0.4 k_sat")
        axs[j].set_title(f"slope {beta:.0f}°")
        axs2[j].set_title(f"slope {beta:.0f}°")
        axs[j].set_xlabel("rain duration (days)")
        axs2[j].set_xlabel("rain duration (days)")
    axs[0].set_ylabel("minimum FS (Green–Ampt, suction 60 kPa)")
    axs2[0].set_ylabel("P(FS < 1), suction N(60 kPa, 30 %)")
    axs[0].legend(fontsize=7)
    axs2[0].legend(fontsize=7)
    fig.tight_layout()
    fig2.tight_layout()
    fig.savefig(out / "fs_vs_time.png", dpi=120)
    fig2.savefig(out / "pof_vs_time.png", dpi=120)
    # what reproduces the thesis: the suction needed at the base (5 m) for its FS after 7 days
    req = {}
    for beta in SLOPES:
        b = math.radians(beta)
        den = GAMMA * H * math.sin(b) * math.cos(b)
        t = math.tan(math.radians(PHI))
        req[beta] = ((THESIS_FS_7D[beta] - t / math.tan(b)) * den - C) / t / 1e3
    summary["suction_needed_at_5m_for_thesis_fs_7d_kpa"] = req
    print(
        "suction (kPa, phi_b = phi') still acting at 5 m that the thesis FS after 7 d implies:",
        {k: round(v, 1) for k, v in req.items()},
    )
    th_i = fredlund_xing(
        Field.full(60.0, g1), SWCC["theta_s"], SWCC["a"], SWCC["n"], SWCC["m"], SWCC["psi_r"]
    ).values[0, 0]
    dth = SWCC["theta_s"] - th_i
    crit = {}
    for beta in SLOPES:
        b = math.radians(beta)
        t = math.tan(math.radians(PHI))
        zc = C / (GAMMA * math.sin(b) * math.cos(b) * (1 - t / math.tan(b)))
        # infiltration rate that brings the front to z_c only after 21 days (thesis PoF > 50 %)
        crit[beta] = dict(
            z_crit_m=zc, infiltration_for_21d_over_0p4ksat=dth * zc / (21 * 86400) / (0.4 * KS)
        )
    summary["dtheta_at_60kPa"] = dth
    summary["wetted_critical_depth"] = crit
    print(
        f"dtheta at 60 kPa = {dth:.3f}; front depth after 7 d at 0.4 k_sat = "
        f"{0.4 * KS * 7 * 86400 / dth:.1f} m (soil 5 m)"
    )
    print(
        "wetted-zone critical depth z_c and the fraction of 0.4 k_sat rain that may infiltrate "
        "for the front to reach z_c only after 21 d:",
        {
            k: (round(v["z_crit_m"], 2), round(v["infiltration_for_21d_over_0p4ksat"], 4))
            for k, v in crit.items()
        },
    )
    variants = thesis_variants(out)
    summary["variants_7d_0p4ksat"] = variants
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"wrote {out}/fs_vs_time.png, pof_vs_time.png, variants_fs_vs_time.png, summary.json")


if __name__ == "__main__":
    main()
