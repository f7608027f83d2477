"""@fused with a leading sample axis: each sample equals a one-sample call, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from maplang import (
    Field,
    Grid,
    areaaverage,
    fused,
    ifthen,
    ifthenelse,
    mapmaximum,
    maptotal,
    nominal,
    shift,
    slope,
    sqrt,
    windowaverage,
)
from maplang.compile.batch import FieldBatch
from maplang.compile.massmov import massmov_step


@pytest.fixture(scope="module")
def grid():
    return Grid.from_origin(0.0, 100.0, 5.0, (12, 15))


def mixed(h, z, dt):
    u = sqrt(h) * dt + shift(h, 1, -1) + slope(z + h)
    return ifthenelse(u > 0.5, u, h), maptotal(u), mapmaximum(h) * dt


def test_each_sample_equals_a_single_call(grid):
    rng = np.random.default_rng(0)
    hs = []
    for _ in range(4):
        a = rng.random(grid.shape)
        a[rng.random(grid.shape) < 0.1] = np.nan
        hs.append(Field.from_numpy(a, grid))
    z = Field.from_numpy(rng.random(grid.shape) * 10, grid)  # shared by all samples
    dts = np.array([0.01, 0.02, 0.015, 0.03])
    f = fused(mixed)
    got = f(FieldBatch.from_fields(hs), z, dts)
    assert isinstance(got[0], FieldBatch) and got[1].shape == (4,)
    for s, h in enumerate(hs):
        one = f(h, z, float(dts[s]))
        eager = mixed(h, z, float(dts[s]))
        assert np.array_equal(got[0].sample(s).values, one[0].values, equal_nan=True)
        assert np.array_equal(one[0].values, eager[0].values, equal_nan=True)
        assert got[1][s] == one[1] and got[2][s] == one[2]  # same per-row partials
        assert got[1][s] == pytest.approx(eager[1], rel=1e-12)


def test_massmov_batch_with_stopped_samples(grid):
    ny, nx = grid.shape
    rng = np.random.default_rng(5)
    z = Field.from_numpy(np.add.outer(np.zeros(ny), np.linspace(30.0, 0.0, nx)), grid)
    h0 = np.zeros((3, ny, nx))
    h0[:, 1:-1, 1:-1] = 0.2 + rng.random((3, ny - 2, nx - 2))
    state = [
        FieldBatch(h0.copy(), grid, "scalar"),
        FieldBatch.full(0.0, grid, 3),
        FieldBatch.full(0.0, grid, 3),
    ]
    dts = np.array([0.02, 0.01, 0.03])
    params = (5.0, 9.81, 1.0, 0.27, 500.0, 1e-4)
    step = fused(massmov_step)
    region = (1, ny - 1, 1, nx - 1)
    active = np.array([True, False, True])
    for _ in range(5):
        step(*state, z, dts, *params, out=state, region=region, active=active)
    for s in range(3):
        single = [
            Field.from_numpy(h0[s].copy(), grid),
            Field.full(0.0, grid),
            Field.full(0.0, grid),
        ]
        for _ in range(5 if active[s] else 0):
            step(*single, z, float(dts[s]), *params, out=single, region=region)
        for b, one in zip(state, single, strict=True):
            assert np.array_equal(b.sample(s).values, one.values, equal_nan=True)
    assert np.array_equal(state[0]._data[1], h0[1])  # the stopped sample is frozen


def with_eager(h, zones, k):
    x = h * k + 1.0
    w = windowaverage(x, 5 * 5.0)  # a 5-cell window: no fused form, runs eagerly
    return w + areaaverage(x, zones) + shift(x, 0, 1), maptotal(w)


def test_eager_operators_per_sample_with_region_and_inactive(grid):
    rng = np.random.default_rng(2)
    hs = [Field.from_numpy(rng.random(grid.shape), grid) for _ in range(3)]
    hs[1]._data[4, 5] = np.nan
    zones = nominal(Field.from_numpy(np.add.outer(np.zeros(12), np.arange(15) // 5.0), grid))
    ks = np.array([0.5, 2.0, -1.0])
    f = fused(with_eager)
    box = np.zeros(grid.shape, bool)
    box[2:9, 3:12] = True
    mask = Field.from_numpy(box, grid)
    out = FieldBatch.full(-3.0, grid, 3)
    got = f(
        FieldBatch.from_fields(hs),
        zones,
        ks,
        out=(out, None),
        region=(2, 9, 3, 12),
        active=[True, False, True],
    )
    assert got[0] is out
    for s in (0, 2):
        one = f(hs[s], zones, float(ks[s]), region=(2, 9, 3, 12))
        eager = with_eager(hs[s], zones, float(ks[s]))
        o = out.sample(s).values
        assert np.array_equal(o[box], one[0].values[box], equal_nan=True)
        assert np.array_equal(o[box], eager[0].values[box], equal_nan=True)
        assert (o[~box] == -3.0).all()
        assert got[1][s] == one[1]
        w = windowaverage(hs[s] * float(ks[s]) + 1.0, 25.0)
        assert got[1][s] == pytest.approx(maptotal(ifthen(mask, w)), rel=1e-12)
    assert (out.sample(1).values == -3.0).all()  # inactive: untouched


def random_spans(rng, ny, nx, rows):
    """Irregular column spans (1-D, length ny) on ``rows``, empty elsewhere."""
    jlo, jhi = np.zeros(ny, np.int64), np.zeros(ny, np.int64)
    for r in range(*rows):
        a, b = sorted(rng.integers(0, nx + 1, 2))
        jlo[r], jhi[r] = a, b
    return jlo, jhi


def test_per_sample_spans_equal_each_samples_own_region(grid):
    """(S, rows) spans: each sample computes its own cells (halos of shifted scratch
    arrays and reductions included), as a one-sample call with its spans does; a sample
    with empty spans is left as it is."""
    ny, nx = grid.shape
    rng = np.random.default_rng(11)
    rows = [(2, 8), (5, 11), (0, 0)]
    spans = [random_spans(rng, ny, nx, r) for r in rows]
    jlo = np.stack([s[0] for s in spans])
    jhi = np.stack([s[1] for s in spans])
    region = (2, 11, jlo, jhi)
    z = Field.from_numpy(np.add.outer(np.zeros(ny), np.linspace(30.0, 0.0, nx)), grid)
    h0 = 0.2 + rng.random((3, ny, nx))
    state = [FieldBatch(h0.copy(), grid, "scalar")]
    state += [FieldBatch.full(0.0, grid, 3), FieldBatch.full(0.0, grid, 3)]
    dts = np.array([0.02, 0.01, 0.03])
    params = (5.0, 9.81, 1.0, 0.27, 500.0, 1e-4)
    step, mix = fused(massmov_step), fused(mixed)
    for _ in range(3):
        step(*state, z, dts, *params, out=state, region=region)
    got = mix(state[0], z, dts, region=region)
    for s in range(2):
        own = (*rows[s], jlo[s], jhi[s])
        single = [
            Field.from_numpy(h0[s].copy(), grid),
            Field.full(0.0, grid),
            Field.full(0.0, grid),
        ]
        for _ in range(3):
            step(*single, z, float(dts[s]), *params, out=single, region=own)
        for b, one in zip(state, single, strict=True):
            assert np.array_equal(b.sample(s).values, one.values, equal_nan=True)
        one = mix(single[0], z, float(dts[s]), region=own)
        assert np.array_equal(got[0].sample(s).values, one[0].values, equal_nan=True)
        assert got[1][s] == one[1] and got[2][s] == one[2]
    assert np.array_equal(state[0]._data[2], h0[2])  # no cells: untouched
    changed = state[0]._data[0] != h0[0]
    inside = np.zeros(grid.shape, bool)
    for r in range(ny):
        inside[r, jlo[0, r] : jhi[0, r]] = True
    assert changed.any() and not (changed & ~inside).any()  # sample 0: its cells only
    with pytest.raises(ValueError, match=r"per-sample region spans must be \(3, 12\)"):
        step(*state, z, dts, *params, out=state, region=(2, 11, jlo[:2], jhi[:2]))
