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
