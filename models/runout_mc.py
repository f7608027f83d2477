"""Monte Carlo uncertainty of landslide runout (thesis 4.6-4.7): Latin hypercube on xi and delta.

A thin Monte Carlo model on top of the runout model (``models/runout.py``, function
:func:`simulate`; its parameters are declared once in :class:`maplang.runout.RunoutParameters`,
this model adds the distributions of ``xi`` and ``delta`` and the Monte Carlo options): every
sample is one full runout simulation with its own turbulence
coefficient ``xi`` and basal friction angle ``delta`` (and any other parameter the case file
puts under ``[uncertain]``); the per-cell results are folded into streaming aggregates by the
framework, so 2000 samples never sit in memory. Run::

    python -m maplang models/runout_mc.py --config models/cases/peringalam.toml
    python -m maplang models/runout_mc.py --config models/cases/peringalam.toml \\
        --samples 2000 --workers 2 --out out/peringalam_mc

Sampling: ``xi ~ N(250, 15) m/s^2`` and ``delta ~ N(34, 4) deg`` (Peringalam, thesis 4.6; the
case files give Kaipalli's N(275, 5) and N(29, 2)), each truncated to the physical range the
thesis quotes for debris flows (Hungr & Evans 1996): ``xi`` in [100, 600] m/s^2, ``delta`` in
[0, 40] deg. Latin hypercube (``scipy.stats.qmc``) seeded by ``--seed``.

Definitions (documented choices):

* **reach**: a sample reaches a cell when its maximum flow thickness there is at least
  ``h_reach`` (default 0.1 m); ``p_reach.tif`` = (number of samples reaching) / (samples).
* **deposit depth**: the flow thickness left in a cell when the run ends (``h_final``, m,
  vertical), whether or not the last film has fully stopped. ``p_depth_0_2.tif`` ...
  ``p_depth_gt_6.tif`` are the probabilities that it lies in [h_reach, 2), [2, 4), [4, 6) and
  >= 6 m; cells the sample does not reach (deposit < h_reach) count in no class, so the four
  classes and "not reached" sum to 1.
* **stopping rule**: a run ends at the first master step (``dt_report`` s) where the volume of
  flow faster than ``moving_speed`` is below ``moving_fraction`` of the flow volume, or when
  every speed is below ``stop_speed``, or the kinetic energy falls below ``stop_energy`` of its
  peak (the solver's rule), or at ``t_end``. (On slopes steeper than delta a thin
  film keeps draining at a few dm/s for minutes; the moving-volume rule stops there.)
* points **D** (deposition) and **R** (transition): the ``Points`` parameter ``points``
  (``"D:x:y;R:x:y"`` or a TOML table ``{ D = [x, y], R = [x, y] }``, map coordinates); per
  sample the maximum thickness and speed and the final thickness in the point's cell (no time
  series: each sample keeps only these maxima).
* **deposition zone**: cells of ``zones`` equal to ``deposition_code``; without zones, the
  cells where ``observed_dod >= h_reach``; the deposited volume is the final thickness summed
  over it times the cell area (m^3).

Batches: with either scheme the model is batch-capable: a worker advances each ``--batch`` of
samples (default chosen by the framework, up to 64) together in one
:class:`~maplang.runout.batch_solver.BatchRunoutSolver`, each sample with its own parameter
values, CFL steps, stopping rule and stop time, its results equal to its one-sample run bit
for bit (``batched = false`` runs them one at a time).

Outputs in ``--out`` (GeoTIFF, CRS and nodata -9999 kept): ``p_reach``, ``p_depth_0_2``,
``p_depth_2_4``, ``p_depth_4_6``, ``p_depth_gt_6``, ``h_max_mean``, ``h_max_sd``,
``v_max_mean``, ``v_max_sd``, ``dod_mean``, ``dod_sd`` (sd with ddof = 1; the simulated DEM
of difference is ``dem_final - dem`` with the DEM as given, so with ``release_in_dem`` it is
taken against the pre-event surface, like an observed DoD); ``samples.csv`` (sample, xi,
delta, and per sample ``h_max_D, v_max_D, h_max_R, v_max_R, h_final_D, h_max``, ``h_max_path``
(outside the release cells), ``v_max, deposit_volume, volume_final, t_end, substeps,
mass_error``); ``summary.csv`` / ``summary.md`` (thesis
Table 4.3 shape: mean and sd of each output, normal fit by ``scipy.stats.norm.fit``, the
thesis's value beside it), ``normal_fits.csv`` (mean, sd, and the fitted CDF at the 5/50/95 %
quantiles), ``zone_stats.csv`` (share of the deposition area with probability >= 0.8, for
reach and each depth class, thesis 4.7), ``summary.json`` (all of it, plus
``P(h_max_D >= observed_depth_D)`` empirical and from the fitted normal) and PNG figures in
``figures/`` (probability maps over the hillshade, histograms with the fitted normal, CDFs,
the sampled xi-delta scatter).
"""

from __future__ import annotations

import csv
import inspect
import json
import math
import statistics
from dataclasses import replace
from pathlib import Path

import numpy as np

from maplang import (
    Field,
    MonteCarloModel,
    Parameter,
    StaticModel,
    TruncNormal,
    abs,
    cover,
    defined,
    ifthen,
    ifthenelse,
    mapmaximum,
    maptotal,
    scalar,
    values_at,
)
from maplang.atomic import atomic_write_csv, atomic_write_text
from maplang.framework.runner import load_model_class
from maplang.runout import RunoutInputError, RunoutParameters, read_release, solver_params
from maplang.runout import summary as mc_summary
from maplang.runout.batch_solver import BatchRunoutSolver
from maplang.runout.inputs import edge_outlet
from maplang.runout.summary import column as _column

#: the runout model script this Monte Carlo samples (its massmov2d scheme and simulate())
runout = inspect.getmodule(load_model_class(Path(__file__).with_name("runout.py")))
simulate = runout.simulate
simulate_batch = runout.simulate_batch

#: bytes per grid cell of one sample of a batch (float64): the 31 scratch arrays of the
#: compiled sub-step, 9 state arrays, the per-sample solvers' arrays while the batch is built,
#: the result and collected maps; measured 354 (peak RSS of a 500 x 500 batch of 64 samples,
#: 5.7 GiB, docs/runout_mc.md), plus a quarter for safety
BATCH_BYTES_PER_CELL = 8 * 56

__all__ = ["RunoutMC", "DEPTH_CLASSES", "summarise", "zone_statistics"]

#: deposit-depth class edges (m); the first edge is replaced by ``h_reach``
DEPTH_CLASSES = (("0_2", 0.0, 2.0), ("2_4", 2.0, 4.0), ("4_6", 4.0, 6.0), ("gt_6", 6.0, 1e6))

#: per-sample outputs summarised like thesis Table 4.3: (column, description, unit, thesis key)
OUTPUTS = (
    ("h_max_D", "maximum flow height at point D", "m", "h_max_D"),
    ("h_max_path", "maximum flow height outside the release area", "m", "h_max"),
    ("h_max", "maximum flow height anywhere (release included)", "m", None),
    ("v_max_R", "maximum flow velocity at point R", "m/s", "v_max_R"),
    ("v_max_D", "maximum flow velocity at point D", "m/s", "v_max_D"),
    ("v_max", "maximum flow velocity anywhere", "m/s", "v_max"),
    ("deposit_volume", "volume deposited in the deposition zone", "m3", "deposit_volume"),
    ("h_final_D", "final deposit depth at point D", "m", "h_final_D"),
    ("h_max_R", "maximum flow height at point R", "m", "h_max_R"),
)


class RunoutMC(RunoutParameters, StaticModel, MonteCarloModel):
    """Monte Carlo runout with entrainment: P(reach), P(deposit depth class), Table 4.3."""

    default_samples = 2000
    report_aggregates = False  # the maps are written under their own names in postmcloop

    # the runout parameters are RunoutParameters'; xi and delta get their distributions
    xi = replace(RunoutParameters.xi, dist=TruncNormal(mean=250.0, sd=15.0, min=100.0, max=600.0))
    delta = replace(RunoutParameters.delta, dist=TruncNormal(mean=34.0, sd=4.0, min=0.0, max=40.0))
    # Monte Carlo options
    case_name = Parameter("runout", help="case name used in titles and summaries")
    release_factor = Parameter(
        1.0,
        range=(-1e3, 1e3),
        help="multiplies the release raster (-1 for a file of negative scar depths)",
    )
    zones = Parameter("", help="zone raster (nominal; empty = none)")
    deposition_code = Parameter(3, help="zone code of the deposition zone")
    observed_dod = Parameter(
        "",
        help="observed DEM of difference (m), for the deposition area "
        "when there are no zones, and a ROC of p_reach",
    )
    observed_depth_D = Parameter(
        -1.0, unit="m", help="observed deposit depth at D for P(h_max_D >= it); < 0 none"
    )
    reference = Parameter(
        "",
        help="JSON with the thesis's Table 4.3 values to print beside the "
        "results (a case.json of scripts/build_synthetic_cases.py, "
        "key thesis.table_4_3); empty = none",
    )
    h_reach = Parameter(
        0.1,
        unit="m",
        range=(1e-6, None),
        help="minimum max-thickness for a cell to count as reached",
    )
    phi_bed_offset = Parameter(
        0.0, unit="deg", range=(-45.0, 45.0), help="with phi_bed < 0: phi_bed = delta + this"
    )
    moving_speed = Parameter(
        0.3,
        unit="m/s",
        range=(0.0, None),
        help="speed above which flow counts as moving (stopping rule)",
    )
    moving_fraction = Parameter(
        0.02, range=(0.0, 1.0), help="stop when the moving volume is below this share (0 off)"
    )
    figures = Parameter(True, help="write the PNG figures after the samples")
    batched = Parameter(
        True,
        help="advance each --batch of samples together (false: one sample at a "
        "time, the same results bit for bit)",
    )

    # -- batches of samples (--batch) -------------------------------------------------------------
    @property
    def batch_capable(self) -> bool:
        """Both schemes advance a batch of samples in one pass (maplang.runout.batch_solver);
        ``batched = false`` runs a batch's samples one after the other."""
        return bool(self.batched) and self.scheme in runout.BATCH_SCHEMES

    def batch_bytes_per_sample(self) -> int | None:
        """Memory of one sample of a batch (:data:`BATCH_BYTES_PER_CELL` per grid cell)."""
        if not self.batch_capable:
            return None
        ny, nx = self.dem_map.shape
        return BATCH_BYTES_PER_CELL * ny * nx

    # -- before the samples ---------------------------------------------------------------------
    def _read_reference(self) -> dict:
        """The ``reference`` JSON (checked before the samples run, so a bad file costs no run)."""
        if not self.reference:
            return {}
        path = Path(self.reference)
        try:
            doc = json.loads(path.read_text())
        except OSError as exc:
            raise RunoutInputError(f"reference: cannot read {path}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise RunoutInputError(f"reference: {path} is not valid JSON ({exc})") from None
        if not isinstance(doc, dict):
            raise RunoutInputError(f"reference: {path} must hold a JSON object")
        return doc

    def premcloop(self):
        self.reference_doc = self._read_reference()
        dem = scalar(self.readDeterministic(self.dem))
        self.dem_map = dem
        grid = dem.grid
        rel = read_release(self.release, dem, self.release_thickness, self.readDeterministic)
        grid.check_same(rel.grid, f"dem ({self.dem}) and release ({self.release})")
        self.outlet_map = None
        if self.outlet == "edges":
            self.outlet_map = edge_outlet(grid.shape)
        elif self.outlet:
            self.outlet_map = self.readDeterministic(self.outlet)
            grid.check_same(self.outlet_map.grid, f"dem ({self.dem}) and outlet ({self.outlet})")
        self.release_map = cover(scalar(rel), 0.0) * self.release_factor
        self.erodible_map = cover(self.readparameter("erodible", dem), 0.0)
        self.zone_map = None
        if self.zones:
            self.zone_map = self.readDeterministic(self.zones)
            grid.check_same(self.zone_map.grid, f"dem ({self.dem}) and zones ({self.zones})")
        self.obs_dod = None
        if self.observed_dod:
            self.obs_dod = scalar(self.readDeterministic(self.observed_dod))
            grid.check_same(
                self.obs_dod.grid, f"dem ({self.dem}) and observed_dod ({self.observed_dod})"
            )
        if self.zone_map is not None:
            dz = cover(self.zone_map == int(self.deposition_code), False)
            if maptotal(scalar(dz)) == 0:
                raise RunoutInputError(
                    f"zones ({self.zones}): no cell has the deposition code {self.deposition_code}"
                )
        elif self.obs_dod is not None:
            dz = cover(self.obs_dod, 0.0) >= self.h_reach
        else:
            dz = defined(dem) & (self.release_map <= 0)
        self.dep_zone = dz
        self.point_list = self.readparameter("points", dem)

    def solver_params(self, sample: int | None = None) -> dict:
        """Keyword arguments of :func:`simulate` for the current parameter values; in a batch,
        those of the batch's sample number ``sample`` (0-based position in the batch)."""
        v = self if sample is None else _SampleValues(self, sample)
        p = solver_params(v)
        p["phi_bed"] = (
            v.phi_bed if v.phi_bed >= 0 else min(max(v.delta + v.phi_bed_offset, 0.0), 89.0)
        )
        return p

    def _stop_rule(self, v):
        """The moving-volume stopping rule (module doc) as a :func:`simulate` callback, with
        the values ``v`` of one sample (the model, or a batch sample's values)."""
        frac, vmove = v.moving_fraction, v.moving_speed

        def stop_rule(solver, rec):
            if frac <= 0 or solver.stopped:
                return
            total = maptotal(solver.h)
            moving = maptotal(ifthen(solver.speed() > vmove, solver.h))  # nan: no moving cell
            if total <= 0 or not moving >= frac * total:
                solver.stopped = True

        return stop_rule

    # -- one sample -----------------------------------------------------------------------------
    def run_once(self):
        """One runout simulation with this sample's parameters; returns the RunoutResult."""
        return simulate(
            self.dem_map,
            self.release_map,
            self.erodible_map,
            params=self.solver_params(),
            outlet=self.outlet_map,
            callback=self._stop_rule(self),
        )

    def run_batch(self):
        """The simulations of every sample of the running batch in one pass
        (:func:`simulate_batch`); one RunoutResult per sample, each equal to its
        :meth:`run_once` bit for bit."""
        n = len(self.batchSamples())
        batch = BatchRunoutSolver(
            self.dem_map,
            self.release_map,
            self.erodible_map,
            self.outlet_map,
            [self.solver_params(i) for i in range(n)],
            schemes=runout.SCHEMES,
            batch_schemes=runout.BATCH_SCHEMES,
        )
        return batch.run([self._stop_rule(_SampleValues(self, i)) for i in range(n)])

    def initial(self):
        if self.batchSamples() is None:
            outs = self._outputs(self.run_once(), self)
            for name, (field, kw) in outs[0].items():
                self.collect(field, name, **kw)
            self.record(**outs[1])
            return
        per = [self._outputs(res, _SampleValues(self, i)) for i, res in enumerate(self.run_batch())]
        for name, (_, kw) in per[0][0].items():
            self.collect([p[0][name][0] for p in per], name, **kw)
        self.record(**{k: [p[1][k] for p in per] for k in per[0][1]})

    def _outputs(self, res, v) -> tuple[dict, dict]:
        """The collected Fields ``{name: (Field, collect keywords)}`` and the recorded numbers
        of one sample's RunoutResult ``res`` (``v``: that sample's parameter values)."""
        h_max, v_max, h_final = res.map("h_max"), res.map("v_max"), res.map("h_final")
        edges = [v.h_reach] + [hi for _, _, hi in DEPTH_CLASSES]
        fields = {
            "h_max": (h_max, {}),
            "v_max": (v_max, {}),
            "reach": (h_max >= v.h_reach, {}),
            "deposit": (h_final, {"bins": edges}),
            "dod": (res.map("dod"), {}),
        }
        ca = self.dem_map.grid.cellarea
        hf = cover(h_final, 0.0)
        rec = {
            "h_max": mapmaximum(h_max),
            "v_max": mapmaximum(v_max),
            "h_max_path": mapmaximum(ifthen(self.release_map <= 0, h_max)),
            "deposit_volume": maptotal(ifthenelse(self.dep_zone, hf, 0.0)) * ca,
            "volume_final": maptotal(hf) * ca,
            "t_end": res.t,
            "substeps": res.n_substeps,
            "mass_error": res.max_rel_mass_error,
        }
        if self.point_list:
            at = {
                key: values_at(f, self.point_list)
                for key, f in (("h_max", h_max), ("v_max", v_max), ("h_final", hf))
            }
            for i, (name, _, _) in enumerate(self.point_list):
                rec.update({f"{key}_{name}": float(x[i]) for key, x in at.items()})
        return fields, rec

    # -- after the samples ----------------------------------------------------------------------
    def postmcloop(self):
        out = self.out_dir
        tags = {
            "model": "RunoutMC",
            "case": self.case_name,
            "samples": self.nrSamples(),
            "h_reach_m": self.h_reach,
        }
        maps = {"p_reach": self.stats("reach").probability()}
        probs = self.stats("deposit").class_probabilities()
        for (name, _, _), f in zip(DEPTH_CLASSES, probs, strict=True):
            maps[f"p_depth_{name}"] = f
        for v in ("h_max", "v_max", "dod"):
            st = self.stats(v)
            maps[f"{v}_mean"], maps[f"{v}_sd"] = st.mean(), st.std(ddof=1)
        from maplang import report as write_map

        for name, f in maps.items():
            write_map(f, out / f"{name}.tif", tags={**tags, "quantity": name})
        rows = _read_samples(out / "samples.csv")
        ref, thesis_zones, synthetic = {}, None, None
        if self.reference:
            doc = self.reference_doc
            ref = doc.get("thesis", {}).get("table_4_3", doc)
            thesis_zones = doc.get("thesis", {}).get("zone_shares")
            synthetic = doc.get("note") if doc.get("synthetic") else None
        summary = summarise(rows, ref, self.observed_depth_D)
        summary["case"] = self.case_name
        summary["samples"] = self.nrSamples()
        summary["h_reach_m"] = self.h_reach
        summary["zones"] = zone_statistics(maps, self.dep_zone)
        summary["zone_any_gt_6"] = zone_statistics(
            {"p_gt_6_any": maps["p_depth_gt_6"]}, self.dep_zone, level=1e-12
        )[0]["share"]
        summary["thesis_zones"] = thesis_zones
        ba = Path(self.reference).with_name("backanalysis.md") if self.reference else None
        summary["notes"] = off_notes(
            summary,
            self.solver_params(),
            self.dem_map,
            maps,
            self.dep_zone,
            str(ba) if ba is not None and ba.exists() else "",
        )
        summary["mass_text"] = _mass_text(rows)
        if self.obs_dod is not None:
            summary["roc_p_reach"] = _roc_summary(maps["p_reach"], self.obs_dod, self.h_reach)
        _write_summary(out, summary, self.case_name)
        if self.figures:
            summary["figures"] = _figures(
                out,
                self.dem_map,
                maps,
                rows,
                self.case_name,
                self.point_list,
                release=self.release_map,
                zones=self.zone_map,
            )
            self._write_report(out, summary, synthetic)
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")

    def _write_report(self, out: Path, summary: dict, synthetic: str | None) -> None:
        """report.html (maplang.report) and the .qml styles beside the GeoTIFFs; the run's
        parameters and sampled distributions come from the framework's ``run.json``."""
        from maplang.framework.parameters import parameters_of
        from maplang.report import write_mc_report

        run = {}
        if (out / "run.json").exists():
            run = json.loads((out / "run.json").read_text())
        decl = parameters_of(type(self))
        uncertain = run.get("monte_carlo", {}).get("uncertain", {})
        params = {k: v for k, v in run.get("parameters", {}).items() if k not in uncertain}
        dists = {
            k: ", ".join(f"{a} {b:g}" if isinstance(b, float) else f"{b}" for a, b in spec.items())
            for k, spec in uncertain.items()
        }
        write_mc_report(
            out,
            summary,
            figures=summary.get("figures", {}),
            parameters=params,
            units={k: decl[k].unit or "" for k in params if k in decl},
            distributions=dists,
            thesis_zones=summary.get("thesis_zones"),
            notes=summary.get("notes"),
            synthetic=synthetic,
            config=run.get("config", ""),
        )


class _SampleValues:
    """One sample's parameter values inside a batch: the batch's per-sample arrays (the
    uncertain parameters) give their element ``i``, every other attribute is the model's."""

    def __init__(self, model, i: int):
        self._model, self._i = model, i

    def __getattr__(self, name):
        v = getattr(self._model, name)
        if isinstance(v, np.ndarray) and v.ndim == 1:  # a per-sample array of batchSamples()
            return v[self._i].item()
        return v


# ---------------------------------------------------------------------------------------------
# summaries (plain functions: tested on their own)
# ---------------------------------------------------------------------------------------------
def _read_samples(path) -> list[dict]:
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("status", "ok") == "ok"]


def summarise(rows: list[dict], reference: dict | None = None, observed_depth_D=-1.0) -> dict:
    """:func:`maplang.runout.summary.summarise` of the per-sample :data:`OUTPUTS` (normal fits,
    percentiles, the thesis's values beside them, P(h_max_D >= observed_depth_D))."""
    return mc_summary.summarise(rows, OUTPUTS, reference, observed_depth_D)


def zone_statistics(maps: dict, zone: Field, level: float = 0.8) -> list[dict]:
    """Share of the zone's area (cells where the boolean ``zone`` is true and the map is
    defined) whose probability is >= ``level``, for every probability map (thesis 4.7: "42 % of
    the deposition area had a probability of runout of 80 to 100 %")."""
    rows = []
    for name, f in maps.items():
        if not name.startswith("p_"):
            continue
        n = int(maptotal(scalar(zone & defined(f))))
        share = maptotal(scalar(zone & (f >= level))) / n if n else float("nan")
        rows.append({"map": name, "level": level, "zone_cells": n, "share": share})
    return rows


def off_notes(
    summary: dict,
    params: dict,
    dem: Field,
    maps: dict | None = None,
    zone: Field | None = None,
    backanalysis: str = "",
    tolerance: float = 0.25,
) -> list[str]:
    """Why rows of the Table-4.3 comparison stay off (|ours / thesis - 1| > ``tolerance``).

    Speeds get a computed bound: the steady Voellmy speed ``u = sqrt(xi h (sin t - tan d
    cos t))`` on the flow path (cells with P(reach) >= 0.5 outside the deposition zone ``zone``:
    their median slope t and median mean-maximum flow height h), with the sampled means of xi
    and delta, and the thickness the thesis's speed would need there. Heights get the measured
    ratio and the reason that applies to the sign of the misfit.
    """
    rows = {r["output"]: r for r in summary.get("table", [])}
    notes = []
    xi = summary.get("sampled_xi", {}).get("mean", params.get("xi"))
    delta = summary.get("sampled_delta", {}).get("mean", params.get("delta"))
    theta = h = None
    if maps and "p_reach" in maps and "h_max_mean" in maps:
        theta, h = mc_summary.flow_path_medians(dem, maps["p_reach"], maps["h_max_mean"], zone)
    where = f" ({backanalysis})" if backanalysis else ""
    for key, r in rows.items():
        tm = r.get("thesis_mean")
        if not tm or abs(r["mean"] / tm - 1.0) <= tolerance:
            continue
        text = (
            f"{r['description']}: ours {r['mean']:.3g} {r['unit']} vs the thesis's "
            f"{tm:.3g} ({r['mean'] / tm:.2f} x)."
        )
        if key.startswith("v_max") and theta is not None and h and xi and delta is not None:
            t_, d_ = math.radians(theta), math.radians(delta)
            drive = math.sin(t_) - math.tan(d_) * math.cos(t_)
            if drive > 0:
                text += (
                    f" On the flow path above the deposition zone (median slope "
                    f"{theta:.0f} deg, median of the mean max flow height {h:.2f} m) the "
                    f"steady Voellmy speed sqrt(xi h (sin t - tan d cos t)) with xi "
                    f"{xi:.0f} m/s2 and delta {delta:.1f} deg is "
                    f"{math.sqrt(xi * h * drive):.1f} m/s; {tm:.3g} m/s would need a "
                    f"{tm**2 / (xi * drive):.1f} m thick flow there."
                )
            else:
                text += (
                    f" The median slope of the flow path ({theta:.0f} deg) is below "
                    f"delta ({delta:.1f} deg): Voellmy flow there only decelerates."
                )
        elif key.startswith("h_") and r["mean"] < tm:
            text += (
                f" The deposit is about as thick as the flow that arrives: with delta "
                f"{delta:.0f} deg the flow stops within metres of the slope break and "
                f"spreads across the valley floor; the terrain back-analysis{where} found "
                f"no geometry that piles it thicker while still stopping by the rule. "
                f"Refining the grid does (backanalysis_resolution.md beside it): the "
                f"numerical diffusion of the scheme on the case's cells smears the surge in "
                f"the narrow channel and the deposit's front, and the flow arrives thinner "
                f"and slower than on a finer grid."
            )
        elif key.startswith("h_"):
            text += (
                " Ours is thicker: the synthetic channel is incised and narrow, so the "
                "flow passes it as a confined surge."
            )
        notes.append(text)
    return notes


def _roc_summary(p_reach: Field, obs_dod: Field, threshold: float) -> dict:
    from maplang.analysis.terrain import roc

    try:
        r = roc(p_reach, ifthen(defined(obs_dod), abs(obs_dod) >= threshold))
    except ValueError as exc:
        return {"error": str(exc)}
    return {
        "auc": r["auc"],
        "positives": r["positives"],
        "negatives": r["negatives"],
        "observed": f"|observed DoD| >= {threshold} m",
    }


def _fmt(x, nd=3):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{nd}g}"


def _mass_text(rows: list[dict]) -> str:
    """One sentence on the runs' mass balance (volumes and relative errors)."""
    vf, me = _column(rows, "volume_final"), _column(rows, "mass_error")
    dv = _column(rows, "deposit_volume")
    if not vf.size:
        return ""
    return (
        f"Flow volume when the runs end: mean {vf.mean():.0f} m3 (release + entrained - "
        f"outflow), of which {dv.mean():.0f} m3 lie in the deposition zone; largest "
        f"relative mass error of any run {me.max():.1e} "
        f"(median {statistics.median(me):.1e})."
    )


def _pct(x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{100 * x:.1f} %"


def _write_summary(out: Path, summary: dict, case: str) -> None:
    cols = [
        "output",
        "description",
        "unit",
        "n",
        "mean",
        "sd",
        "sd_ddof1",
        "min",
        "p05",
        "p50",
        "p95",
        "max",
        "thesis_mean",
        "thesis_sd",
    ]
    atomic_write_csv(
        out / "summary.csv", [{k: r.get(k) for k in cols} for r in summary["table"]], header=cols
    )
    from scipy import stats

    atomic_write_csv(
        out / "normal_fits.csv",
        [
            [
                r["output"],
                r["mean"],
                r["sd"],
                *(
                    stats.norm.cdf(r[q], r["mean"], r["sd"]) if r["sd"] > 0 else float("nan")
                    for q in ("p05", "p50", "p95")
                ),
            ]
            for r in summary["table"]
        ],
        header=["output", "mean", "sd", "cdf_at_p05", "cdf_at_p50", "cdf_at_p95"],
    )
    atomic_write_csv(
        out / "zone_stats.csv", summary["zones"], header=["map", "level", "zone_cells", "share"]
    )
    lines = [
        f"# Monte Carlo runout summary: {case} ({summary.get('samples')} samples)",
        "",
        "Shape of thesis Table 4.3 (normal fit: mean, sd). Thesis values beside ours where "
        "the thesis gives them.",
        "",
        "| output | unit | mean | sd | thesis mean | thesis sd | ours / thesis |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summary["table"]:
        ratio = r["mean"] / r["thesis_mean"] if r["thesis_mean"] else None
        lines.append(
            f"| {r['description']} | {r['unit']} | {_fmt(r['mean'])} | {_fmt(r['sd'])} "
            f"| {_fmt(r['thesis_mean'])} | {_fmt(r['thesis_sd'])} | {_fmt(ratio, 2)} |"
        )
    p = summary.get("p_h_max_D_ge_observed")
    if p:
        lines += [
            "",
            f"P(max height at D >= observed {p['observed_depth_m']:g} m): empirical "
            f"{p['empirical']:.3f}, normal fit {p['normal_fit']:.3f}"
            + (f" (thesis {p['thesis']})" if p.get("thesis") is not None else ""),
        ]
    tz = summary.get("thesis_zones") or {}
    lines += [
        "",
        f"Share of the deposition area with probability >= 0.8 (reach: max thickness "
        f">= {summary.get('h_reach_m')} m), thesis 4.7 beside it:",
        "",
        "| map | share | thesis | cells |",
        "|---|---|---|---|",
    ]
    for z in summary["zones"]:
        th = tz.get(z["map"])
        lines.append(f"| {z['map']} | {_pct(z['share'])} | {_pct(th)} | {z['zone_cells']} |")
    if summary.get("zone_any_gt_6") is not None:
        th = tz.get("p_depth_gt_6_any")
        lines.append(
            f"| any P(deposit > 6 m) > 0 | {_pct(summary['zone_any_gt_6'])} | "
            f"{'< ' + _pct(th) if th is not None else '-'} | |"
        )
    if summary.get("notes"):
        lines += ["", "Where rows stay off:", ""] + [f"* {n}" for n in summary["notes"]]
    roc_ = summary.get("roc_p_reach")
    if roc_ and "auc" in roc_:
        lines += ["", f"ROC of p_reach against {roc_['observed']}: AUC {roc_['auc']:.3f}"]
    atomic_write_text(out / "summary.md", "\n".join(lines) + "\n")


ZONE_NAMES = {1: "initiation zone", 2: "scour zone", 3: "deposition zone"}


def _figures(
    out: Path, dem: Field, maps: dict, rows: list[dict], case: str, points, release=None, zones=None
) -> dict:
    from maplang import plot

    xy = {name: (x, y) for name, x, y in (points or ())}
    decor = dict(release=release, zones=zones, zone_names=ZONE_NAMES, points=xy)

    ny, nx = dem.shape
    ratio = nx / ny
    width = 10.0 if ratio > 1.5 else 7.0
    size = (width, max(3.5, min(9.0, width / ratio + 1.8)))
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    made = {}
    titles = {
        "p_reach": "P(runout reaches)",
        "p_depth_0_2": "P(deposit 0-2 m)",
        "p_depth_2_4": "P(deposit 2-4 m)",
        "p_depth_4_6": "P(deposit 4-6 m)",
        "p_depth_gt_6": "P(deposit > 6 m)",
    }
    for name, title in titles.items():
        path = fig_dir / f"{name}.png"
        plot.map_figure(
            maps[name],
            dem,
            title=f"{case}: {title}",
            label="probability (-)",
            vmin=0.0,
            vmax=1.0,
            transparent=0.0,
            cmap="YlOrRd",
            figsize=size,
            path=path,
            **decor,
        )
        made[name] = str(path)
    for name, label in (
        ("h_max_mean", "mean of max thickness (m)"),
        ("v_max_mean", "mean of max speed (m/s)"),
    ):
        path = fig_dir / f"{name}.png"
        plot.map_figure(
            maps[name],
            dem,
            title=f"{case}: {label}",
            label=label,
            transparent=0.0,
            figsize=size,
            path=path,
            **decor,
        )
        made[name] = str(path)
    for col, desc, unit, _ in OUTPUTS:
        v = _column(rows, col)
        if v.size < 2:
            continue
        xl = f"{desc} ({unit})"
        for kind, func in (("hist", plot.histogram), ("cdf", plot.cdf)):
            path = fig_dir / f"{kind}_{col}.png"
            func(v, xlabel=xl, title=case, path=path)
            made[f"{kind}_{col}"] = str(path)
    for col, label in (
        ("mass_error", "largest relative mass error of the run (-)"),
        ("volume_final", "flow volume when the run ends (m3: release + entrained - outflow)"),
    ):
        v = _column(rows, col)
        if v.size >= 2:
            path = fig_dir / f"mass_{col}.png"
            plot.histogram(
                v,
                xlabel=label,
                title=f"{case}: mass balance",
                path=path,
                fit_normal=col != "mass_error",
            )
            made[f"mass_{col}"] = str(path)
    xi, de = _column(rows, "xi"), _column(rows, "delta")
    if xi.size and xi.size == de.size:
        path = fig_dir / "scatter_xi_delta.png"
        plot.scatter(
            xi,
            de,
            xlabel="turbulence coefficient xi (m/s2)",
            ylabel="basal friction angle delta (deg)",
            title=f"{case}: Latin-hypercube samples",
            path=path,
        )
        made["scatter_xi_delta"] = str(path)
    return made


MODEL = RunoutMC
