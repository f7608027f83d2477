"""Generate LIGGGHTS input decks for the granular column collapse of thesis chapter 3.

Setup (thesis Table 3.2), scaled so that one run takes minutes on one core:

* grains: spheres of mean diameter ``d`` = 3 mm (the thesis's size), density 2650 kg/m3,
  Hertz-Mindlin contacts (``pair_style gran model hertz tangential history``), E = 5e7 Pa,
  Poisson 0.4, friction 0.6, no rolling friction, dt = 1e-5 s. The thesis gives no
  restitution coefficient; we use e = 0.5 (documented choice). A narrow three-size
  distribution (0.9 d, d, 1.1 d by volume 25/50/25 %) keeps the packing from crystallising in
  the narrow periodic slab; the mean diameter stays 3 mm.
* column: width ``L_i`` = ``li_grains`` diameters (default 10 d = 30 mm; the thesis used a
  much wider column), height ``H_i = a L_i`` for the aspect ratios 0.88, 2.64, 5.2, 8.86.
* quasi-2-D: the y direction is periodic with width ``w_grains`` diameters (default 5 d =
  15 mm); x is bounded by a back wall at x = 0 and an end wall far beyond the expected runout,
  z by a floor plane.
* bed: a fixed square monolayer of grains (type 3, spacing d, centres at z = d/2) lies on the
  floor along the whole domain = a rough rigid bed. A frictionless smooth rigid bed (the
  thesis's "smooth" rigid bed) gives the grains nothing to dissipate their horizontal momentum
  against except each other: the front keeps gliding on the plane, the deposit thins to a
  monolayer and ends at the end wall, so no runout can be measured (see ``--smooth``; the
  a = 0.88 smooth run's kinetic energy still grew at T = 4, when the front reached the end
  wall at 4.1 L_i, and the 452 grains never met the rest criterion by T = 10, leaving a
  ~3-grain-thick sheet over the whole floor). The erodible runs add a mobile layer (type 2)
  of ``bed_grains`` diameters (default 3 d = 9 mm; thesis 10 mm) over the fixed layer from
  the gate to the end wall.
* procedure: random insertion (``fix insert/pack``, volume fraction 0.35, in pieces of at
  most 12 d / 24 d / 48 d for column / erodible layer / base, because insert/pack checks
  each trial against every grain near its region: one tall region is O(N^2) and stalled the
  a = 5.2 column for > 10 min; ``split_insertion=False`` gives the single-region decks of the
  first a = 0.88 and 2.64 runs) in a region taller than the column,
  settling under gravity behind a gate at x = L_i, deleting the grains above H_i, a short
  re-settle, then the gate is removed (``unfix``) at t = 0 and the timestep counter is reset.
  Dumps every ``dT`` (normalised time T = t / sqrt(H_i/g)) until the kinetic energy of the
  mobile grains falls below ``rest_fraction`` x (m g H_i) after T = 2, or T = ``t_max``.

Dump columns: ``id type x y z vx vy vz omegax omegay omegaz radius c_cn`` (c_cn = number of
grain-grain contacts from ``compute contact/atom``). Types: 1 column, 2 erodible bed, 3 fixed.

Usage: ``python scripts/liggghts_decks.py OUTDIR`` writes the eight decks (rigid/erodible x
four aspect ratios) as OUTDIR/<case>/in.collapse; ``--case a0.88_rigid`` for one.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

ASPECT_RATIOS = (0.88, 2.64, 5.2, 8.86)
BEDS = ("rigid", "erodible")
G = 9.81


def _primes(n: int, start: int = 15485863) -> list[int]:
    """n distinct primes >= start (LIGGGHTS wants distinct prime seeds > 10000)."""
    out, k = [], start
    while len(out) < n:
        if k > 1 and all(k % q for q in range(2, int(k**0.5) + 1)):
            out.append(k)
        k += 1
    return out


P = _primes(13)


DUMP_COLUMNS = "id type x y z vx vy vz omegax omegay omegaz radius c_cn"


def _template(fid: str, seed: int, atom_type: int, density: float, radius: float) -> str:
    return (
        f"fix {fid} all particletemplate/sphere {seed} atom_type {atom_type} "
        f"density constant {density} radius constant {radius}"
    )


def _insert(fid: str, seed: int, dist: str, fraction: str, region: str) -> str:
    # general keywords (maxattempt ...) must precede the pack keywords
    return (
        f"fix {fid} all insert/pack seed {seed} distributiontemplate {dist} "
        "vel constant 0 0 0 insert_every once maxattempt 2000 overlapcheck yes all_in yes "
        f"volumefraction_region {fraction} region {region}"
    )


def _block(rid: str, *bounds: float) -> str:
    return f"region {rid} block " + " ".join(f"{b}" for b in bounds) + " units box"


def _split_insert(
    prefix: str, dist: str, fraction: str, bounds, axis: int, max_len: float, seeds
) -> tuple[str, list[str]]:
    """Insertion into ``bounds`` split along ``axis`` into pieces of at most ``max_len``.

    fix insert/pack checks each trial position against every grain near its region, so one
    tall region costs O(N^2); pieces keep each check local. Returns (deck lines, fix ids).
    """
    lo, hi = bounds[2 * axis], bounds[2 * axis + 1]
    n = max(1, math.ceil((hi - lo) / max_len - 1e-9))
    lines, ids = [], []
    for k in range(n):
        b = list(bounds)
        b[2 * axis] = lo + (hi - lo) * k / n
        b[2 * axis + 1] = lo + (hi - lo) * (k + 1) / n
        lines.append(_block(f"{prefix}reg{k}", *b))
        lines.append(_insert(f"{prefix}{k}", next(seeds), dist, fraction, f"{prefix}reg{k}"))
        ids.append(f"{prefix}{k}")
    return "\n".join(lines), ids


def lube_runout(a: float) -> float:
    """Lube et al. (2005) 2-D law for (L_f - L_i)/L_i: 1.2 a (a < 1.8), 1.9 a^(2/3) (a > 2.8).

    Between 1.8 and 2.8 (their transition) the larger of the two is returned; it is used here
    only to size the domain.
    """
    return (
        1.2 * a
        if a < 1.8
        else (1.9 * a ** (2.0 / 3.0) if a > 2.8 else max(1.2 * a, 1.9 * a ** (2 / 3)))
    )


@dataclass
class CollapseCase:
    aspect_ratio: float
    bed: str = "rigid"  # "rigid" (fixed rough layer) or "erodible" (fixed layer + mobile layer)
    d: float = 0.003  # mean grain diameter, m
    li_grains: int = 10  # column width L_i in grain diameters
    w_grains: int = 5  # periodic slab width in grain diameters
    bed_grains: float = 3.0  # erodible layer thickness in grain diameters
    density: float = 2650.0
    youngs: float = 5e7
    poisson: float = 0.4
    friction: float = 0.6
    restitution: float = 0.5
    dt: float = 1e-5
    dT: float = 0.1  # dump interval in normalised time
    t_max: float = 10.0  # longest run in normalised time
    rest_fraction: float = 1e-5  # KE/(M g H_i) below which the deposit is at rest (after T=2)
    smooth: bool = False  # frictionless smooth floor instead of the fixed rough layer
    split_insertion: bool = True  # insert in pieces <= 12 d (False: one region per body)

    def __post_init__(self):
        if self.bed not in BEDS:
            raise ValueError(f"bed must be one of {BEDS}, got {self.bed!r}")
        if not self.aspect_ratio > 0:
            raise ValueError(f"aspect_ratio must be > 0, got {self.aspect_ratio}")
        if self.smooth and self.bed != "rigid":
            raise ValueError("smooth=True is only meaningful for the rigid bed")

    @property
    def name(self) -> str:
        return f"a{self.aspect_ratio:g}_{'smooth' if self.smooth else self.bed}"

    @property
    def L_i(self) -> float:
        return self.li_grains * self.d

    @property
    def H_i(self) -> float:
        return self.aspect_ratio * self.L_i

    @property
    def z_floor(self) -> float:
        """Height of the surface the column stands on (nominal): top of the fixed layer."""
        return 0.0 if self.smooth else self.d

    @property
    def length(self) -> float:
        """Domain length: twice the Lube runout beyond the column, plus 10 d."""
        return self.L_i * (1.0 + 2.0 * lube_runout(self.aspect_ratio)) + 10 * self.d

    @property
    def width(self) -> float:
        return self.w_grains * self.d

    @property
    def steps_per_dump(self) -> int:
        return max(1, round(self.dT * math.sqrt(self.H_i / G) / self.dt))

    @property
    def max_chunks(self) -> int:
        return math.ceil(self.t_max / self.dT)

    def deck(self) -> str:
        d, r = self.d, self.d / 2
        lx = round(self.length / d) * d  # whole number of lattice spacings
        w = self.width
        zf = self.z_floor
        # insertion region: tall enough that a 0.35 insertion fraction settles to >= H_i
        h_ins = self.H_i * 0.66 / 0.35 + 2 * d
        lz = zf + h_ins + 4 * d
        t_fall = math.sqrt(2 * h_ins / G)
        settle_steps = round((t_fall + 0.15) / self.dt)
        resettle_steps = round(0.05 / self.dt)
        ntypes = 3
        # insertion commands (one region per body, or pieces of <= 12 d / 24 d / 48 d)
        col_b = (0.1 * d, self.L_i - 0.1 * d, 0, w, zf + 0.05 * d, zf + h_ins)
        h_bed_ins = self.bed_grains * d * 0.66 / 0.35 + d
        bed_b = (self.L_i + 0.1 * d, lx - 0.1 * d, 0, w, zf + 0.05 * d, zf + h_bed_ins)
        base_b = (0, lx, 0, w, 0, 1.6 * d)
        if self.split_insertion:
            seeds = iter(
                _primes(
                    3
                    + math.ceil(h_ins / (12 * d))
                    + math.ceil(lx / (24 * d))
                    + math.ceil(lx / (48 * d)),
                    start=P[-1] + 1,
                )
            )
            col_ins, col_ids = _split_insert("ins", "pdd1", "0.35", col_b, 2, 12 * d, seeds)
            bed_ins, bed_ids = _split_insert("insbed", "pdd2", "0.35", bed_b, 0, 24 * d, seeds)
            base_ins, base_ids = _split_insert("insbase", "pddb", "0.30", base_b, 0, 48 * d, seeds)
        else:
            col_ins = (
                _block("colreg", *col_b) + "\n" + _insert("ins", P[12], "pdd1", "0.35", "colreg")
            )
            bed_ins = (
                _block("bedreg", *bed_b) + "\n" + _insert("insbed", P[4], "pdd2", "0.35", "bedreg")
            )
            base_ins = f"region basereg block 0 {lx} 0 {w} 0 {1.6 * d} units box\n" + _insert(
                "insbase", P[7], "pddb", "0.30", "basereg"
            )
            col_ids, bed_ids, base_ids = ["ins"], ["insbed"], ["insbase"]
        unfix_col = "\n".join(f"unfix {i}" for i in col_ids)
        unfix_bed = "\n".join(f"unfix {i}" for i in bed_ids) if self.bed == "erodible" else ""
        unfix_base = "\n".join(f"unfix {i}" for i in base_ids)
        e, mu = self.restitution, self.friction
        # friction matrix; the floor plane uses type 3's properties: in the smooth case (no
        # type-3 grains exist) every pair with type 3 is frictionless
        mus = [[0.0 if self.smooth and 3 in (i, j) else mu for j in (1, 2, 3)] for i in (1, 2, 3)]
        coef_e = " ".join([f"{e}"] * ntypes * ntypes)
        coef_mu = " ".join(f"{m}" for row in mus for m in row)
        floor_mu = mus[0][2]
        cut_z = zf + self.H_i - r  # grains whose centre lies above this are removed
        t2_steps = round(2.0 * math.sqrt(self.H_i / G) / self.dt)  # T = 2
        bed_lines = ""
        if self.bed == "erodible":
            bed_lines = f"""
# erodible layer (type 2): inserted over the fixed layer from the gate to the end wall
{_template("pts4", P[0], 2, self.density, 0.45 * d)}
{_template("pts5", P[1], 2, self.density, 0.50 * d)}
{_template("pts6", P[2], 2, self.density, 0.55 * d)}
fix pdd2 all particledistribution/discrete {P[3]} 3 pts4 0.25 pts5 0.5 pts6 0.25
{bed_ins}
"""
        bed_cut = ""
        if self.bed == "erodible":
            bed_cut = (
                f"region bedcut block {self.L_i} {lx} 0 {w} {zf + self.bed_grains * d - r} "
                f"{lz} units box\n"
                "group bedcut region bedcut\ngroup bedtop type 2\n"
                "group bedcut intersect bedcut bedtop\ndelete_atoms group bedcut\n"
            )
        floor_lines = ""
        if not self.smooth:
            floor_lines = f"""
# rough rigid bed: a disordered monolayer of grains (type 3, diameter d) dropped on the floor
# plane, settled without rotation (fix nve, so omega stays 0), then frozen (fix freeze)
{_template("ptsb", P[5], 3, self.density, r)}
fix pddb all particledistribution/discrete {P[6]} 1 ptsb 1.0
{base_ins}
fix integr0 all nve
run {round(0.06 / self.dt)}
{unfix_base}
unfix integr0
group base type 3
velocity base set 0 0 0
fix frz base freeze
neigh_modify exclude type 3 3
"""
        return f"""# LIGGGHTS granular column collapse: case {self.name}
# generated by scripts/liggghts_decks.py; a = {self.aspect_ratio}, bed = {self.bed},
# d = {d} m, L_i = {self.L_i:.6g} m ({self.li_grains} d), H_i = {self.H_i:.6g} m,
# periodic width = {w:.6g} m ({self.w_grains} d), domain length = {lx:.6g} m
# dt = {self.dt} s, dump every {self.steps_per_dump} steps (dT = {self.dT})
atom_style granular
atom_modify map array
boundary f p f
newton off
communicate single vel yes
units si

region domain block 0 {lx} 0 {w} 0 {lz} units box
create_box {ntypes} domain
neighbor {0.4 * d} bin
neigh_modify delay 0

fix m1 all property/global youngsModulus peratomtype {" ".join([f"{self.youngs}"] * ntypes)}
fix m2 all property/global poissonsRatio peratomtype {" ".join([f"{self.poisson}"] * ntypes)}
fix m3 all property/global coefficientRestitution peratomtypepair {ntypes} {coef_e}
fix m4 all property/global coefficientFriction peratomtypepair {ntypes} {coef_mu}

pair_style gran model hertz tangential history
pair_coeff * *
timestep {self.dt}
fix gravi all gravity 9.81 vector 0.0 0.0 -1.0
# walls: floor plane (material type 3, friction {floor_mu}; below the fixed layer when
# rough), back wall, end wall, gate (material type 1)
fix wfloor all wall/gran model hertz tangential history primitive type 3 zplane 0.0
fix wback all wall/gran model hertz tangential history primitive type 1 xplane 0.0
fix wend all wall/gran model hertz tangential history primitive type 1 xplane {lx}
fix gate all wall/gran model hertz tangential history primitive type 1 xplane {self.L_i}

{floor_lines}
# column grains (type 1): three sizes 0.9/1.0/1.1 d, 25/50/25 % by volume
{_template("pts1", P[8], 1, self.density, 0.45 * d)}
{_template("pts2", P[9], 1, self.density, 0.50 * d)}
{_template("pts3", P[10], 1, self.density, 0.55 * d)}
fix pdd1 all particledistribution/discrete {P[11]} 3 pts1 0.25 pts2 0.5 pts3 0.25
{col_ins}
{bed_lines}
fix integr all nve/sphere
compute cn all contact/atom
compute rke all erotate/sphere
thermo_style custom step atoms ke c_rke
thermo 5000
thermo_modify lost ignore norm no
compute_modify thermo_temp dynamic yes

# settle behind the gate
run {settle_steps}
# cut the column to H_i (and the erodible layer to its thickness), then settle again
region cut block 0 {self.L_i} 0 {w} {cut_z} {lz} units box
delete_atoms region cut
{bed_cut}run {resettle_steps}

# t = 0: open the gate
unfix gate
{unfix_col}
{unfix_bed}
reset_timestep 0
group mobile type 1 2
variable mtot equal mass(mobile)
variable ekin equal (ke(mobile)+c_rke)
variable ethr equal {self.rest_fraction}*v_mtot*9.81*{self.H_i}
dump d1 mobile custom {self.steps_per_dump} dump_*.txt {DUMP_COLUMNS}
dump_modify d1 pad 8 sort id
thermo {self.steps_per_dump}
# a full setup after unfix/reset_timestep/dump (the chunks below skip it with pre no)
run 0 post no

variable chunk loop {self.max_chunks}
label loop
run {self.steps_per_dump} pre no post no
if "$(step) > {t2_steps} && ${{ekin}} < ${{ethr}}" then "jump SELF done"
next chunk
jump SELF loop
label done
print "COLLAPSE_DONE step $(step) ekin ${{ekin}} threshold ${{ethr}}"
"""


def all_cases(**kw) -> list[CollapseCase]:
    return [CollapseCase(a, bed, **kw) for bed in BEDS for a in ASPECT_RATIOS]


def write_deck(case: CollapseCase, outdir: Path) -> Path:
    path = Path(outdir) / case.name / "in.collapse"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(case.deck())
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--case", help="one case name, e.g. a0.88_rigid (default: all eight)")
    ap.add_argument("--li-grains", type=int, default=10)
    ap.add_argument("--w-grains", type=int, default=5)
    ap.add_argument("--smooth", action="store_true", help="frictionless smooth rigid floor")
    args = ap.parse_args(argv)
    kw = dict(li_grains=args.li_grains, w_grains=args.w_grains)
    cases = all_cases(**kw)
    if args.smooth:
        cases = [CollapseCase(a, "rigid", smooth=True, **kw) for a in ASPECT_RATIOS]
    if args.case:
        cases = [c for c in cases if c.name == args.case]
        if not cases:
            ap.error(f"no case named {args.case!r}")
    for c in cases:
        print(write_deck(c, args.outdir))


if __name__ == "__main__":
    main()
