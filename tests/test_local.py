"""Local operators against plain NumPy references on random grids with missing values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_grid, random_scalar
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import maplang as ml
from maplang import Field, ValueScaleError


def ref(field: Field) -> np.ndarray:
    """Float copy with NaN for MV (the reference representation)."""
    out = field.to_numpy().astype(np.float64)
    out[field.mask] = np.nan
    return out


def same(result: Field, expected: np.ndarray, scale=None, rtol=1e-12):
    """Result equals the NumPy reference, NaN (MV) in the same cells."""
    if scale is not None:
        assert result.scale is ml.ValueScale(scale)
    got = ref(result)
    exp = np.asarray(expected, dtype=np.float64)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(exp))
    ok = ~np.isnan(exp)
    np.testing.assert_allclose(got[ok], exp[ok], rtol=rtol, atol=1e-300)


def np_domain(x):
    """NumPy result with non-finite values as NaN: PCRaster's 'outside the domain is MV'."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(np.isfinite(x), x, np.nan)


@pytest.fixture
def ab(rng, grid):
    return random_scalar(rng, grid), random_scalar(rng, grid)


BINARY = {
    "+": (lambda a, b: a + b, np.add),
    "-": (lambda a, b: a - b, np.subtract),
    "*": (lambda a, b: a * b, np.multiply),
    "/": (lambda a, b: a / b, np.divide),
}


@pytest.mark.parametrize("op", list(BINARY))
def test_arithmetic_field_field_and_scalars(op, ab):
    f, npf = BINARY[op]
    a, b = ab
    ra, rb = ref(a), ref(b)
    with np.errstate(all="ignore"):
        same(f(a, b), np_domain(npf(ra, rb)), "scalar")
        same(f(a, 2.5), np_domain(npf(ra, 2.5)))
        same(f(2.5, a), np_domain(npf(2.5, ra)))  # reflected operator


def test_division_by_zero_is_mv(grid):
    a = Field.from_numpy(np.ones(grid.shape), like=grid)
    z = Field.from_numpy(
        np.where(np.arange(grid.shape[1]) % 2 == 0, 0.0, 2.0)[None].repeat(grid.shape[0], 0),
        like=grid,
    )
    r = a / z
    assert r.mask[:, 0].all() and not r.mask[:, 1].any()
    assert np.all(r.values[:, 1] == 0.5)


def test_power_rules(rng, grid):
    a = random_scalar(rng, grid, low=-3, high=3)
    ra = ref(a)
    with np.errstate(all="ignore"):
        same(a**2.0, np_domain(ra**2.0))
        same(a**0.5, np_domain(np.where(ra < 0, np.nan, ra**0.5)))  # negative base, fractional
        same(2.0**a, np_domain(2.0**ra))
    zero = Field.from_numpy(np.zeros(grid.shape), like=grid)
    assert (zero**-1.0).mask.all()


def test_unary_minus_abs_and_math(rng, grid):
    a = random_scalar(rng, grid)
    ra = ref(a)
    same(-a, -ra)
    same(abs(a), np.abs(ra))
    same(ml.abs(a), np.abs(ra))
    assert ml.abs(-3) == 3 and ml.max(1, 5) == 5 and ml.min([4, 2]) == 2  # builtin fallbacks
    with np.errstate(all="ignore"):
        same(ml.sqrt(a), np.where(ra < 0, np.nan, np.sqrt(ra)))
        same(ml.sqr(a), ra * ra)
        same(ml.exp(a), np.exp(ra))
        same(ml.ln(a), np.where(ra <= 0, np.nan, np.log(ra)))
        same(ml.log10(a), np.where(ra <= 0, np.nan, np.log10(ra)))
    same(ml.rounddown(a), np.floor(ra))
    same(ml.roundup(a), np.ceil(ra))
    same(ml.roundoff(a), np.sign(ra) * np.floor(np.abs(ra) + 0.5))


def test_exp_overflow_is_mv(grid):
    a = Field.from_numpy(np.full(grid.shape, 800.0), like=grid)
    assert ml.exp(a).mask.all()


def test_trig_in_degrees_on_directional(rng, grid):
    deg = Field.from_numpy(rng.uniform(0, 360, grid.shape), like=grid, scale="directional")
    r = np.radians(deg.values)
    same(ml.sin(deg), np.sin(r), "scalar")
    same(ml.cos(deg), np.cos(r), "scalar")
    same(ml.tan(deg), np.tan(r), "scalar", rtol=1e-9)
    assert math.isclose(ml.sin(30), 0.5)
    flat = Field.full(-1.0, grid, "directional")
    assert ml.cos(flat).mask.all()  # no direction -> MV
    with pytest.raises(ValueScaleError, match="directional"):
        ml.sin(Field.from_numpy(np.zeros(grid.shape), like=grid))


def test_inverse_trig_range_and_domain(rng, grid):
    x = random_scalar(rng, grid, low=-1.5, high=1.5)
    rx = ref(x)
    with np.errstate(all="ignore"):
        same(ml.asin(x), np.degrees(np.arcsin(rx)) % 360, "directional")
        same(ml.acos(x), np.degrees(np.arccos(rx)) % 360, "directional")
    same(ml.atan(x), np.degrees(np.arctan(rx)) % 360, "directional")
    # round trip: cos(atan(s)) = 1/sqrt(1+s^2), the slope-angle idiom of landslide scripts
    s = random_scalar(rng, grid, low=0, high=3)
    same(ml.cos(ml.atan(s)), 1 / np.sqrt(1 + ref(s) ** 2), rtol=1e-12)


@pytest.mark.parametrize(
    "name,f,npf",
    [
        ("<", lambda a, b: a < b, np.less),
        ("<=", lambda a, b: a <= b, np.less_equal),
        (">", lambda a, b: a > b, np.greater),
        (">=", lambda a, b: a >= b, np.greater_equal),
        ("==", lambda a, b: a == b, np.equal),
        ("!=", lambda a, b: a != b, np.not_equal),
    ],
)
def test_comparisons_give_boolean_with_mv(name, f, npf, rng, grid):
    a = random_scalar(rng, grid, low=0, high=3)
    a = ml.roundoff(a)  # ties occur, so == and <= are exercised
    b = ml.roundoff(random_scalar(rng, grid, low=0, high=3))
    ra, rb = ref(a), ref(b)
    exp = np.where(np.isnan(ra) | np.isnan(rb), np.nan, npf(ra, rb).astype(float))
    same(f(a, b), exp, "boolean")
    exp1 = np.where(np.isnan(ra), np.nan, npf(ra, 1.0).astype(float))
    same(f(a, 1.0), exp1, "boolean")


def test_equality_on_nominal_and_ordering_rules(grid, rng):
    n = ml.nominal(ml.roundoff(random_scalar(rng, grid, low=0, high=4)))
    rn = ref(n)
    same(n == 2, np.where(np.isnan(rn), np.nan, (rn == 2).astype(float)), "boolean")
    with pytest.raises(ValueScaleError, match="nominal"):
        n < 2  # noqa: B015 - ordering is not defined on nominal (PCRaster)
    o = ml.ordinal(n)
    same(o < 2, np.where(np.isnan(rn), np.nan, (rn < 2).astype(float)), "boolean")


def _bools(rng, grid, mv_fraction=0.1):
    a = rng.integers(0, 2, grid.shape).astype(float)
    a[rng.random(grid.shape) < mv_fraction] = np.nan
    return Field.from_numpy(a, like=grid, scale="boolean")


@pytest.mark.parametrize(
    "f,npf",
    [
        (ml.pcrand, np.logical_and),
        (ml.pcror, np.logical_or),
        (ml.pcrxor, np.logical_xor),
        (lambda a, b: a & b, np.logical_and),
        (lambda a, b: a | b, np.logical_or),
        (lambda a, b: a ^ b, np.logical_xor),
    ],
)
def test_logic(f, npf, rng, grid):
    a, b = _bools(rng, grid), _bools(rng, grid)
    ra, rb = ref(a), ref(b)
    exp = np.where(np.isnan(ra) | np.isnan(rb), np.nan, npf(ra == 1, rb == 1).astype(float))
    same(f(a, b), exp, "boolean")


def test_not(rng, grid):
    a = _bools(rng, grid)
    ra = ref(a)
    exp = np.where(np.isnan(ra), np.nan, 1 - ra)
    same(~a, exp, "boolean")
    same(ml.pcrnot(a), exp, "boolean")


def test_logic_rejects_scalar(ab):
    with pytest.raises(ValueScaleError, match="boolean"):
        ml.pcrand(ab[0], ab[1])


def test_cellwise_max_min_of_several(rng, grid):
    a, b, c = (random_scalar(rng, grid) for _ in range(3))
    st_ = np.stack([ref(a), ref(b), ref(c)])
    with np.errstate(all="ignore"):
        same(ml.max(a, b, c), np.max(st_, axis=0))  # NaN propagates like MV
        same(ml.min(a, b, c), np.min(st_, axis=0))
        same(ml.max(a, 0.0), np.maximum(ref(a), 0.0))


def test_ifthen_ifthenelse_cover_defined(rng, grid):
    a, b = random_scalar(rng, grid), random_scalar(rng, grid)
    cond = _bools(rng, grid)
    ra, rb, rc = ref(a), ref(b), ref(cond)
    same(ml.ifthen(cond, a), np.where(rc == 1, ra, np.nan))
    same(ml.ifthenelse(cond, a, b), np.where(np.isnan(rc), np.nan, np.where(rc == 1, ra, rb)))
    same(ml.ifthenelse(cond, a, 0.0), np.where(np.isnan(rc), np.nan, np.where(rc == 1, ra, 0.0)))
    same(ml.cover(a, b), np.where(np.isnan(ra), rb, ra))
    same(ml.cover(a, b, -1.0), np.where(np.isnan(ra), np.where(np.isnan(rb), -1.0, rb), ra))
    d = ml.defined(a)
    assert d.scale is ml.ValueScale.BOOLEAN and not d.mask.any()
    np.testing.assert_array_equal(d.values, (~np.isnan(ra)).astype(np.uint8))
    with pytest.raises(ValueScaleError, match="condition"):
        ml.ifthen(a, b)
    with pytest.raises(ValueScaleError):
        ml.ifthenelse(cond, a, ml.nominal(a))


def test_conversions(rng, grid):
    a = random_scalar(rng, grid, low=-5, high=5)
    ra = ref(a)
    same(ml.nominal(a), np.trunc(ra), "nominal")
    same(ml.ordinal(a), np.trunc(ra), "ordinal")
    same(ml.boolean(a), np.where(np.isnan(ra), np.nan, (ra != 0).astype(float)), "boolean")
    same(ml.scalar(ml.nominal(a)), np.trunc(ra), "scalar")
    same(ml.directional(a), np.where(np.isnan(ra), np.nan, ra % 360), "directional")
    codes = Field.from_numpy(rng.integers(0, 12, grid.shape), like=grid)
    rcodes = ref(codes)
    same(ml.ldd(codes), np.where((rcodes >= 1) & (rcodes <= 9), rcodes, np.nan), "ldd")


def test_scale_mix_errors_name_both_scales(rng, grid):
    a = random_scalar(rng, grid)
    n = ml.nominal(a)
    with pytest.raises(ValueScaleError, match="nominal"):
        a + n
    with pytest.raises(ValueScaleError, match="scalar"):
        n + a
    with pytest.raises(ValueScaleError, match=r"\+"):
        n + 1


def test_grid_mismatch_names_both_grids(rng):
    g1, g2 = make_grid((5, 6)), make_grid((5, 6), cellsize=20.0)
    a, b = random_scalar(rng, g1), random_scalar(rng, g2)
    with pytest.raises(ml.GridMismatchError) as err:
        a + b
    assert "cell 10x10" in str(err.value) and "cell 20x20" in str(err.value)
    g3 = make_grid((5, 6), crs="EPSG:32632")
    with pytest.raises(ml.GridMismatchError, match="different grids"):
        a * random_scalar(rng, g3)


def test_field_truth_value_is_an_error(rng, grid):
    a = random_scalar(rng, grid)
    with pytest.raises(TypeError, match="ambiguous"):
        if a > 0:
            pass


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, (4, 5), elements=st.one_of(finite, st.just(np.nan))),
    arrays(np.float64, (4, 5), elements=st.one_of(finite, st.just(np.nan))),
)
def test_mv_propagates_through_every_binary_operator(x, y):
    g = make_grid((4, 5))
    a, b = Field.from_numpy(x, like=g), Field.from_numpy(y, like=g)
    either = np.isnan(x) | np.isnan(y)
    for r in (a + b, a - b, a * b, a / b, a**b, a < b, a == b, ml.max(a, b), ml.min(a, b)):
        assert r.mask[either].all()
    # where both are defined, + - * are never MV (no overflow at these magnitudes)
    for r in (a + b, a - b, a * b):
        assert not r.mask[~either].any()


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (3, 4), elements=st.one_of(finite, st.just(np.nan))))
def test_cover_removes_all_mv_and_keeps_values(x):
    g = make_grid((3, 4))
    a = Field.from_numpy(x, like=g)
    c = ml.cover(a, 0.0)
    assert not c.mask.any()
    np.testing.assert_array_equal(c.values[~np.isnan(x)], x[~np.isnan(x)])
