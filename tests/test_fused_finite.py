"""@fused(finite=True): no MV tests in the kernels; equal to the default mode on finite data."""

from __future__ import annotations

import numpy as np
import pytest

from maplang import (
    Field,
    Grid,
    fused,
    ifthenelse,
    mapmaximum,
    maptotal,
    max,
    shift0,
    sqrt,
    windowaverage,
)
from maplang.compile.batch import FieldBatch
from maplang.compile.codegen import Backend
from maplang.compile.finite import MissingValueError
from maplang.compile.gencache import graph_key
from maplang.compile.trace import trace
from maplang.errors import InputError


def graph(h, u, dom, dt, k):
    """+ - * / sqrt, comparisons, & | ~, ifthenelse, shift0, max, mapmaximum, maptotal."""
    hn = shift0(h, 0, 1)
    w = ((h > 0.5) & dom) | ~(u < 0.0)
    q = ifthenelse(w, sqrt(h * k + 1.0) / (hn + 1.0), u - hn * dt)
    r = ifthenelse(shift0(dom, 1, 0) & (q >= 0.1), q * shift0(u, -1, 0), max(q, 0.3))
    return r, q / (h - 1.0), w, mapmaximum(r), maptotal(q)


DEFAULT, FINITE = fused(graph), fused(finite=True)(graph)


@pytest.fixture(scope="module")
def grid():
    return Grid.from_origin(0.0, 90.0, 10.0, (9, 13))


def inputs(grid, seed=0):
    rng = np.random.default_rng(seed)
    h = rng.uniform(0.0, 2.0, grid.shape)
    h[2, 3], h[4, 5] = 0.5, 1.0  # a comparison's edge; a zero denominator of q / (h - 1)
    u = rng.normal(0.0, 1.0, grid.shape)
    u[1, 1] = 0.0
    dom = rng.random(grid.shape) > 0.25
    return Field.from_numpy(h, grid), Field.from_numpy(u, grid), Field.from_numpy(dom, grid)


def same(a, b):
    return np.array_equal(a.values, b.values, equal_nan=True)


def test_finite_equals_default_bit_for_bit(grid):
    h, u, dom = inputs(grid)
    want, got = DEFAULT(h, u, dom, 0.3, 2.0), FINITE(h, u, dom, 0.3, 2.0)
    assert same(want[0], got[0]) and same(want[2], got[2])
    assert got[2].values.max() == 1 and got[2].values.min() == 0  # 0/1 booleans
    # q / (h - 1): equal except at h = 1, where the default gives MV and finite plain IEEE
    zero = np.zeros(grid.shape, bool)
    zero[4, 5] = True
    assert np.array_equal(want[1].values[~zero], got[1].values[~zero])
    assert np.isnan(want[1].values[4, 5]) and np.isinf(got[1].values[4, 5])
    assert want[3] == got[3] and want[4] == got[4]  # the same per-row partials
    assert "!= t" not in FINITE.source and "np.inf" not in FINITE.source  # no MV tests


def test_division_by_zero_gives_inf_in_finite_mode(grid):
    ratio = lambda a, b: a / b  # noqa: E731
    a = Field.full(3.0, grid)
    b = Field.from_numpy(np.where(np.indices(grid.shape).sum(axis=0) % 2, 0.0, 2.0), grid)
    d, f = fused(ratio)(a, b).values, fused(finite=True)(ratio)(a, b).values
    assert np.isnan(d[0, 1]) and f[0, 1] == np.inf  # the documented difference
    assert d[0, 0] == f[0, 0] == 1.5


def test_mv_input_is_refused(grid):
    h, u, dom = inputs(grid)
    bad = h.values.copy()
    bad[3, 7] = np.nan
    with pytest.raises(MissingValueError, match=r"argument h holds NaN at row 3, col 7"):
        FINITE(Field.from_numpy(bad, grid), u, dom, 0.3, 2.0)
    bad[3, 7] = np.inf  # (Field.from_numpy refuses it; a kernel's result can hold it)
    with pytest.raises(InputError, match=r"argument h holds inf"):
        FINITE(Field(bad, grid, h.scale), u, dom, 0.3, 2.0)
    bad[3, 7] = np.nan
    mask = dom.values.astype(np.uint8)
    mask[0, 0] = 255  # the boolean MV
    with pytest.raises(MissingValueError, match="argument dom holds the missing value"):
        FINITE(h, u, Field(mask, grid, dom.scale), 0.3, 2.0)
    with pytest.raises(MissingValueError, match="number dt is nan"):
        FINITE(h, u, dom, float("nan"), 2.0)
    assert DEFAULT(Field.from_numpy(bad, grid), u, dom, 0.3, 2.0)[0] is not None  # MV is fine
    unchecked = fused(finite=True, check=False)(graph)  # the promise is the caller's
    assert np.isnan(unchecked(Field.from_numpy(bad, grid), u, dom, 0.3, 2.0)[1].values[3, 7])


def test_region_and_in_place_equal_a_full_call(grid):
    h, u, dom = inputs(grid, seed=1)
    full = FINITE(h, u, dom, 0.3, 2.0)
    region = (2, 7, 3, 9)
    far = h.values.copy()
    far[8, 0] = np.nan  # beyond the region and the cells its shifts read: not checked
    flags = Field.from_numpy(np.zeros(grid.shape, bool), grid)
    out = [Field.full(-1.0, grid), Field.full(-1.0, grid), flags]
    far = Field.from_numpy(far, grid)
    FINITE(far, u, dom, 0.3, 2.0, out=(*out, None, None), region=region)
    inside = (slice(2, 7), slice(3, 9))
    for o, f in zip(out, full[:3], strict=True):
        assert np.array_equal(o.values[inside], f.values[inside])
    assert (out[0].values[0] == -1.0).all()
    near = h.values.copy()
    near[4, 9] = np.nan  # read by shift0(h, 0, 1) of column 8: refused
    with pytest.raises(MissingValueError, match="row 4, col 9"):
        FINITE(Field.from_numpy(near, grid), u, dom, 0.3, 2.0, region=region)
    # per-row spans: checked over their bounding columns grown by the reach
    jlo, jhi = np.full(grid.shape[0], 3), np.full(grid.shape[0], 9)
    FINITE(far, u, dom, 0.3, 2.0, region=(2, 7, jlo, jhi))
    with pytest.raises(MissingValueError, match="row 4, col 9"):
        FINITE(Field.from_numpy(near, grid), u, dom, 0.3, 2.0, region=(2, 7, jlo, jhi))
    # in place: h is an argument and an output
    hh = Field.from_numpy(h.values.copy(), grid)
    FINITE(hh, u, dom, 0.3, 2.0, out=(hh, *out[1:], None, None))
    assert np.array_equal(hh.values, full[0].values)
    assert np.array_equal(out[1].values, full[1].values)


def test_batch_equals_single_calls(grid):
    samples = [inputs(grid, seed=s) for s in range(3)]
    hb = FieldBatch.from_fields([s[0] for s in samples])
    ub = FieldBatch.from_fields([s[1] for s in samples])
    dts = np.array([0.1, 0.3, 0.2])
    got = FINITE(hb, ub, samples[0][2], dts, 2.0)
    for s, (h, u, _) in enumerate(samples):
        one = FINITE(h, u, samples[0][2], float(dts[s]), 2.0)
        for j in range(3):
            assert np.array_equal(got[j].sample(s).values, one[j].values)
        assert got[3][s] == one[3] and got[4][s] == one[4]
        assert np.isinf(got[1].sample(s).values[4, 5])  # the batch kernels are finite too
    bad = hb._data.copy()
    bad[2, 0, 4] = np.nan
    with pytest.raises(MissingValueError, match="sample 2, row 0, col 4"):
        FINITE(FieldBatch(bad, grid, hb.scale), ub, samples[0][2], dts, 2.0)
    with pytest.raises(MissingValueError, match="number dt is nan for sample 1"):
        FINITE(hb, ub, samples[0][2], np.array([0.1, np.nan, 0.2]), 2.0)


def test_eager_operator_in_finite_mode(grid):
    def smooth(h, k):
        return windowaverage(h * k, 50.0) + windowaverage(h, 30.0)  # 5 cells: eager; 3: fused

    h, _, _ = inputs(grid)
    assert same(fused(smooth)(h, 2.0), fused(finite=True)(smooth)(h, 2.0))


def test_finite_mode_is_part_of_the_keys(grid):
    h, u, dom = inputs(grid)
    g, outs, _ = trace(
        graph,
        [h, u, dom],
        [0.3, 2.0],
        {"h": ("F", 0), "u": ("F", 1), "dom": ("F", 2), "dt": ("N", 0), "k": ("N", 1)},
    )
    fin = Backend()
    fin.finite = True
    assert graph_key(g.nodes, outs, Backend()) != graph_key(g.nodes, outs, fin)
    DEFAULT(h, u, dom, 0.3, 2.0), FINITE(h, u, dom, 0.3, 2.0)
    assert DEFAULT.source_path != FINITE.source_path  # a module (and Numba cache) of its own
    assert "FINITE_MODE = True" in FINITE.source and "FINITE_MODE" not in DEFAULT.source
