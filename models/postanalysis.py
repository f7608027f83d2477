"""Terrain post-analysis: DEM of difference, volumes, footprint scores, ROC and path profiles.

Run (Mt St Helens 2021, observed DoD against a runout simulation)::

    python -m maplang models/postanalysis.py --out out/msh2021_post \\
        --set pre=../shared/data/msh2021/pre_runout_DEM.asc \\
        --set dod=../shared/data/msh2021/DEM_of_Difference.asc \\
        --set simulated=out/msh2021_runout/dod.tif --set thickness=out/msh2021_runout/h_max.tif \\
        --set velocity=out/msh2021_runout/v_max.tif --set path=thalweg

Every input is optional; give what the case has (``pre`` + ``post`` or ``dod`` for the observed
change; ``simulated``, ``probability``, ``zones``, ``path``...). All rasters must share one grid.

Outputs in ``--out``: ``dod.tif`` (observed DoD, when computed from pre/post),
``observed_footprint.tif``, ``simulated_footprint.tif``, ``confusion.tif`` (0 TN, 1 TP, 2 FP,
3 FN), ``scores.json`` (volumes per zone, deposit/erosion statistics, footprint scores F1,
Omega, ...; ROC AUC; runout along the path; NaN written as null), ``profile.csv`` (with a
path: ``s,x,y`` and the maps sampled along it) and PNG figures (``fig_*.png``). The steps are
:mod:`maplang.analysis.terrain`'s operators and :mod:`maplang.analysis.postanalysis`.
"""

from maplang import (
    Field,
    Parameter,
    StaticModel,
    ValueScale,
    cover,
    defined,
    ifthen,
    maparea,
    readmap,
)
from maplang.analysis.postanalysis import (
    affected,
    change,
    dod_scores,
    figures,
    inside,
    json_safe,
    path_vertices,
    profile_rows,
)
from maplang.analysis.terrain import confusion, confusion_map, dod, profile, roc, runout
from maplang.atomic import atomic_write_csv, atomic_write_json
from maplang.errors import InputError
from maplang.framework import Path

RASTERS = (
    "pre",
    "post",
    "dod",
    "observed",
    "simulated",
    "probability",
    "zones",
    "thickness",
    "velocity",
    "ldd",
)


class PostAnalysis(StaticModel):
    """DEM of difference, eroded/deposited volumes, footprint and ROC scores, path profiles."""

    pre = Path("", help="surface before the event (DEM raster), m")
    post = Path("", help="surface after the event (DEM raster), m; DoD = post - pre")
    dod = Path("", help="observed DEM of difference raster (instead of post), m")
    observed = Path("", help="observed extent: DoD/thickness or boolean raster (default dod)")
    simulated = Path("", help="simulated DoD or thickness raster (or boolean footprint)")
    probability = Path("", help="probability map in [0, 1] scored by ROC against observed")
    zones = Path("", help="nominal zones raster for volumes per zone")
    thickness = Path("", help="flow thickness raster (e.g. h_max) sampled along the path")
    velocity = Path("", help="flow speed raster (e.g. v_max) sampled along the path")
    path = Parameter("", help="'' | vector file with one line | 'x y, x y, ...' | 'thalweg'")
    ldd = Path("", help="ldd raster for path='thalweg' (default: lddcreate(pre))")
    start = Parameter("", help="'x y' start of the thalweg (default: top of observed footprint)")
    lod = Parameter(0.0, unit="m", range=(0.0, None), help="level of detection of the DoD")
    footprint_threshold = Parameter(
        0.1, unit="m", range=(0.0, None), help="|change| above which a cell is affected"
    )
    runout_threshold = Parameter(
        0.1, unit="m", range=(0.0, None), help="thickness above which the path is reached"
    )
    width = Parameter(0.0, unit="m", range=(0.0, None), help="cross-section width along path")
    spacing = Parameter(0.0, unit="m", range=(0.0, None), help="path sample step (0: cell size)")
    figures = Parameter(True, help="write PNG figures")
    title = Parameter("", help="case name used in figure titles")

    def _read_inputs(self) -> dict:
        """Every given raster, checked to share one grid (the error names both files)."""
        scales = {"zones": "nominal", "ldd": "ldd"}
        maps, first = {}, None
        for name in RASTERS:
            if not getattr(self, name):
                continue
            f = readmap(getattr(self, name), scale=scales.get(name))
            if first is None:
                first = (f.grid, f"{name} ({getattr(self, name)})")
            else:
                first[0].check_same(f.grid, f"{first[1]} and {name} ({getattr(self, name)})")
            maps[name] = f
        if first is None:
            raise InputError("no input raster given (pre/post, dod, observed, simulated, ...)")
        return maps

    def initial(self):
        if self.dod and self.post:
            raise InputError("give either post (with pre) or dod, not both")
        if self.post and not self.pre:
            raise InputError("post needs pre: the DoD is post - pre")
        m = self._read_inputs()
        get = m.get
        grid = next(iter(m.values())).grid
        pre, sim, zones, prob = get("pre"), get("simulated"), get("zones"), get("probability")
        scores = {
            "title": self.title,
            "inputs": {k: getattr(self, k) for k in m},
            "grid": str(grid),
            "settings": {
                k: getattr(self, k)
                for k in ("lod", "footprint_threshold", "runout_threshold", "width")
            },
        }
        domain = defined(pre) if pre is not None else Field.full(1, grid, ValueScale.BOOLEAN)

        # observed DoD and volumes
        d_obs = get("dod")
        if get("post") is not None:
            d_obs = dod(get("post"), pre, self.lod)
            self.report(d_obs, "dod")
        elif d_obs is not None and self.lod > 0:
            d_obs = dod(d_obs, Field.full(0.0, d_obs), self.lod)
        if d_obs is not None:
            scores["observed_dod"] = dod_scores(d_obs, zones)
        if sim is not None and sim.scale is ValueScale.SCALAR:
            scores["simulated_dod"] = dod_scores(sim, zones)

        # footprints, confusion, ROC
        obs_src = get("observed", d_obs)
        fp_obs = fp_sim = None
        if obs_src is not None:
            fp_obs = affected(obs_src, self.footprint_threshold, domain, "observed")
            self.report(fp_obs, "observed_footprint")
            scores["observed_area"] = maparea(ifthen(fp_obs, fp_obs))
        if sim is not None:
            fp_sim = affected(sim, self.footprint_threshold, domain, "simulated")
            self.report(fp_sim, "simulated_footprint")
        if fp_obs is not None and fp_sim is not None:
            scores["footprint"] = confusion(fp_sim, fp_obs)
            self.report(confusion_map(fp_sim, fp_obs), "confusion")
        if prob is not None:
            if fp_obs is None:
                raise InputError("probability given but no observed footprint (observed/dod/post)")
            try:
                r = roc(prob, fp_obs)
            except ValueError as exc:
                raise InputError(f"probability ({self.probability}): {exc}") from None
            scores["roc"] = {
                "auc": r["auc"],
                "positives": r["positives"],
                "negatives": r["negatives"],
                "points": len(r["fpr"]),
            }

        # profile along the path
        prof = None
        if self.path:
            xy, source = path_vertices(self.path, grid, get("ldd"), self.start, pre, fp_obs)
            fields = {}
            if pre is not None:
                fields["elevation"] = pre
            if d_obs is not None:
                fields["observed_change"] = change(d_obs, domain)  # erosion and deposit count
            if sim is not None and sim.scale is ValueScale.SCALAR:
                fields["simulated_change"] = change(sim, domain)
            for name in ("thickness", "velocity"):
                if get(name) is not None:
                    fields[name] = inside(cover(get(name), 0.0), domain)  # MV: no flow
            if not fields:
                raise InputError("path given but no scalar map to sample along it")
            prof = profile(fields, xy, spacing=self.spacing or None, width=self.width)
            ps = {"source": source, "vertices": len(xy), "length": float(prof.s[-1])}
            elev = "elevation" if pre is not None else None
            vel = "velocity" if "velocity" in fields else None
            for key, name in (
                ("observed", "observed_change"),
                ("simulated", "simulated_change"),
                ("thickness", "thickness"),
            ):
                if name in fields:
                    ps[key] = runout(
                        prof,
                        name,
                        self.runout_threshold,
                        elevation=elev,
                        velocity=vel if key != "observed" else None,
                    )
            scores["path"] = ps
            header, rows = profile_rows(prof)
            atomic_write_csv(self.out_dir / "profile.csv", rows, header)

        if self.figures:
            figs = figures(
                self.out_dir, pre, d_obs, sim, fp_obs, fp_sim, prob, prof, scores, self.title
            )
            scores["figures"] = sorted(p.name for p in figs.values())
        self.scores = scores
        atomic_write_json(self.out_dir / "scores.json", json_safe(scores))


MODEL = PostAnalysis
