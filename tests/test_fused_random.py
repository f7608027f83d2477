"""Hypothesis: random expression graphs give the same result fused as eager.

Graphs mix local operators (arithmetic with domain errors, comparisons, ifthenelse on
computed and MV-holding boolean conditions, cover, cellwise max/min), shifts of inputs and
of intermediates (nested, so intermediates are recomputed at neighbour cells or
materialised), a runtime number, and map reductions. Results must be bit-identical, except
those with a reduction (per-row partial sums): 1e-12 relative. 1 and 2 threads must agree
bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import maplang as ml
from maplang import Field, Grid, fused

BIN = ("+", "-", "*", "/", "**", "max", "min", "cover")
UN = ("sqrt", "abs", "neg", "exp", "ln", "sqr", "rounddown")
CMP = ("<", "<=", ">", ">=", "==", "!=")
RED = ("maptotal", "mapmaximum", "mapminimum", "mapaverage")

leaves = st.sampled_from(["a", "b", "ka"])
offsets = st.integers(-2, 2)


def _extend(children):
    return st.one_of(
        st.tuples(st.just("bin"), st.sampled_from(BIN), children, children),
        st.tuples(st.just("un"), st.sampled_from(UN), children),
        st.tuples(st.just("shift"), st.booleans(), offsets, offsets, children),
        st.tuples(st.just("ite"), st.sampled_from(CMP), children, children, children, children),
        st.tuples(st.just("item"), children, children),
        # patterns whose MV tests the code generator drops: an upwind flux x * (y if x cmp 0
        # else z) and a guarded division (y / x if x > k else 0)
        st.tuples(st.just("flux"), st.sampled_from(CMP), children, children, children),
        st.tuples(st.just("guard"), st.booleans(), children, children),
    )


exprs = st.recursive(leaves, _extend, max_leaves=7)


def ev(e, env):
    if isinstance(e, str):
        return env["a"] * env["k"] if e == "ka" else env[e]
    kind = e[0]
    if kind == "bin":
        x, y = ev(e[2], env), ev(e[3], env)
        op = e[1]
        if op in ("max", "min"):
            return getattr(ml, op)(x, y)
        if op == "cover":
            return ml.cover(x, y)
        return {"+": x + y, "-": x - y, "*": x * y, "/": x / y}[op] if op != "**" else x**y
    if kind == "un":
        x = ev(e[2], env)
        return -x if e[1] == "neg" else getattr(ml, e[1])(x)
    if kind == "shift":
        fn = ml.shift0 if e[1] else ml.shift
        return fn(ev(e[4], env), e[2], e[3])
    if kind == "ite":
        x, y = ev(e[2], env), ev(e[3], env)
        cond = {"<": x < y, "<=": x <= y, ">": x > y, ">=": x >= y, "==": x == y, "!=": x != y}[
            e[1]
        ]
        return ml.ifthenelse(cond, ev(e[4], env), ev(e[5], env))
    if kind == "item":
        return ml.ifthenelse(env["m"], ev(e[1], env), ev(e[2], env))
    if kind == "flux":
        x = ev(e[2], env)
        cond = {"<": x < 0.0, "<=": x <= 0.0, ">": x > 0.0, ">=": x >= 0.0, "==": x == 0.0}
        cond["!="] = x != 0.0
        return x * ml.ifthenelse(cond[e[1]], ev(e[3], env), ev(e[4], env))
    if kind == "guard":
        x, y = ev(e[2], env), ev(e[3], env)
        wet = x > env["k"] if e[1] else env["k"] <= x
        return ml.ifthenelse(wet, y / x, 0.0) + ml.ifthenelse(wet, 0.0, x * y)
    raise AssertionError(kind)


def program(roots, reduced):
    def fn(a, b, m, k):
        env = {"a": a, "b": b, "m": m, "k": k}
        out = [ev(e, env) for e in roots]
        for op, e1, e2 in reduced:  # a reduction closes a stage; its number is used after
            out.append(ev(e1, env) + getattr(ml, op)(ev(e2, env)))
        return tuple(out)

    return fn


grid = Grid.from_origin(0.0, 30.0, 1.0, (6, 8))


def inputs(seed, extreme=False):
    rng = np.random.default_rng(seed)
    a = rng.normal(0.0, 2.0, grid.shape)
    b = rng.choice([0.0, 1.0, -1.0, 3.5, 700.0], grid.shape) + rng.normal(0, 0.1, grid.shape)
    if extreme:  # values whose sums, products and quotients overflow to ±inf (-> MV)
        a[rng.random(grid.shape) < 0.2] = rng.choice([1e308, -1e308, 1e-308, 0.0])
        b[rng.random(grid.shape) < 0.2] = rng.choice([1e308, -1e308, 1e-308, 0.0])
    a[rng.random(grid.shape) < 0.15] = np.nan
    b[rng.random(grid.shape) < 0.1] = np.nan
    m = rng.random(grid.shape) < 0.5
    return (
        Field.from_numpy(a, grid),
        Field.from_numpy(b, grid),
        Field.from_numpy(m, grid, mask=rng.random(grid.shape) < 0.1),
    )


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    roots=st.lists(exprs, min_size=1, max_size=3),
    reduced=st.lists(st.tuples(st.sampled_from(RED), exprs, exprs), max_size=1),
    seed=st.integers(0, 2**16),
    k=st.sampled_from([0.5, -2.0, 3.0]),
)
def test_random_graphs_fused_equal_eager(roots, reduced, seed, k):
    check_fused_equal_eager(roots, reduced, inputs(seed), k)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    roots=st.lists(exprs, min_size=1, max_size=3),
    seed=st.integers(0, 2**16),
    k=st.sampled_from([np.nan, np.inf, -np.inf, 1e308, 0.0, 1.5]),
)
def test_random_graphs_with_infinities_and_mv_numbers(roots, seed, k):
    check_fused_equal_eager(roots, [], inputs(seed, extreme=True), k)


def check_fused_equal_eager(roots, reduced, maps, k):
    a, b, m = maps
    fn = program(roots, reduced)
    want = fn(a, b, m, k)
    f = fused(fn)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = f(a, b, m, k)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = f(a, b, m, k)
    finally:
        numba.set_num_threads(old)
    for i, (g, w, g2) in enumerate(zip(one, want, two, strict=True)):
        assert g.scale is w.scale
        assert np.array_equal(g.values, g2.values, equal_nan=True)
        if i < len(roots):
            assert np.array_equal(g.values, w.values, equal_nan=True), roots[i]
        else:
            assert np.array_equal(np.isnan(g.values), np.isnan(w.values))
            np.testing.assert_allclose(g.values, w.values, rtol=1e-12, equal_nan=True)
