"""Post-analysis of discrete-element granular column collapses (thesis chapter 3).

Works on :class:`~maplang.analysis.dump.Snapshot` objects (LIGGGHTS/LAMMPS dumps) of a column
of grains released at x = ``x_wall`` (the back wall) onto a horizontal bed at z = ``z_floor``,
flowing towards +x; y may be periodic (quasi-2-D slab). Quantities and the rules used:

* mass m = (4/3) pi R^3 rho (or the dump's ``mass`` column); moment of inertia I = (2/5) m R^2.
* translational kinetic energy ``E_t = 1/2 sum m |v|^2``; rotational
  ``E_r = 1/2 sum I |omega|^2``.
* potential energy  E_p = sum m g (z - z_floor)  (the thesis's E_p = sum m g H_i).
* dissipated energy  E_d = E_0 - E_p - E_t - E_r, with E_0 the total at the first snapshot
  (thesis: E_diss = E_0 - E_p - E_k). Energies are summed over the mobile grains (column and
  erodible-bed types); fixed grains are ignored. Normalised energies in the summary
  (``ke_peak_norm``, ``e_diss_final_norm``, ``pe_final_norm``) divide by E_0,col, the
  column's initial energy, so that rigid and erodible runs compare: with an erodible bed,
  E_0 also holds the bed's potential energy, which ``pe_final_norm`` subtracts
  (``(E_p - E_p,bed(0)) / E_0,col``).
* bulk coordination number  C = (1/N_p) sum C_i over the column grains, C_i from the dump's
  contact-count column (LIGGGHTS ``compute contact/atom``: other grains closer than the sum of
  radii; wall contacts are not counted), or :func:`contact_counts` from positions.
* rasterisation: each grain's solid volume goes to the cell holding its centre; the
  *equivalent deposit thickness* of a cell is  h = V_solid / (A_cell * phi)  with phi the
  solid fraction of the deposit (default 0.57 = 1 - porosity 0.43, thesis Table 3.2); the
  *surface height* is max(z + R) - z_floor of the grains in the cell (0 where empty).
* runout front L_f: along-flow profile (cells of width ``cell`` spanning the whole slab
  width) of the column grains' equivalent thickness; starting at the first occupied cell
  behind, the deposit is continuous while each cell holds at least ``front_threshold``
  grain diameters of equivalent thickness; L_f is the largest x + R of the column grains in
  that continuous run, minus x_wall. Grains beyond the first gap (jumpers, rolling grains)
  are ignored (Zenit 2005: the edge is where the flowing grains are still in contact).
* final height H_f: the largest surface height over the continuous deposit, final snapshot.
* normalised time T = t / sqrt(H_i / g), normalised mean speed V / sqrt(g H_i) with V the
  mean ``|v|`` of the column grains.
* entrained bed grains: bed grains displaced by more than one mean diameter from their
  first-snapshot position (minimum image across periodic directions).
* rest: t_rest is the first time after the kinetic-energy peak from which the total kinetic
  energy stays below ``rest_fraction`` x its peak.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from affine import Affine
from numba import njit
from pyproj import CRS
from scipy.spatial import cKDTree

from ..atomic import atomic_write_text
from ..errors import InputError
from ..field import Field
from ..grid import Grid
from .dump import MissingColumnError, Snapshot

__all__ = [
    "G",
    "LOCAL_FRAME",
    "grain_mass",
    "kinetic_energy_translational",
    "kinetic_energy_rotational",
    "potential_energy",
    "coordination_number",
    "contact_counts",
    "min_image_displacement",
    "entrained_mask",
    "deposit_grid",
    "profile_grid",
    "rasterize_grains",
    "runout_front",
    "estimate_floor",
    "lube2005_runout",
    "lube2005_height",
    "balmforth_kerswell_exponents",
    "CollapseResult",
    "analyse_collapse",
    "write_collapse_outputs",
]

G = 9.81

#: Local metric frame of a laboratory/DEM box: x east (along flow), y north (across), metres.
LOCAL_FRAME = CRS.from_wkt(
    'ENGCRS["column collapse laboratory frame",EDATUM["DEM box origin"],CS[Cartesian,2],'
    'AXIS["x (along flow)",east,ORDER[1],LENGTHUNIT["metre",1]],'
    'AXIS["y (across flow)",north,ORDER[2],LENGTHUNIT["metre",1]]]'
)


# -- per-grain quantities --------------------------------------------------------------------
def grain_mass(radius, density: float) -> np.ndarray:
    """Mass of spheres (kg): (4/3) pi R^3 rho. radius in m, density in kg/m3.

    Parameters
    ----------
    radius : array_like
        Radii, m.
    density : float
        kg/m3.

    Returns
    -------
    numpy.ndarray
        Masses, kg.

    Examples
    --------
    >>> import numpy as np
    >>> grain_mass(np.array([0.001]), 2650.0)
    array([1.1100294e-05])
    """
    if not density > 0:
        raise InputError(f"density must be > 0 kg/m3, got {density}")
    r = np.asarray(radius, dtype=np.float64)
    return (4.0 / 3.0) * math.pi * r**3 * density


def kinetic_energy_translational(mass, velocity) -> float:
    """``1/2 sum m |v|^2`` (J). mass (N,), velocity (N, 3) in m/s.

    Parameters
    ----------
    mass : array_like
        (N,) kg.
    velocity : array_like
        (N, 3) m/s.

    Returns
    -------
    float
        J.

    Examples
    --------
    >>> import numpy as np
    >>> kinetic_energy_translational([2.0, 1.0], np.array([[1.0, 0, 0], [0, 2.0, 0]]))
    3.0
    """
    v = np.asarray(velocity, dtype=np.float64)
    return float(0.5 * np.sum(np.asarray(mass) * np.einsum("ij,ij->i", v, v)))


def kinetic_energy_rotational(mass, radius, omega) -> float:
    """``1/2 sum I |omega|^2`` with I = (2/5) m R^2 for solid spheres (J). omega in rad/s.

    Parameters
    ----------
    mass, radius : array_like
        (N,) kg and m.
    omega : array_like
        (N, 3) angular velocities, rad/s.

    Returns
    -------
    float
        J.

    Examples
    --------
    >>> kinetic_energy_rotational([2.0], [0.5], [[0.0, 0.0, 2.0]])  # 1/2 (2/5 2 0.25) 4
    0.4
    """
    w = np.asarray(omega, dtype=np.float64)
    inertia = 0.4 * np.asarray(mass) * np.asarray(radius) ** 2
    return float(0.5 * np.sum(inertia * np.einsum("ij,ij->i", w, w)))


def potential_energy(mass, z, z_ref: float = 0.0, g: float = G) -> float:
    """sum m g (z - z_ref) (J); z the grain-centre heights (m).

    Parameters
    ----------
    mass, z : array_like
        (N,) kg and m.
    z_ref : float
        Reference height, m.
    g : float
        m/s2.

    Returns
    -------
    float
        J.

    Examples
    --------
    >>> potential_energy([1.0, 2.0], [1.0, 0.5], g=10.0)
    20.0
    """
    return float(np.sum(np.asarray(mass) * g * (np.asarray(z) - z_ref)))


def coordination_number(contacts) -> float:
    """Bulk coordination number: mean number of contacts per grain (NaN for no grains).

    Parameters
    ----------
    contacts : array_like
        Contacts per grain.

    Returns
    -------
    float

    Examples
    --------
    >>> coordination_number([2, 4, 3])
    3.0
    """
    c = np.asarray(contacts, dtype=np.float64)
    return float(c.mean()) if c.size else math.nan


def contact_counts(
    positions, radius, box_lo, box_hi, periodic=(False, False, False), skin: float = 0.0
) -> np.ndarray:
    """Number of grains touching each grain: ``|x_i - x_j| <= R_i + R_j + skin``.

    Periodic directions use the minimum image (LIGGGHTS ``compute contact/atom``, which counts
    pairs closer than the sum of radii, plus an optional skin). Returns int64 counts.

    Parameters
    ----------
    positions : array_like
        (N, 3) grain centres, m.
    radius : array_like
        (N,) m.
    box_lo, box_hi : array_like
        Box bounds (3,), m.
    periodic : (bool, bool, bool)
    skin : float
        m.

    Returns
    -------
    numpy.ndarray
        (N,) int64.

    Examples
    --------
    >>> import numpy as np
    >>> pos = np.array([[0.0, 0, 0], [0.02, 0, 0], [0.1, 0, 0]])  # two touching, one apart
    >>> contact_counts(pos, np.full(3, 0.01), [0, 0, 0], [1, 1, 1])
    array([1, 1, 0])
    """
    pos = np.asarray(positions, dtype=np.float64)
    rad = np.asarray(radius, dtype=np.float64)
    n = len(pos)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    lo, hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    length = hi - lo
    per = np.asarray(periodic, dtype=bool)
    cut = 2.0 * rad.max() + skin
    shifted = pos - lo
    boxsize = np.empty(3)
    for k in range(3):
        if per[k]:
            shifted[:, k] = np.mod(shifted[:, k], length[k])
            shifted[shifted[:, k] >= length[k], k] = 0.0  # mod can round up to L
            boxsize[k] = length[k]
        else:
            # a torus longer than span + cutoff never joins the two ends
            shifted[:, k] -= shifted[:, k].min()
            boxsize[k] = 2.0 * shifted[:, k].max() + 2.0 * cut + 1.0
    tree = cKDTree(shifted, boxsize=boxsize)
    pairs = tree.query_pairs(cut, output_type="ndarray")
    counts = np.zeros(n, dtype=np.int64)
    if len(pairs) == 0:
        return counts
    i, j = pairs[:, 0], pairs[:, 1]
    dvec = min_image_displacement(shifted[i], shifted[j], length, per)
    dist = np.sqrt(np.einsum("ij,ij->i", dvec, dvec))
    touch = dist <= rad[i] + rad[j] + skin
    counts += np.bincount(i[touch], minlength=n)
    counts += np.bincount(j[touch], minlength=n)
    return counts


def min_image_displacement(p0, p1, box_length, periodic) -> np.ndarray:
    """p1 - p0 with the minimum-image convention in the periodic directions.

    Parameters
    ----------
    p0, p1 : array_like
        (N, 3) positions of the same grains at two times.
    box_length : array_like
        (3,) box edge lengths.
    periodic : (bool, bool, bool)
        Periodic directions.

    Returns
    -------
    numpy.ndarray
        (N, 3) displacements; each periodic component in [-L/2, L/2].

    Examples
    --------
    >>> import numpy as np
    >>> p0 = np.array([[0.0, 0.0, 0.0], [0.5, 0.95, 0.0]])
    >>> p1 = np.array([[0.0, 0.0, 0.3], [0.5, 0.05, 0.0]])  # grain 2 crossed the y boundary
    >>> min_image_displacement(p0, p1, [1, 1, 1], (False, True, False)).round(12)
    array([[0. , 0. , 0.3],
           [0. , 0.1, 0. ]])
    """
    d = np.asarray(p1, float) - np.asarray(p0, float)
    per = np.asarray(periodic, dtype=bool)
    length = np.asarray(box_length, float)
    if per.any():
        d[:, per] -= length[per] * np.round(d[:, per] / length[per])
    return d


def entrained_mask(p0, p1, diameter: float, box_length, periodic) -> np.ndarray:
    """True for grains that moved more than ``diameter`` between positions p0 and p1.

    Parameters
    ----------
    p0, p1 : array_like
        (N, 3) positions at two times.
    diameter : float
        Displacement threshold (a mean grain diameter), box units.
    box_length : array_like
        (3,) box edge lengths.
    periodic : (bool, bool, bool)
        Periodic directions (minimum image).

    Returns
    -------
    numpy.ndarray of bool
        (N,).

    Examples
    --------
    >>> import numpy as np
    >>> p0 = np.array([[0.0, 0.0, 0.0], [0.5, 0.95, 0.0]])
    >>> p1 = np.array([[0.0, 0.0, 0.3], [0.5, 0.05, 0.0]])
    >>> entrained_mask(p0, p1, 0.2, [1, 1, 1], (False, True, False))
    array([ True, False])
    """
    d = min_image_displacement(p0, p1, box_length, periodic)
    return np.sqrt(np.einsum("ij,ij->i", d, d)) > diameter


# -- rasterisation ---------------------------------------------------------------------------
def deposit_grid(x0: float, x1: float, y0: float, y1: float, cell: float, crs=LOCAL_FRAME) -> Grid:
    """Plan-view grid: columns along x from x0, rows across y (row 0 at y1), square ``cell``.

    The grid covers [x0, x0 + ncols*cell) x (y1 - nrows*cell, y1] with ncols = ceil((x1-x0)/cell)
    and nrows = max(1, round((y1-y0)/cell)).

    Parameters
    ----------
    x0, x1, y0, y1 : float
        Extent, m.
    cell : float
        Cell size, m.
    crs : optional
        CRS of the local frame.

    Returns
    -------
    Grid

    Raises
    ------
    InputError
        ``cell`` not positive, or an empty extent.

    Examples
    --------
    >>> deposit_grid(0.0, 0.05, 0.0, 0.02, 0.01).shape
    (2, 5)
    """
    if not cell > 0:
        raise InputError(f"cell size must be > 0 m, got {cell}")
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"empty extent x [{x0}, {x1}], y [{y0}, {y1}]")
    ncols = max(1, math.ceil((x1 - x0) / cell - 1e-9))
    nrows = max(1, round((y1 - y0) / cell))
    return Grid.from_origin(x0, y1, cell, (nrows, ncols), crs=crs)


def profile_grid(x0: float, x1: float, y0: float, y1: float, cell: float, crs=LOCAL_FRAME) -> Grid:
    """Along-flow profile grid: one row spanning the whole width y0..y1, columns of ``cell``.

    Parameters
    ----------
    x0, x1, y0, y1 : float
        Extent, m.
    cell : float
        Column width along the flow, m.
    crs : optional
        CRS of the local frame.

    Returns
    -------
    Grid
        Shape (1, ceil((x1 - x0)/cell)); cells ``cell`` x (y1 - y0).

    Raises
    ------
    InputError
        ``cell`` not positive, or an empty extent.

    Examples
    --------
    >>> g = profile_grid(0.0, 0.05, 0.0, 0.02, 0.01)
    >>> g.shape, g.cellsize_x, g.cellsize_y
    ((1, 5), 0.01, 0.02)
    """
    if not cell > 0:
        raise InputError(f"cell size must be > 0 m, got {cell}")
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"empty extent x [{x0}, {x1}], y [{y0}, {y1}]")
    ncols = max(1, math.ceil((x1 - x0) / cell - 1e-9))
    return Grid((1, ncols), Affine(cell, 0.0, x0, 0.0, -(y1 - y0), y1), crs)


@njit(cache=True)
def _rasterize_grains_kernel(x, y, vol, top, x0, y_north, cx, cy, vol_out, top_out, cnt_out):
    nrows, ncols = vol_out.shape
    for k in range(x.size):
        c = int(np.floor((x[k] - x0) / cx))
        r = int(np.floor((y_north - y[k]) / cy))
        if r < 0 or r >= nrows or c < 0 or c >= ncols:
            continue
        vol_out[r, c] += vol[k]
        cnt_out[r, c] += 1
        if top[k] > top_out[r, c]:
            top_out[r, c] = top[k]


def rasterize_grains(
    positions,
    radius,
    grid: Grid,
    z_floor: float = 0.0,
    solid_fraction: float = 0.57,
    periodic_y: tuple | None = None,
):
    """Equivalent thickness, surface height and grain count per cell of ``grid``.

    thickness = sum of grain volumes in the cell / (cell area * solid_fraction)   [m]
    surface   = max(z + R) - z_floor over the grains in the cell, 0 where empty  [m]
    count     = number of grain centres in the cell (nominal Field)
    A grain belongs to the cell holding its centre. ``periodic_y=(y_lo, y_hi)`` wraps y into
    the periodic box first. Returns three Fields on ``grid``.

    Parameters
    ----------
    positions : array_like
        (N, 3) grain centres, m.
    radius : array_like
        (N,) m.
    grid : Grid
    z_floor : float
        Bed level, m.
    solid_fraction : float
        Of the deposit (1 - porosity).
    periodic_y : (float, float), optional
        Periodic extent across the flow.

    Returns
    -------
    (Field, Field, Field)
        thickness, surface, count.

    Examples
    --------
    Two grains (R = 1 cm) stacked in the first 1 cm x 2 cm cell, one in the third:

    >>> import numpy as np
    >>> pos = np.array([[0.005, 0.01, 0.011], [0.005, 0.01, 0.031], [0.025, 0.01, 0.011]])
    >>> g = profile_grid(0.0, 0.05, 0.0, 0.02, 0.01)
    >>> th, surf, n = rasterize_grains(pos, np.full(3, 0.01), g, z_floor=0.001,
    ...                                solid_fraction=0.5)
    >>> th.values.round(4), surf.values, n.values  # th = 2 (4/3 pi R^3) / (2e-4 m2 * 0.5)
    (array([[0.0838, 0.    , 0.0419, 0.    , 0.    ]]), array([[0.04, 0.  , 0.02, 0.  , 0.  ]]), \
array([[2, 0, 1, 0, 0]], dtype=int32))
    """
    if not 0 < solid_fraction <= 1:
        raise InputError(f"solid_fraction must be in (0, 1], got {solid_fraction}")
    pos = np.asarray(positions, dtype=np.float64)
    rad = np.asarray(radius, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3 or len(rad) != len(pos):
        raise InputError(f"positions must be (N, 3) and radius (N,), got {pos.shape}, {rad.shape}")
    y = pos[:, 1].copy()
    if periodic_y is not None:
        ylo, yhi = periodic_y
        y = ylo + np.mod(y - ylo, yhi - ylo)
    t = grid.transform
    cx, cy = abs(t.a), abs(t.e)
    vol = (4.0 / 3.0) * math.pi * rad**3
    top = pos[:, 2] + rad - z_floor
    vol_out = np.zeros(grid.shape)
    top_out = np.zeros(grid.shape)
    cnt_out = np.zeros(grid.shape, dtype=np.int32)
    _rasterize_grains_kernel(
        pos[:, 0].copy(), y, vol, top, t.c, t.f, cx, cy, vol_out, top_out, cnt_out
    )
    thickness = vol_out / (cx * cy * solid_fraction)
    return (
        Field.from_numpy(thickness, like=grid),
        Field.from_numpy(top_out, like=grid),
        Field.from_numpy(cnt_out, like=grid, scale="nominal"),
    )


def runout_front(
    x, radius, thickness_profile, grid: Grid, threshold: float, x_wall: float = 0.0
) -> float:
    """Front of the continuous deposit (m from ``x_wall``); see the module doc.

    x, radius: the grains that built ``thickness_profile`` (a 1-row Field on ``grid``);
    threshold: minimum equivalent thickness (m) of a deposit cell. Returns NaN when no cell
    reaches the threshold.

    Parameters
    ----------
    x, radius : array_like
        Grain positions along the flow and radii, m.
    thickness_profile : Field
        1-row equivalent thickness on ``grid``.
    grid : Grid
    threshold : float
        m.
    x_wall : float
        m.

    Returns
    -------
    float
        m from ``x_wall``, or NaN.

    Examples
    --------
    The grains of :func:`rasterize_grains`' example: the empty second cell ends the
    continuous deposit, so the front is the first cell's largest x + R:

    >>> import numpy as np
    >>> pos = np.array([[0.005, 0.01, 0.011], [0.005, 0.01, 0.031], [0.025, 0.01, 0.011]])
    >>> g = profile_grid(0.0, 0.05, 0.0, 0.02, 0.01)
    >>> th = rasterize_grains(pos, np.full(3, 0.01), g)[0]
    >>> runout_front(pos[:, 0], np.full(3, 0.01), th, g, threshold=0.001)
    0.015
    """
    h = np.asarray(
        thickness_profile.values if isinstance(thickness_profile, Field) else thickness_profile,
        dtype=np.float64,
    ).reshape(-1)
    occ = h >= threshold
    if not occ.any():
        return math.nan
    first = int(np.argmax(occ))
    gaps = np.flatnonzero(~occ[first:])
    end = first + (int(gaps[0]) if gaps.size else occ.size - first)  # first empty cell
    t = grid.transform
    x_end = t.c + end * abs(t.a)
    x_start = t.c + first * abs(t.a)
    xs = np.asarray(x)
    inside = (xs >= x_start) & (xs < x_end)
    return float(np.max(xs[inside] + np.asarray(radius)[inside]) - x_wall)


def estimate_floor(z, radius, diameter: float) -> float:
    """Bed level under a column: median of (z - R) over the grains within one diameter of the
    lowest grain bottom.

    Parameters
    ----------
    z, radius : array_like
        (N,) heights of the grain centres and radii, m.
    diameter : float
        Mean grain diameter, m.

    Returns
    -------
    float
        m.

    Examples
    --------
    >>> import numpy as np
    >>> round(estimate_floor(np.array([0.013, 0.0131, 0.05]), np.full(3, 0.01), 0.02), 6)
    0.00305
    """
    bottom = np.asarray(z) - np.asarray(radius)
    low = bottom[bottom <= bottom.min() + diameter]
    return float(np.median(low))


# -- published laws ----------------------------------------------------------------------------
def lube2005_runout(a) -> dict:
    """Lube et al. (2005, Phys. Rev. E 72, 041301), 2-D (channel) collapses:
    (L_f - L_i)/L_i = 1.2 a for a < 1.8 and 1.9 a^(2/3) for a > 2.8 (a transition between).

    Returns both branches and the one that applies (NaN inside the transition 1.8..2.8).

    Parameters
    ----------
    a : float
        Aspect ratio H_i / L_i.

    Returns
    -------
    dict
        ``linear``, ``power``, ``applies``.

    Examples
    --------
    >>> lube2005_runout(1.0)
    {'linear': 1.2, 'power': 1.9, 'applies': 1.2}
    """
    a = float(a)
    lin, pw = 1.2 * a, 1.9 * a ** (2.0 / 3.0)
    applies = lin if a < 1.8 else (pw if a > 2.8 else math.nan)
    return {"linear": lin, "power": pw, "applies": applies}


def lube2005_height(a) -> dict:
    """Lube et al. (2005) 2-D final height: H_f/L_i = a for a < 1.15, a^(2/5) above.

    Parameters
    ----------
    a : float
        Aspect ratio H_i / L_i.

    Returns
    -------
    dict
        ``linear``, ``power``, ``applies``.

    Examples
    --------
    >>> lube2005_height(0.5)["applies"]
    0.5
    """
    a = float(a)
    return {"linear": a, "power": a**0.4, "applies": a if a < 1.15 else a**0.4}


def balmforth_kerswell_exponents() -> dict:
    """Balmforth & Kerswell (2005, J. Fluid Mech. 538, 399) scalings (material-dependent
    prefactors): (L_f - L_i)/L_i ~ a^0.9 (wide channels) or a^0.65 (narrow slots);
    H_i/H_f ~ a^0.6 (wide) or a^0.5 (narrow).

    Returns
    -------
    dict
        ``runout_wide``, ``runout_narrow``, ``height_wide``, ``height_narrow`` exponents.

    Examples
    --------
    >>> balmforth_kerswell_exponents()["runout_wide"]
    0.9
    """
    return {"runout_wide": 0.9, "runout_narrow": 0.65, "height_wide": 0.6, "height_narrow": 0.5}


# -- the whole analysis ------------------------------------------------------------------------
@dataclass
class CollapseResult:
    """What :func:`analyse_collapse` measured: summary scalars, time series, final fields.

    Parameters
    ----------
    summary : dict
        Scalars (the module doc's measures; ``runout_norm``, ``H_f``, ``cn_final``, ...).
    series : dict of str to numpy.ndarray
        One value per snapshot (``t``, ``T``, ``ke_trans``, ...).
    plan : dict of str to Field
        Plan-view maps of the final deposit.
    profile : dict of str to Field
        Along-flow profiles of the final deposit.

    Examples
    --------
    See :func:`analyse_collapse`.
    """

    summary: dict
    series: dict[str, np.ndarray]
    plan: dict[str, Field] = field(default_factory=dict)
    profile: dict[str, Field] = field(default_factory=dict)


def _types_mask(types, wanted: Sequence[int]) -> np.ndarray:
    return np.isin(types, np.asarray(list(wanted), dtype=np.int64))


def analyse_collapse(
    snaps: Sequence[Snapshot],
    L_i: float = 0.0,
    column_types: Sequence[int] = (1,),
    bed_types: Sequence[int] = (2,),
    dt: float = 1e-5,
    z_floor: float = math.nan,
    x_wall: float = 0.0,
    density: float = 2650.0,
    solid_fraction: float = 0.57,
    front_threshold: float = 0.25,
    cell: float = 0.0,
    rest_fraction: float = 1e-3,
    contact_column: str = "c_cn",
    g: float = G,
    crs=LOCAL_FRAME,
) -> CollapseResult:
    """Analyse the snapshots of one collapse run (first snapshot = release, t = 0).

    L_i: initial column width (m); 0 = measure it as max(x + R) - x_wall of the column grains
    in the first snapshot. z_floor: bed level (m); NaN = :func:`estimate_floor` on the column
    grains of the first snapshot. front_threshold: in grain diameters of equivalent thickness.
    cell: raster cell (m); 0 = the mean grain diameter; it is adjusted so that a whole number
    of square cells spans the box width (y). contact_column: the per-grain contact
    count; when absent, contacts are computed from positions (:func:`contact_counts`).

    Parameters
    ----------
    snaps : sequence of Snapshot
        The run's snapshots, first = release.
    L_i : float
        m (0: measured).
    column_types, bed_types : sequence of int
        Particle types.
    dt : float
        DEM time step, s.
    z_floor : float
        m (NaN: estimated).
    x_wall : float
        m.
    density : float
        kg/m3 (without a mass column).
    solid_fraction, front_threshold, cell, rest_fraction : float
        See above.
    contact_column : str
        Dump column with the contacts per grain.
    g : float
        Gravity, m/s2.
    crs : pyproj.CRS
        CRS of the output rasters (a local metric frame, x along flow).

    Returns
    -------
    CollapseResult

    Raises
    ------
    InputError
        Fewer than two snapshots, ``dt`` not positive, no grains of ``column_types``, or a
        column without width or height (naming the file).

    Examples
    --------
    The project's rigid-bed run (aspect ratio ~0.9), then its outputs:

    >>> import pathlib, tempfile
    >>> import maplang
    >>> from maplang.analysis import read_dumps
    >>> run = pathlib.Path(maplang.__file__).parents[1] / "data/column_collapse/a0.88_rigid"
    >>> res = analyse_collapse(read_dumps(str(run / "dump_*.txt")), L_i=0.03, z_floor=0.003)
    >>> s = res.summary
    >>> 0.5 < s["aspect_ratio"] < 1.5, s["L_f"] > s["L_i"], s["runout_norm"] > 0
    (True, True, True)
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> sorted(p.name for p in write_collapse_outputs(res, out))[:3]
    ['deposit_surface.tif', 'deposit_thickness.tif', 'deposit_thickness_column.tif']
    """
    if len(snaps) < 2:
        where = ", ".join(sorted({str(s.path) for s in snaps})) or "no file"
        raise InputError(
            f"need at least two snapshots (release and later), got {len(snaps)} from {where}"
        )
    if not dt > 0:
        raise InputError(f"dt must be > 0 s, got {dt}")
    first = snaps[0]
    first.require("type")
    col0 = _types_mask(first["type"], column_types)
    if not col0.any():
        raise InputError(
            f"{first.path}: no grains of column_types {tuple(column_types)}; types present: "
            f"{sorted(set(first['type'].tolist()))}"
        )
    pos0 = first.positions()
    rad0 = first.radius()
    d = float(2.0 * rad0[col0].mean())
    cell = d if cell == 0.0 else float(cell)
    width = float(first.box_hi[1] - first.box_lo[1])
    if width > 0:  # square cells that tile the slab width exactly (no grain falls outside)
        cell = width / max(1, round(width / cell))
    if z_floor != z_floor:  # NaN -> estimate
        z_floor = estimate_floor(pos0[col0, 2], rad0[col0], d)
    H_i = float(np.max(pos0[col0, 2] + rad0[col0]) - z_floor)
    if L_i == 0.0:
        L_i = float(np.max(pos0[col0, 0] + rad0[col0]) - x_wall)
    if not (L_i > 0 and H_i > 0):
        raise InputError(
            f"{first.path}: column width L_i={L_i} m and height H_i={H_i} m must be > 0"
        )
    a = H_i / L_i
    t_scale = math.sqrt(H_i / g)
    v_scale = math.sqrt(g * H_i)

    lo, hi = first.box_lo, first.box_hi
    per = first.periodic
    plan_grid = deposit_grid(x_wall, hi[0], lo[1], hi[1], cell, crs)
    prof_grid = profile_grid(x_wall, hi[0], lo[1], hi[1], cell, crs)
    ywrap = (lo[1], hi[1]) if per[1] else None

    ids0 = first["id"] if first.has("id") else None
    bed0 = _types_mask(first["type"], bed_types)
    bed_ids0 = ids0[bed0] if ids0 is not None else None
    bed_pos0 = pos0[bed0]

    names = [
        "t",
        "T",
        "ke_trans",
        "ke_rot",
        "pe",
        "e_diss",
        "cn_mean",
        "cn_mobile",
        "v_mean_norm",
        "front_x",
        "bed_entrained",
    ]
    rows = {k: [] for k in names}
    e0 = None
    step0 = first.timestep
    for s in snaps:
        s.require("type")
        types = s["type"]
        colm = _types_mask(types, column_types)
        mob = colm | _types_mask(types, bed_types)
        pos, rad = s.positions(), s.radius()
        mass = s["mass"] if s.has("mass") else grain_mass(rad, density)
        vel = s.velocities()
        try:
            omg = s.angular_velocities()
        except MissingColumnError:
            omg = np.zeros_like(vel)
        ke_t = kinetic_energy_translational(mass[mob], vel[mob])
        ke_r = kinetic_energy_rotational(mass[mob], rad[mob], omg[mob])
        pe = potential_energy(mass[mob], pos[mob, 2], z_floor, g)
        if e0 is None:
            e0 = pe + ke_t + ke_r
            e0_col = (
                potential_energy(mass[colm], pos[colm, 2], z_floor, g)
                + kinetic_energy_translational(mass[colm], vel[colm])
                + kinetic_energy_rotational(mass[colm], rad[colm], omg[colm])
            )
            pe_bed0 = pe - potential_energy(mass[colm], pos[colm, 2], z_floor, g)
        if s.has(contact_column):
            cn = np.asarray(s[contact_column], dtype=np.float64)
        else:
            cn = contact_counts(pos, rad, s.box_lo, s.box_hi, s.periodic).astype(np.float64)
        thick_c, _, _ = rasterize_grains(
            pos[colm], rad[colm], prof_grid, z_floor, solid_fraction, ywrap
        )
        front = runout_front(
            pos[colm, 0], rad[colm], thick_c, prof_grid, front_threshold * d, x_wall
        )
        speed = np.sqrt(np.einsum("ij,ij->i", vel[colm], vel[colm]))
        n_ent = 0
        if bed0.any():
            if ids0 is not None and s.has("id"):
                bmask = _types_mask(types, bed_types)
                ids, bpos = s["id"][bmask], pos[bmask]
                common, i0, i1 = np.intersect1d(
                    bed_ids0, ids, assume_unique=True, return_indices=True
                )
                n_ent = int(
                    entrained_mask(bed_pos0[i0], bpos[i1], d, s.box_length, s.periodic).sum()
                )
            elif s.natoms == first.natoms:
                bpos = pos[_types_mask(types, bed_types)]
                n_ent = int(entrained_mask(bed_pos0, bpos, d, s.box_length, s.periodic).sum())
        t = (s.timestep - step0) * dt
        rows["t"].append(t)
        rows["T"].append(t / t_scale)
        rows["ke_trans"].append(ke_t)
        rows["ke_rot"].append(ke_r)
        rows["pe"].append(pe)
        rows["e_diss"].append(e0 - pe - ke_t - ke_r)
        rows["cn_mean"].append(coordination_number(cn[colm]))
        rows["cn_mobile"].append(coordination_number(cn[mob]))
        rows["v_mean_norm"].append(float(speed.mean()) / v_scale)
        rows["front_x"].append(front)
        rows["bed_entrained"].append(n_ent)
    series = {k: np.asarray(v, dtype=np.float64) for k, v in rows.items()}

    # final deposit
    last = snaps[-1]
    types = last["type"]
    colm = _types_mask(types, column_types)
    bedm = _types_mask(types, bed_types)
    mob = colm | bedm
    pos, rad = last.positions(), last.radius()
    mass = last["mass"] if last.has("mass") else grain_mass(rad, density)
    plan_all = rasterize_grains(pos[mob], rad[mob], plan_grid, z_floor, solid_fraction, ywrap)
    plan_col = rasterize_grains(pos[colm], rad[colm], plan_grid, z_floor, solid_fraction, ywrap)
    prof_all = rasterize_grains(pos[mob], rad[mob], prof_grid, z_floor, solid_fraction, ywrap)
    prof_col = rasterize_grains(pos[colm], rad[colm], prof_grid, z_floor, solid_fraction, ywrap)
    L_f = runout_front(pos[colm, 0], rad[colm], prof_col[0], prof_grid, front_threshold * d, x_wall)
    ncells = min(prof_grid.ncols, max(1, math.ceil((L_f + 1e-12) / cell))) if L_f == L_f else 0
    surf = prof_all[1].values.reshape(-1)
    H_f = float(surf[:ncells].max()) if ncells else math.nan

    # entrainment at the end (mass too)
    ent_n, ent_m = 0, 0.0
    if bed0.any() and ids0 is not None and last.has("id"):
        ids, bpos = last["id"][bedm], pos[bedm]
        common, i0, i1 = np.intersect1d(bed_ids0, ids, assume_unique=True, return_indices=True)
        ent = entrained_mask(bed_pos0[i0], bpos[i1], d, last.box_length, last.periodic)
        ent_n = int(ent.sum())
        ent_m = float(mass[bedm][i1][ent].sum())

    ke = series["ke_trans"] + series["ke_rot"]
    ipk = int(np.argmax(ke))
    ke_peak = float(ke[ipk])
    below = ke <= rest_fraction * ke_peak
    # first index after the peak from which the series stays below the threshold
    rest_idx = None
    if below[-1]:
        above_after = np.flatnonzero(~below[ipk:])
        rest_idx = ipk + (int(above_after[-1]) + 1 if above_after.size else 0)
    t_rest = float(series["t"][rest_idx]) if rest_idx is not None else math.nan
    lube = lube2005_runout(a)
    lube_h = lube2005_height(a)
    runout_norm = (L_f - L_i) / L_i
    summary = {
        "aspect_ratio": a,
        "L_i": L_i,
        "H_i": H_i,
        "z_floor": z_floor,
        "d_mean": d,
        "n_column": int(col0.sum()),
        "n_bed": int(bed0.sum()),
        "L_f": L_f,
        "H_f": H_f,
        "runout_norm": runout_norm,
        "H_f_norm": H_f / L_i,
        "runout_norm_lube_linear": lube["linear"],
        "runout_norm_lube_power": lube["power"],
        "runout_norm_lube": lube["applies"],
        "H_f_norm_lube": lube_h["applies"],
        "cn_initial": float(series["cn_mean"][0]),
        "cn_min": float(np.nanmin(series["cn_mean"])),
        "T_cn_min": float(series["T"][int(np.nanargmin(series["cn_mean"]))]),
        "cn_final": float(series["cn_mean"][-1]),
        "ke_peak": ke_peak,
        "T_ke_peak": float(series["T"][ipk]),
        "ke_peak_norm": ke_peak / e0_col if e0_col else math.nan,
        "v_mean_norm_peak": float(np.max(series["v_mean_norm"])),
        "E_0": e0,
        "E_0_column": e0_col,
        "pe_bed_initial": pe_bed0,
        "pe_final_norm": float((series["pe"][-1] - pe_bed0) / e0_col) if e0_col else math.nan,
        "e_diss_final_norm": float(series["e_diss"][-1] / e0_col) if e0_col else math.nan,
        "t_rest": t_rest,
        "T_rest": t_rest / t_scale if t_rest == t_rest else math.nan,
        "at_rest": bool(rest_idx is not None),
        "t_end": float(series["t"][-1]),
        "T_end": float(series["T"][-1]),
        "bed_grains_entrained": ent_n,
        "bed_mass_entrained": ent_m,
        "front_threshold_d": front_threshold,
        "solid_fraction": solid_fraction,
        "cell": cell,
        "n_snapshots": len(snaps),
    }
    plan = {
        "deposit_thickness": plan_all[0],
        "deposit_thickness_column": plan_col[0],
        "deposit_surface": plan_all[1],
    }
    profile = {
        "profile_thickness": prof_all[0],
        "profile_thickness_column": prof_col[0],
        "profile_surface": prof_all[1],
    }
    return CollapseResult(summary=summary, series=series, plan=plan, profile=profile)


SERIES_COLUMNS = (
    "t",
    "T",
    "ke_trans",
    "ke_rot",
    "pe",
    "e_diss",
    "cn_mean",
    "v_mean_norm",
    "front_x",
    "cn_mobile",
    "bed_entrained",
)


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_collapse_outputs(result: CollapseResult, out_dir, report=None) -> list[Path]:
    """Write summary.json, series.csv and profile.csv into ``out_dir``; the Fields go through
    ``report(field, name)`` (default: :func:`maplang.report` to out_dir/name.tif).

    JSON has null for NaN. Files go through the atomic writer (:mod:`maplang.atomic`).

    Parameters
    ----------
    result : CollapseResult
        From :func:`analyse_collapse`.
    out_dir : str or Path
        Output folder.
    report : callable, optional
        ``report(field, name)``.

    Returns
    -------
    list of Path
        The files written.

    Examples
    --------
    See :func:`analyse_collapse`.
    """
    from ..io import report as io_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def _atomic(path: Path, text: str):
        written.append(atomic_write_text(path, text))

    summ = {k: _jsonable(v) for k, v in result.summary.items()}
    _atomic(out / "summary.json", json.dumps(summ, indent=2) + "\n")
    import io as _io

    buf = _io.StringIO()
    w = csv.writer(buf)
    w.writerow(SERIES_COLUMNS)
    n = len(result.series["t"])
    for i in range(n):
        w.writerow([f"{result.series[c][i]:.9g}" for c in SERIES_COLUMNS])
    _atomic(out / "series.csv", buf.getvalue())
    if result.profile:
        g = next(iter(result.profile.values())).grid
        xs = g.xcoords()
        buf = _io.StringIO()
        w = csv.writer(buf)
        keys = list(result.profile)
        w.writerow(["x", *keys])
        vals = [result.profile[k].values.reshape(-1) for k in keys]
        for i, x in enumerate(xs):
            w.writerow([f"{x:.9g}", *[f"{v[i]:.9g}" for v in vals]])
        _atomic(out / "profile.csv", buf.getvalue())
    for name, fld in {**result.plan, **result.profile}.items():
        if report is None:
            written.append(io_report(fld, out / f"{name}.tif", tags={"quantity": name}))
        else:
            report(fld, name)
    return written
