"""Granular column collapse post-analysis of LIGGGHTS/LAMMPS dumps (thesis chapter 3).

Run::

    python -m maplang models/column_collapse.py --set dumps='RUN/dump_*.txt' --set L_i=0.03 \\
        --out DIR

Reads every dump the pattern matches (first snapshot = release at t = 0), tells column grains
from bed grains by type, and writes to DIR:

* ``summary.json`` -- aspect_ratio, L_i, H_i, L_f, H_f, runout_norm = (L_f - L_i)/L_i with the
  Lube et al. (2005) values, cn_initial/cn_min/cn_final, ke_peak, t_rest,
  bed_grains_entrained (and mass), energies normalised by E_0, ...
* ``series.csv`` -- t, T, ke_trans, ke_rot, pe, e_diss, cn_mean, v_mean_norm, front_x,
  cn_mobile, bed_entrained (one row per snapshot);
* ``profile.csv`` and GeoTIFFs (local metric frame, x along flow, y across) of the final
  deposit: ``deposit_thickness`` (plan map, equivalent thickness of all mobile grains),
  ``deposit_thickness_column`` (column grains only), ``deposit_surface`` (top height), and the
  along-flow profiles ``profile_thickness``, ``profile_thickness_column``, ``profile_surface``.

The measures and their thresholds are documented in :mod:`maplang.analysis.granular`.
"""

from maplang import List, NumberOr, Parameter, StaticModel
from maplang.analysis import analyse_collapse, read_dumps, write_collapse_outputs


class ColumnCollapse(StaticModel):
    """Granular column collapse: runout, height, energies and coordination from DEM dumps."""

    dumps = Parameter(
        "data/column_collapse/a0.88_rigid/dump_*.txt",
        help="LIGGGHTS/LAMMPS text dumps: a glob pattern or one file (first = release)",
    )
    L_i = Parameter(
        0.0,
        unit="m",
        range=(0.0, None),
        help="initial column width; 0 = measure from the first dump",
    )
    column_types = List[int]((1,), min_items=1, help="particle types of the column grains")
    bed_types = List[int]((2,), min_items=1, help="particle types of the erodible-bed grains")
    dt = Parameter(1e-5, unit="s", range=(1e-12, None), help="DEM time step (dump timestep -> t)")
    z_floor = NumberOr(
        "auto", unit="m", help="bed level under the column; auto = estimate from the first dump"
    )
    x_wall = Parameter(0.0, unit="m", help="x of the back wall (runout origin)")
    density = Parameter(
        2650.0,
        unit="kg/m3",
        range=(1.0, None),
        help="grain density (used when the dump has no mass column)",
    )
    solid_fraction = Parameter(
        0.57, range=(0.05, 1.0), help="solid fraction of the deposit (1 - porosity) for thickness"
    )
    front_threshold = Parameter(
        0.25,
        unit="d",
        range=(0.0, None),
        help="equivalent thickness (grain diameters) of a deposit cell",
    )
    cell = Parameter(
        0.0, unit="m", range=(0.0, None), help="raster cell size; 0 = the mean grain diameter"
    )
    rest_fraction = Parameter(
        1e-3, range=(0.0, 1.0), help="at rest when kinetic energy stays below this x its peak"
    )
    contact_column = Parameter("c_cn", help="dump column with the contact count per grain")

    def initial(self):
        """Read the dumps, measure the collapse, write the outputs and print the key numbers.

        A pattern that matches no file, a malformed dump or a dump without column grains
        stops the run with exit status 2 and a message naming the file.
        """
        # analyse_collapse estimates the floor where z_floor is NaN
        z_floor = float("nan") if self.z_floor == "auto" else self.z_floor
        snaps = read_dumps(self.dumps)
        result = analyse_collapse(
            snaps,
            L_i=self.L_i,
            column_types=self.column_types,
            bed_types=self.bed_types,
            dt=self.dt,
            z_floor=z_floor,
            x_wall=self.x_wall,
            density=self.density,
            solid_fraction=self.solid_fraction,
            front_threshold=self.front_threshold,
            cell=self.cell,
            rest_fraction=self.rest_fraction,
            contact_column=self.contact_column,
        )
        write_collapse_outputs(result, self.out_dir, report=self.report)
        s = result.summary
        print(
            f"a = {s['aspect_ratio']:.3f}: L_f = {s['L_f']:.4g} m, H_f = {s['H_f']:.4g} m, "
            f"(L_f-L_i)/L_i = {s['runout_norm']:.3f} (Lube 2005: "
            f"{s['runout_norm_lube_linear']:.3f} linear / {s['runout_norm_lube_power']:.3f} "
            f"power), cn {s['cn_initial']:.2f} -> {s['cn_min']:.2f} -> {s['cn_final']:.2f}"
        )


MODEL = ColumnCollapse
