"""@fused: fused kernels equal eager maplang (bit-identical where the operations are the same)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

import maplang as ml
from maplang import (
    Field,
    FusedTraceError,
    Grid,
    GridMismatchError,
    ValueScaleError,
    accuflux,
    aspect,
    cover,
    defined,
    fused,
    gradx,
    grady,
    ifthen,
    ifthenelse,
    laplacian,
    mapaverage,
    mapmaximum,
    mapminimum,
    mapnrcells,
    maptotal,
    nominal,
    scalar,
    shift,
    shift0,
    slope,
    sqrt,
    windowaverage,
    windowmaximum,
    windowminimum,
    windowtotal,
)
from maplang.compile.massmov import massmov_step

REF = Path(__file__).resolve().parents[2] / "shared" / "perf" / "massmov_reference.py"


def same(a: Field, b: Field) -> bool:
    return a.scale is b.scale and np.array_equal(a.values, b.values, equal_nan=True)


@pytest.fixture(scope="module")
def grid():
    return Grid.from_origin(0.0, 100.0, 2.0, (9, 11))


@pytest.fixture(scope="module")
def maps(grid):
    rng = np.random.default_rng(3)
    a = rng.normal(size=grid.shape)
    a[rng.random(grid.shape) < 0.15] = np.nan
    b = rng.normal(size=grid.shape)
    b[2, 3] = 0.0
    b[rng.random(grid.shape) < 0.1] = np.nan
    return Field.from_numpy(a, grid), Field.from_numpy(b, grid)


def local_mix(a, b, k):
    x = a * k + b / a - sqrt(b) + abs(a) ** 2.0
    y = ifthenelse(a > b, x, b - 1.0)
    z = cover(ifthen(a < 0.5, y), b, 0.0)
    w = ml.max(a, b, 0.25) - ml.min(a, k)
    bo = (a > 0.0) & ~(b > 0.0) | (a == b)
    return z, w, ifthenelse(bo, ml.exp(y) + ml.ln(w), ml.sin(ml.directional(x))), defined(y)


def test_local_operators_bit_identical_with_mv(maps):
    a, b = maps
    f = fused(local_mix)
    for got, want in zip(f(a, b, 1.5), local_mix(a, b, 1.5), strict=True):
        assert same(got, want)


def shifts(a, b, k):
    u = a * k + b
    s1 = shift(u, 1, -2) + shift0(a, -1, 0)
    s2 = shift(shift(u, 0, 1), 1, 0) * shift0(u * u, 0, -1)  # shift of a shifted intermediate
    return s1, s2, ifthenelse(defined(s1), s1, shift(b, -3, 4))


def test_shift_of_inputs_and_intermediates(maps):
    a, b = maps
    f = fused(shifts)
    for got, want in zip(f(a, b, 0.5), shifts(a, b, 0.5), strict=True):
        assert same(got, want)


def reductions(a, b):
    t = maptotal(a * b)
    m = mapmaximum(a)
    return a / (m - mapminimum(b)) + t, mapaverage(b), mapnrcells(a), maptotal(shift(b, 1, 1))


def test_reductions_split_stages(maps):
    a, b = maps
    f = fused(reductions)
    got, want = f(a, b), reductions(a, b)
    np.testing.assert_allclose(got[0].values, want[0].values, rtol=1e-12)
    for g, w in zip(got[1:], want[1:], strict=True):
        assert g == pytest.approx(w, rel=1e-12)
    assert isinstance(got[2], int)


def test_focal_operators_bit_identical(maps):
    a, b = maps

    def focal(a, b):
        u = a + b  # focal operators of an intermediate materialise it
        return (
            slope(a),
            aspect(u),
            gradx(u),
            grady(a),
            laplacian(u),
            windowaverage(u, 6.0),
            windowtotal(a, 6.0),
            windowmaximum(u, 6.0),
            windowminimum(a, 6.0),
            windowaverage(u, 10.0),
            slope(a) + shift(laplacian(u), 0, 1),
        )

    f = fused(focal)
    for got, want in zip(f(a, b), focal(a, b), strict=True):
        assert same(got, want)


def test_one_and_two_threads_identical(maps):
    a, b = maps
    f = fused(reductions)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = f(a, b)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = f(a, b)
    finally:
        numba.set_num_threads(old)
    assert same(one[0], two[0])
    assert one[1:] == two[1:]


def test_numbers_are_runtime_arguments(maps):
    a, b = maps
    f = fused(local_mix)
    f(a, b, 1.5)
    n, traces = f.n_compiles, f.n_traces
    assert n >= 1 and traces == 1
    for k in (0.25, -3.0, 1e6):
        for got, want in zip(f(a, b, k), local_mix(a, b, k), strict=True):
            assert same(got, want)
    assert (f.n_compiles, f.n_traces) == (n, traces)
    assert "def stage_" in f.source


def test_grid_mismatch_raises(maps, grid):
    a, b = maps
    f = fused(shifts)
    f(a, b, 1.0)
    other = Field.from_numpy(np.ones((9, 11)), Grid.from_origin(5.0, 100.0, 2.0, (9, 11)))
    with pytest.raises(GridMismatchError):
        f(a, other, 1.0)
    with pytest.raises(GridMismatchError):
        f(a, b, 1.0, out=(other, a.copy(), a.copy()))


def booleans(a, b):
    c = (a > 0.0) ^ (b < 0.5)
    d = ~((a > b) ^ (a > 0.2)) | (b >= 1.0) & (a != b)
    return c, d, ifthenelse(c, a, b), ifthenelse(d, a * 2.0, b), ifthenelse(a > b, c, d)


def test_boolean_operators_of_comparisons(maps):
    # comparisons and & | ^ ~ of them are compiled as (MV, true) bool pairs
    a, b = maps
    f = fused(booleans)
    for got, want in zip(f(a, b), booleans(a, b), strict=True):
        assert same(got, want)


def terrain(z, k):
    return slope(z) * k + laplacian(z) - shift(gradx(z), 1, 0) + grady(z), maptotal(z)


def test_another_grid_retraces_without_recompiling(maps):
    # the kernels take shape and cell size at run time: a grid of another shape, origin and
    # cell size is traced again (its operator checks run) but reuses the compiled kernels
    a, _ = maps
    rng = np.random.default_rng(5)
    z2 = rng.normal(size=(7, 13))
    z2[2, 4] = np.nan
    b = Field.from_numpy(z2, Grid.from_origin(50.0, 900.0, 5.0, (7, 13)))
    f = fused(terrain)
    seen = []
    for z in (a, b, a):
        (got, tot), (want, wtot) = f(z, 0.5), terrain(z, 0.5)
        assert same(got, want) and got.grid == z.grid
        np.testing.assert_allclose(tot, wtot, rtol=1e-12)
        seen.append((f.n_compiles, f.source))
    assert f.n_traces == 2
    assert seen[0] == seen[1] == seen[2]


def test_generated_source_is_remembered_by_graph(maps, monkeypatch, tmp_path):
    # a new FusedFunction (a new process) with the same graph takes the stored source instead
    # of generating it; in an empty cache directory the same graph is generated again
    from maplang.compile import api

    a, _ = maps
    first = fused(terrain)
    got, _ = first(a, 0.5)
    calls = []
    real = api.generate
    monkeypatch.setattr(api, "generate", lambda *p: calls.append(1) or real(*p))
    again = fused(terrain)
    (got2, tot2), (want, wtot) = again(a, 0.5), terrain(a, 0.5)
    assert calls == [] and again.source == first.source
    assert same(got2, want) and same(got, want) and tot2 == pytest.approx(wtot, rel=1e-12)
    monkeypatch.setenv("MAPLANG_CACHE_DIR", str(tmp_path))
    fresh = fused(terrain)
    fresh(a, 0.5)
    assert calls == [1] and list((tmp_path / "fused").glob("gen_*.pkl"))


def test_trace_errors_name_the_operator(maps):
    a, b = maps
    ldd = ml.ldd(Field.full(5, a, ml.ldd_scale))

    def flow(a):
        return accuflux(ldd, a)

    with pytest.raises(FusedTraceError, match="accuflux"):
        fused(flow)(a)
    with pytest.raises(FusedTraceError, match="Field.values"):
        fused(lambda a: Field.from_numpy(a.values * 2, a))(a)
    with pytest.raises(FusedTraceError, match="control flow"):
        fused(lambda a: a + 1.0 if mapmaximum(a) > 0 else a)(a)
    with pytest.raises(FusedTraceError, match="not an argument"):
        fused(lambda a: a + b)(a)
    # value-scale errors are the eager ones, raised while tracing
    with pytest.raises(ValueScaleError) as eager:
        a & b
    with pytest.raises(ValueScaleError) as traced:
        fused(lambda a, b: a & b)(a, b)
    assert str(traced.value) == str(eager.value)


def test_region_box_and_spans(maps, grid):
    a, b = maps
    f = fused(shifts)
    want = shifts(a, b, 2.0)
    outs = [Field.full(7.0, grid) for _ in range(3)]
    f(a, b, 2.0, out=outs, region=(2, 7, 3, 9))
    for got, w in zip(outs, want, strict=True):
        inside = np.zeros(grid.shape, bool)
        inside[2:7, 3:9] = True
        assert np.array_equal(got.values[inside], w.values[inside], equal_nan=True)
        assert (got.values[~inside] == 7.0).all()
    nr = grid.nrows
    jlo = np.array([0, 1, 2, 3, 4, 5, 6, 0, 0])
    jhi = np.array([11, 5, 6, 11, 9, 6, 7, 0, 3])
    got = f(a, b, 2.0, region=(0, nr, jlo, jhi))
    cols = np.arange(grid.ncols)
    inside = (cols[None, :] >= jlo[:, None]) & (cols[None, :] < jhi[:, None])
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g.values[inside], w.values[inside], equal_nan=True)
        assert np.isnan(g.values[~inside]).all()
    # reductions cover the region only; a reduced value read at neighbour cells needs a halo
    red = fused(lambda a, b: (maptotal(a), shift(a * b, 1, 1) + maptotal(b)))
    tot, s = red(a, b, region=(2, 7, 3, 9))
    box = np.zeros(grid.shape, bool)
    box[2:7, 3:9] = True
    mask = Field.from_numpy(box, grid)
    assert tot == pytest.approx(maptotal(ifthen(mask, a)), rel=1e-12)
    ws = shift(a * b, 1, 1) + maptotal(ifthen(mask, b))
    np.testing.assert_allclose(s.values[box], ws.values[box], rtol=1e-12)


def test_in_place_with_neighbour_reads(maps):
    a, b = maps

    def smooth(a, b):
        return 0.25 * (shift0(a, 0, 1) + shift0(a, 0, -1) + shift0(a, 1, 0) + a), b * 2.0

    want = smooth(a, b)
    ac, bc = a.copy(), b.copy()
    f = fused(smooth)
    res = f(ac, bc, out=(ac, bc))  # a is read at offsets: scratch, then copied back
    assert res[0] is ac and same(ac, want[0]) and same(bc, want[1])


def test_conversions_and_integer_scales(maps):
    a, b = maps

    def conv(a, k):
        n = nominal(a * 10.0)
        return scalar(n) + k, ifthenelse(n == 3, n, shift(n, 1, 0)), ml.boolean(a), ml.roundoff(a)

    f = fused(conv)
    for got, want in zip(f(a, 2), conv(a, 2), strict=True):
        assert same(got, want)


def _load_reference():
    os.environ.setdefault("MM_CACHE", "0")
    spec = importlib.util.spec_from_file_location("massmov_reference", REF)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(not REF.exists(), reason="shared/perf/massmov_reference.py not available")
def test_massmov_step_matches_hand_fused_reference():
    ref = _load_reference()
    ny, nx = 40, 50
    state = ref.init_state(ny, nx)
    p = ref.params()
    g = Grid.from_origin(0.0, ny * ref.DX, ref.DX, (ny, nx))
    h, hu, hv, z = (Field.from_numpy(x, g) for x in state)
    nxt = [Field.from_numpy(np.zeros((ny, nx)), g) for _ in range(3)]
    step = fused(massmov_step)
    cur = [h, hu, hv]
    for _ in range(20):
        step(*cur, z, *p, out=nxt, region=(1, ny - 1, 1, nx - 1))
        cur, nxt = nxt, cur
    want, _ = ref.run_fused([x.copy() for x in state], 20, p)
    for got, w in zip(cur, want[:3], strict=True):
        np.testing.assert_allclose(got.values, w, rtol=1e-12, atol=1e-12 * np.abs(w).max())
    # in place (outputs alias arguments read at neighbour offsets) gives the same state
    h2, hu2, hv2 = (Field.from_numpy(x, g) for x in state[:3])
    for _ in range(20):
        step(h2, hu2, hv2, z, *p, out=(h2, hu2, hv2), region=(1, ny - 1, 1, nx - 1))
    for got, w in zip((h2, hu2, hv2), cur, strict=True):
        assert same(got, w)


def test_disk_cache_loads_in_a_new_process(tmp_path):
    code = (
        "import numpy as np, maplang as ml\n"
        "g = ml.Grid.from_origin(0, 10, 1.0, (6, 7))\n"
        "a = ml.Field.from_numpy(np.arange(42.0).reshape(6, 7), g)\n"
        "f = ml.fused(lambda a, k: ml.shift(a, 1, 0) * k + ml.sqrt(a))\n"
        "r = f(a, 2.0)\n"
        "print(sum(k.stats.cache_hits.get(s, 0) if hasattr(k.stats.cache_hits, 'get')\n"
        "          else sum(k.stats.cache_hits.values()) for k in f._last.kernels.values()\n"
        "          for s in k.signatures), float(np.nansum(r.values)))\n"
    )
    env = dict(os.environ, MAPLANG_CACHE_DIR=str(tmp_path))
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        ).stdout.split()
        for _ in range(2)
    ]
    assert runs[0][1] == runs[1][1]
    assert int(runs[0][0]) == 0 and int(runs[1][0]) >= 1
    assert list(Path(tmp_path, "fused").glob("mlf_*.py"))


@fused
def _module_level_step(a, k):
    return shift0(a, 1, 0) * k


def test_fused_function_pickles_by_name(maps):
    import pickle

    a, _ = maps
    f = pickle.loads(pickle.dumps(_module_level_step))
    assert f is _module_level_step
    assert same(f(a, 2.0), shift0(a, 1, 0) * 2.0)


def halo(a, b):
    x = halo_x(a, b)  # expensive: materialised, not recomputed at 3 offsets
    y = shift(x, 0, 1) + shift(x, 0, -1) + shift(x, -1, 0)
    return y, slope(a + b), maptotal(shift0(x, 1, 1))


def test_region_with_materialised_intermediates(maps, grid):
    a, b = maps
    f = fused(halo)
    want = halo(a, b)
    got = f(a, b)
    assert same(got[0], want[0]) and same(got[1], want[1])
    assert got[2] == pytest.approx(want[2], rel=1e-12)
    assert len(f._last.plan.scratch) == 2  # x (offsets) and a + b (focal argument)
    jlo = np.array([0, 2, 3, 1, 4, 4, 0, 2, 0])
    jhi = np.array([0, 9, 8, 11, 7, 10, 5, 3, 11])
    for region in ((2, 7, 3, 9), (0, grid.nrows, jlo, jhi)):
        outs = (Field.full(5.0, grid), Field.full(5.0, grid), None)
        _, _, tot = f(a, b, out=outs, region=region)
        if np.ndim(region[2]) == 0:
            inside = np.zeros(grid.shape, bool)
            inside[2:7, 3:9] = True
        else:
            cols = np.arange(grid.ncols)
            inside = (cols[None, :] >= jlo[:, None]) & (cols[None, :] < jhi[:, None])
        for o, w in zip(outs[:2], want[:2], strict=True):
            assert np.array_equal(o.values[inside], w.values[inside], equal_nan=True)
            assert (o.values[~inside] == 5.0).all()
        mask = Field.from_numpy(inside, grid)
        assert tot == pytest.approx(maptotal(ifthen(mask, shift0(halo_x(a, b), 1, 1))), rel=1e-12)


def halo_x(a, b):
    x = a
    for k in range(12):
        x = ml.sqrt(abs(x * 1.01 + b * k) + 0.5)
    return x


def test_remembered_box_regions_follow_the_box(maps, grid):
    # the spans of a box and of its halos are remembered per box: moving the box back and
    # forth (edges of the map included) must give each box's own cells
    a, b = maps
    f = fused(halo)
    want = halo(a, b)
    for region in ((2, 7, 3, 9), (0, 4, 0, 5), (2, 7, 3, 9), (5, 9, 6, 11), (0, 4, 0, 5)):
        r0, r1, c0, c1 = region
        inside = np.zeros(grid.shape, bool)
        inside[r0:r1, c0:c1] = True
        outs = (Field.full(5.0, grid), Field.full(5.0, grid), None)
        _, _, tot = f(a, b, out=outs, region=region)
        for o, w in zip(outs[:2], want[:2], strict=True):
            assert np.array_equal(o.values[inside], w.values[inside], equal_nan=True)
            assert (o.values[~inside] == 5.0).all()
        mask = Field.from_numpy(inside, grid)
        assert tot == pytest.approx(maptotal(ifthen(mask, shift0(halo_x(a, b), 1, 1))), rel=1e-12)


def quotients(a, b):
    q = a / b
    return (
        q,
        q * 0.0 + 1.0,  # inf * 0 is NaN: MV either way; x / 0 must be MV before it
        ifthenelse(b > 0.5, q, 0.0),
        1.0 / q,  # x / inf = 0 in IEEE: an MV denominator must give MV
        ifthenelse(q > 1.0, b, 2.0),
        shift(q, 0, 1) - q,
        sqrt(abs(q)) + 1.0,
    )


def test_division_by_zero_and_overflow_are_mv():
    g = Grid.from_origin(0.0, 40.0, 10.0, (4, 5))
    a = np.array(
        [
            [1.0, 0.0, -2.0, np.nan, 1e308],
            [1e-300, -1e308, 3.0, 0.0, 5.0],
            [2.0, 2.0, -0.0, 1e300, 7.0],
            [1.0, 4.0, 0.5, -3.0, 1e-310],
        ]
    )
    b = np.array(
        [
            [0.0, 0.0, -0.0, 1.0, 1e-10],
            [1e300, 1e-10, 0.0, 2.0, -0.0],
            [np.nan, 4.0, 0.0, 1e-300, 0.75],
            [-0.0, 2.0, 1e308, 0.0, 1e300],
        ]
    )
    fa, fb = Field.from_numpy(a, g), Field.from_numpy(b, g)
    want = quotients(fa, fb)
    got = fused(quotients)(fa, fb)
    for w, x in zip(want, got, strict=True):
        assert np.isnan(w.values).any()  # each result has MV cells from x / 0 or overflow
        assert same(w, x), (w.values, x.values)


def boolean_inputs(p, q, x):
    both = p & q
    return (
        both | ~shift(p, 0, 1),
        p ^ q,
        ifthenelse(p, x, 1.0 - x),
        ifthenelse(both & (x > 0.0), x * 2.0, shift0(x, 1, 0)),
        ifthenelse(shift(q, -1, 0), p, ~q),
    )


def test_boolean_inputs_with_mv(maps, grid):
    a, b = maps
    rng = np.random.default_rng(5)
    p = rng.integers(0, 2, grid.shape).astype(np.uint8)
    q = rng.integers(0, 2, grid.shape).astype(np.uint8)
    p[rng.random(grid.shape) < 0.2] = 255
    q[rng.random(grid.shape) < 0.2] = 255
    fp, fq = (Field(v, grid, ml.ValueScale.BOOLEAN) for v in (p, q))
    want = boolean_inputs(fp, fq, a)
    got = fused(boolean_inputs)(fp, fq, a)
    for w, x in zip(want, got, strict=True):
        assert same(w, x), (w.values, x.values)


def test_in_place_decision_follows_the_arrays(maps):
    # whether out= overlaps an argument is remembered per set of arrays: the same out=
    # Field first apart from the arguments, then one of them, must be read before written
    a, _ = maps

    def smooth(x):
        return 0.25 * (shift0(x, 0, 1) + shift0(x, 0, -1) + shift0(x, 1, 0) + x)

    f = fused(smooth)
    o, p = Field.full(0.0, a.grid), Field.full(0.0, a.grid)
    want = a
    for k in range(4):  # o <- a, o <- o (in place), p <- o, o <- p, ...
        src, dst = [(a, o), (o, o), (o, p), (p, o)][k]
        want = smooth(want)
        f(src, out=dst)
        assert same(dst, want), k


def test_generated_steps_equal_the_step_loop(maps, grid):
    """The CPU executable runs its plan as one generated function (runtime._driver): it must
    give what the interpreted step loop gives, bit for bit: number steps between kernels,
    reductions, an eager operator, a region with halos."""

    def plan(a, b, k):
        w = windowaverage(a * k, 5 * 2.0)  # no fused form: eager
        u = shift(a * b, 1, -1) + maptotal(b) / mapmaximum(abs(a) + 1.0) * k
        return ifthenelse(u > 0.0, u, w), maptotal(u * k), mapminimum(w)

    f = fused(plan)
    for region in (None, (1, 8, 2, 10)):
        got = f(*maps, 1.5, region=region)
        exe = f._last
        assert exe._steps_fn is not None  # the generated function ran
        exe._steps_fn = None  # now the step loop through the hooks
        loop = f(*maps, 1.5, region=region)
        del exe._steps_fn  # generated again on the next call
        assert np.array_equal(got[0].values, loop[0].values, equal_nan=True)
        assert got[1] == loop[1] and got[2] == loop[2]
    eager = plan(*maps, 1.5)
    whole = f(*maps, 1.5)
    # (fused reductions sum per row, in row order: to 1e-12 of the eager sums)
    np.testing.assert_allclose(whole[0].values, eager[0].values, rtol=1e-12)
    assert whole[1] == pytest.approx(eager[1], rel=1e-12) and whole[2] == eager[2]
