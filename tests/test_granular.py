"""Granular post-analysis: energies, coordination, rasterisation, front, and a synthetic
collapse with known answers (a block at rest, two grains with known velocities)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maplang.analysis.dump import Snapshot
from maplang.analysis.granular import (
    analyse_collapse,
    contact_counts,
    coordination_number,
    deposit_grid,
    entrained_mask,
    grain_mass,
    kinetic_energy_rotational,
    kinetic_energy_translational,
    lube2005_height,
    lube2005_runout,
    potential_energy,
    profile_grid,
    rasterize_grains,
    runout_front,
)

D = 0.003
R = D / 2
RHO = 2650.0
SC_FRACTION = math.pi / 6  # solid fraction of a simple cubic packing


def sc_block(nx, ny, nz, x0=0.0, z0=0.0):
    """Simple-cubic block of touching spheres (diameter D): centres at (i+1/2)D from x0/z0."""
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    pos = np.column_stack(
        [x0 + (i.ravel() + 0.5) * D, (j.ravel() + 0.5) * D, z0 + (k.ravel() + 0.5) * D]
    )
    return pos


def snapshot(
    step,
    pos,
    types,
    vel=None,
    omega=None,
    radius=None,
    contacts=None,
    box_x=0.1,
    width=None,
    ids=None,
):
    n = len(pos)
    width = width if width is not None else 4 * D
    cols = {
        "id": np.arange(1, n + 1, dtype=np.int64) if ids is None else ids,
        "type": np.asarray(types, dtype=np.int64),
        "x": pos[:, 0],
        "y": pos[:, 1],
        "z": pos[:, 2],
    }
    vel = np.zeros((n, 3)) if vel is None else vel
    omega = np.zeros((n, 3)) if omega is None else omega
    for k, c in enumerate("xyz"):
        cols["v" + c] = vel[:, k]
        cols["omega" + c] = omega[:, k]
    cols["radius"] = np.full(n, R) if radius is None else radius
    if contacts is not None:
        cols["c_cn"] = np.asarray(contacts, dtype=np.float64)
    return Snapshot(
        path="synthetic",
        line=1,
        timestep=step,
        box_lo=np.zeros(3),
        box_hi=np.array([box_x, width, 0.1]),
        boundary=("ff", "pp", "ff"),
        columns=cols,
    )


# -- energies ------------------------------------------------------------------------------
def test_two_grains_known_kinetic_energy():
    m = grain_mass([R, 2 * R], RHO)
    np.testing.assert_allclose(m, [4 / 3 * math.pi * R**3 * RHO, 4 / 3 * math.pi * 8 * R**3 * RHO])
    v = np.array([[3.0, 0.0, 4.0], [0.0, -1.0, 0.0]])  # |v| = 5 and 1
    assert kinetic_energy_translational(m, v) == pytest.approx(0.5 * m[0] * 25 + 0.5 * m[1] * 1)
    w = np.array([[0.0, 10.0, 0.0], [2.0, 0.0, 0.0]])
    inertia = [0.4 * m[0] * R**2, 0.4 * m[1] * (2 * R) ** 2]
    assert kinetic_energy_rotational(m, [R, 2 * R], w) == pytest.approx(
        0.5 * inertia[0] * 100 + 0.5 * inertia[1] * 4
    )


def test_potential_energy_of_block():
    pos = sc_block(3, 4, 5)
    m = grain_mass(np.full(len(pos), R), RHO)
    # per layer: 12 grains at z = (k + 1/2) D
    want = sum(12 * m[0] * 9.81 * (k + 0.5) * D for k in range(5))
    assert potential_energy(m, pos[:, 2]) == pytest.approx(want)
    shifted = want - len(pos) * m[0] * 9.81 * D
    assert potential_energy(m, pos[:, 2], z_ref=D) == pytest.approx(shifted)
    with pytest.raises(ValueError, match="density"):
        grain_mass([R], 0.0)


# -- contacts --------------------------------------------------------------------------------
def test_block_coordination_analytic():
    nx, ny, nz = 6, 4, 3
    pos = sc_block(nx, ny, nz)
    c = contact_counts(
        pos,
        np.full(len(pos), R),
        [0, 0, 0],
        [1.0, ny * D, 1.0],
        periodic=(False, True, False),
        skin=1e-9,
    )
    # x: 2 neighbours except at the two ends; y periodic: always 2; z: 2 except top and bottom
    want = 2 * (nx - 1) / nx + 2 + 2 * (nz - 1) / nz
    assert coordination_number(c) == pytest.approx(want)
    # without periodicity the y ends lose one contact each
    c2 = contact_counts(pos, np.full(len(pos), R), [0, 0, 0], [1.0, ny * D, 1.0], skin=1e-9)
    assert coordination_number(c2) == pytest.approx(want - 2 + 2 * (ny - 1) / ny)


def test_contact_counts_match_brute_force(rng):
    n = 150
    box = np.array([0.02, 0.01, 0.02])
    pos = rng.uniform(0, 1, (n, 3)) * box
    rad = rng.uniform(0.0008, 0.0015, n)
    per = (False, True, False)
    got = contact_counts(pos, rad, [0, 0, 0], box, per)
    d = pos[None, :, :] - pos[:, None, :]
    d[:, :, 1] -= box[1] * np.round(d[:, :, 1] / box[1])
    dist = np.sqrt((d**2).sum(-1))
    touch = dist <= rad[:, None] + rad[None, :]
    np.fill_diagonal(touch, False)
    np.testing.assert_array_equal(got, touch.sum(1))


def test_entrained_uses_minimum_image():
    p0 = np.array([[0.0, 0.0005, 0.0], [0.0, 0.0, 0.0]])
    p1 = np.array([[0.0, 0.0115, 0.0], [0.0035, 0.0, 0.0]])  # first wraps across y = 0.012
    got = entrained_mask(p0, p1, D, [1.0, 0.012, 1.0], (False, True, False))
    np.testing.assert_array_equal(got, [False, True])


# -- rasterisation and front -------------------------------------------------------------------
def test_block_thickness_and_surface():
    nx, ny, nz = 5, 4, 3
    pos = sc_block(nx, ny, nz, x0=0.0, z0=0.0)
    grid = deposit_grid(0.0, 10 * D, 0.0, ny * D, D)
    th, surf, cnt = rasterize_grains(
        pos, np.full(len(pos), R), grid, z_floor=0.0, solid_fraction=SC_FRACTION
    )
    assert grid.shape == (ny, 10)
    want = np.zeros(grid.shape)
    want[:, :nx] = nz * D  # sc packing at its own solid fraction: thickness = stack height
    np.testing.assert_allclose(th.values, want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(surf.values, want, rtol=1e-12, atol=1e-15)
    assert cnt.values[:, :nx].min() == nz and cnt.values[:, nx:].max() == 0
    # profile: one row over the whole width gives the same thickness
    pg = profile_grid(0.0, 10 * D, 0.0, ny * D, D)
    thp, _, _ = rasterize_grains(pos, np.full(len(pos), R), pg, 0.0, SC_FRACTION)
    np.testing.assert_allclose(thp.values[0, :nx], nz * D)
    # volume is conserved: sum(thickness * area * phi) = grain volume
    vol = len(pos) * 4 / 3 * math.pi * R**3
    assert th.values.sum() * D * D * SC_FRACTION == pytest.approx(vol)


def test_periodic_wrap_in_rasterisation():
    pos = np.array([[0.5 * D, -0.2 * D, R], [0.5 * D, 4.2 * D, R]])  # both outside [0, 4D)
    grid = deposit_grid(0.0, 2 * D, 0.0, 4 * D, D)
    _, _, cnt = rasterize_grains(pos, [R, R], grid, periodic_y=(0.0, 4 * D))
    assert cnt.values.sum() == 2
    assert cnt.values[0, 0] == 1 and cnt.values[3, 0] == 1  # y=3.8D -> row 0; y=0.2D -> row 3


def test_front_ignores_jumpers():
    block = sc_block(8, 4, 2)
    jumper = np.array([[14.5 * D, 0.5 * D, R]])  # beyond a 6-cell gap
    pos = np.vstack([block, jumper])
    rad = np.full(len(pos), R)
    pg = profile_grid(0.0, 20 * D, 0.0, 4 * D, D)
    th, _, _ = rasterize_grains(pos, rad, pg, 0.0, SC_FRACTION)
    assert runout_front(pos[:, 0], rad, th, pg, 0.25 * D) == pytest.approx(8 * D)
    # a threshold above every cell gives NaN; x_wall shifts the origin
    assert math.isnan(runout_front(pos[:, 0], rad, th, pg, 3 * D))
    assert runout_front(pos[:, 0], rad, th, pg, 0.25 * D, x_wall=D) == pytest.approx(7 * D)


def test_lube_laws():
    assert lube2005_runout(1.0)["applies"] == pytest.approx(1.2)
    assert lube2005_runout(8.0)["applies"] == pytest.approx(1.9 * 4.0)
    assert math.isnan(lube2005_runout(2.64)["applies"])
    assert lube2005_height(1.0)["applies"] == 1.0
    assert lube2005_height(32.0)["applies"] == pytest.approx(4.0)


# -- synthetic collapse --------------------------------------------------------------------
def test_analyse_block_at_rest_and_entrained_bed():
    """Column block (type 1) of 4 x 4 x 6 sc grains on the floor, bed (type 2) one layer from
    x = 4D to 12D. Second snapshot: column unchanged, three bed grains pushed 2D forward
    (entrained), one pushed 0.5D (not), two column grains with known velocities."""
    ny = 4
    col = sc_block(4, ny, 6)
    bed = sc_block(8, ny, 1, x0=4 * D)
    pos0 = np.vstack([col, bed])
    types = np.r_[np.ones(len(col)), np.full(len(bed), 2)]
    cont = contact_counts(
        pos0, np.full(len(pos0), R), [0, 0, 0], [0.1, ny * D, 0.1], (False, True, False), skin=1e-9
    )
    s0 = snapshot(0, pos0, types, contacts=cont, width=ny * D)
    pos1 = pos0.copy()
    nb0 = len(col)
    pos1[nb0 + 28 : nb0 + 31, 0] += 2 * D  # last-column bed grains: x=11.5D -> 13.5D
    pos1[nb0 + 0, 0] += 0.5 * D
    vel = np.zeros_like(pos1)
    vel[0] = [1.0, 0.0, 0.0]
    vel[1] = [0.0, 0.0, -2.0]
    s1 = snapshot(1000, pos1, types, vel=vel, contacts=cont, width=ny * D)
    res = analyse_collapse([s0, s1], dt=1e-5, z_floor=0.0, solid_fraction=SC_FRACTION, density=RHO)
    sm, se = res.summary, res.series
    m = grain_mass(R, RHO)
    assert sm["L_i"] == pytest.approx(4 * D)
    assert sm["H_i"] == pytest.approx(6 * D)
    assert sm["aspect_ratio"] == pytest.approx(1.5)
    assert sm["L_f"] == pytest.approx(4 * D)
    assert sm["runout_norm"] == pytest.approx(0.0, abs=1e-12)
    assert sm["H_f"] == pytest.approx(6 * D)
    want_cn = 2 * 3 / 4 + 2 + 2 * 5 / 6 + 0  # column grains: contacts with bed do not occur
    # (bed starts at x = 4D: the column's x-end grains touch bed grains of the first layer)
    col_cn = cont[: len(col)].mean()
    assert sm["cn_initial"] == pytest.approx(col_cn)
    assert col_cn >= want_cn
    assert sm["bed_grains_entrained"] == 3
    assert sm["bed_mass_entrained"] == pytest.approx(3 * m)
    assert se["bed_entrained"].tolist() == [0, 3]
    assert se["ke_trans"][0] == 0.0
    assert se["ke_trans"][1] == pytest.approx(0.5 * m * (1.0 + 4.0))
    pe0 = potential_energy(np.full(len(pos0), m), pos0[:, 2])
    assert se["pe"][0] == pytest.approx(pe0)
    assert se["e_diss"][0] == 0.0
    assert se["e_diss"][1] == pytest.approx(-0.5 * m * 5.0)  # energy appeared: negative
    assert se["T"][1] == pytest.approx(1000 * 1e-5 / math.sqrt(6 * D / 9.81))
    v_mean = (1.0 + 2.0) / len(col)
    assert se["v_mean_norm"][1] == pytest.approx(v_mean / math.sqrt(9.81 * 6 * D))
    th = res.plan["deposit_thickness_column"].values
    np.testing.assert_allclose(th[:, :4], 6 * D)


def test_analyse_computes_contacts_without_column_and_checks_input():
    ny = 4
    col = sc_block(3, ny, 3)
    rad = np.full(len(col), 1.001 * R)  # slight overlap, as grains under load
    s0 = snapshot(0, col, np.ones(len(col)), width=ny * D, radius=rad)
    s1 = snapshot(10, col, np.ones(len(col)), width=ny * D, radius=rad)
    res = analyse_collapse([s0, s1], z_floor=0.0, solid_fraction=SC_FRACTION)
    want = 2 * 2 / 3 + 2 + 2 * 2 / 3
    assert res.summary["cn_final"] == pytest.approx(want)
    with pytest.raises(ValueError, match="no grains of column_types"):
        analyse_collapse([s0, s1], column_types=(5,))
    with pytest.raises(ValueError, match="at least two snapshots"):
        analyse_collapse([s0])
