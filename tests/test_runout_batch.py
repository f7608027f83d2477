"""Batched runout (maplang.runout.batch_solver + models/runout.py's batch sub-steps of both
schemes): every sample of a batch equals its one-sample simulate() bit for bit -- maps, time,
sub-steps, mass-balance records, stop reason, point series -- with per-sample xi, delta, rho
and erodible depth, samples stopping at different times (frozen afterwards), and each sample
swept on its own region: the Rankine k it left beyond that region stays where another
sample's flow is."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_script

from maplang import Field, Grid
from maplang.runout import RunoutInputError, RunoutSolver
from maplang.runout.batch_solver import BatchRunoutSolver
from maplang.runout.region import sample_spans, wet_box, wet_spans

runout = load_script("models/runout.py")

OUTPUTS = ("h_max", "v_max", "h_final", "deposit", "erosion", "dem_final", "dod")


def slope_case(ny=10, nx=24, dx=5.0):
    """A V-shaped valley: 35 deg (0.7) down to x = 70 m, then nearly flat; 2 m release."""
    g = Grid.from_origin(0.0, ny * dx, dx, (ny, nx), crs=None)
    x, y = np.arange(nx) * dx, np.arange(ny) * dx
    bed = np.where(x < 70, 60 - 0.7 * x, 11 - 0.05 * (x - 70))
    dem = Field.from_numpy(np.add.outer(0.3 * np.abs(y - y.mean()), bed), like=g)
    rel = np.zeros((ny, nx))
    rel[3:7, 2:6] = 2.0
    ero = np.zeros((ny, nx))
    ero[3:7, 6:14] = 0.5
    return dem, rel, ero


BASE = dict(
    scheme="massmov2d",
    rheology="voellmy",
    phi_int=35.0,
    t_end=40.0,
    dt_report=1.0,
    stop_speed=0.05,
    stop_energy=0.05,
)
SAMPLES = [  # xi, delta, rho, erodible factor: the third stops early by the energy rule
    (250.0, 30.0, 2000.0, 1.0),
    (400.0, 24.0, 1800.0, 2.0),
    (150.0, 38.0, 2100.0, 0.5),
    (300.0, 33.0, 2000.0, 1.0),
]


def assert_same_result(a, b):
    for name in OUTPUTS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert (a.t, a.n_substeps, a.stop_reason) == (b.t, b.n_substeps, b.stop_reason)
    assert a.mass_balance == b.mass_balance  # every master step's record, exactly
    assert a.points == b.points


@pytest.mark.parametrize("scheme", ["massmov2d", "fv"])
def test_each_sample_equals_its_single_run(scheme):
    dem, rel, ero = slope_case()
    params = [dict(BASE, scheme=scheme, xi=xi, delta=d, rho=rho) for xi, d, rho, _ in SAMPLES]
    eros = [ero * f for *_, f in SAMPLES]
    points = {"P": (5, 10), "Q": (4, 20)}
    singles = [
        runout.simulate(dem, rel, e, p, points=points) for p, e in zip(params, eros, strict=True)
    ]
    batch = runout.simulate_batch(dem, rel, eros, params, points=points)
    for a, b in zip(singles, batch, strict=True):
        assert_same_result(a, b)
    reasons = [r.stop_reason for r in singles]
    assert "energy" in reasons and "t_end" in reasons  # stop times differ within the batch
    assert len({r.n_substeps for r in singles}) == len(singles)  # so do the CFL steps
    assert max(r.erosion[np.isfinite(r.erosion)].max() for r in singles) > 0.0  # entrainment


@pytest.mark.parametrize("scheme", ["massmov2d", "fv"])
def test_callback_stops_one_sample_and_it_stays_frozen(scheme):
    dem, rel, ero = slope_case()
    params = [dict(BASE, scheme=scheme, xi=xi, delta=d, rho=rho) for xi, d, rho, _ in SAMPLES[:2]]

    def stop_at_5s(solver, rec):
        if solver.t >= 5.0:
            solver.stopped = True

    single = runout.simulate(dem, rel, ero, params[0], callback=stop_at_5s)
    b = BatchRunoutSolver(dem, rel, ero, None, params, runout.SCHEMES, runout.BATCH_SCHEMES)
    res = b.run([stop_at_5s, None])
    assert_same_result(single, res[0])
    assert res[0].stop_reason == "callback" and res[0].t == 5.0
    assert res[1].t > 5.0  # the other sample went on ...
    assert_same_result(runout.simulate(dem, rel, ero, params[1]), res[1])  # ... as if alone


def test_a_massmov2d_sample_keeps_the_k_beyond_its_own_region():
    """Sample 0 is wet in the west, sample 1 in the east. Cells of sample 0 beyond its own
    region hold a k the flow left there (not 1): one batched sub-step must leave them as
    sample 0's own sub-step does (a sweep of the union of the regions would reset them to
    1)."""
    dem, rel, ero = slope_case(ny=10, nx=30)
    east = np.zeros_like(rel)
    east[3:7, 20:24] = 2.0
    p = dict(BASE, xi=250.0, delta=30.0)
    b = BatchRunoutSolver(dem, [rel, east], ero, None, [p, p], runout.SCHEMES, runout.BATCH_SCHEMES)
    alone = RunoutSolver(dem, rel, ero, None, schemes=runout.SCHEMES, **p)
    stale = np.zeros(rel.shape, bool)
    stale[2:8, 16:28] = True  # beyond sample 0's box (columns 0..9), inside sample 1's
    assert wet_box(rel, runout.MARGIN)[3] < 16
    for k in (b.k._data[0], alone.k._data):
        k[stale] = 1.25
    dt_limit = np.array([0.5, 0.5])
    dt, *_ = runout.massmov2d_batch_substep(b, dt_limit, np.array([True, True]))
    dt0, *_ = runout.massmov2d_substep(alone, 0.5)
    assert dt[0] == dt0 > 0.0 and dt[1] > 0.0
    for name in ("h", "mx", "my", "z", "e", "k", "erosion", "hmax", "vmax"):
        assert np.array_equal(getattr(b, name).sample(0).values, getattr(alone, name).values), name
    assert np.all(b.k.sample(0).values[stale] == 1.25)


def test_an_fv_sample_keeps_the_k_beyond_its_own_spans():
    """fv sweeps a sample's wet spans only and leaves k in dry cells beyond them (a k != 1
    the flow left there): a batched sub-step, sample 1 wet there, must leave them too."""
    dem, rel, ero = slope_case(ny=10, nx=30)
    east = np.zeros_like(rel)
    east[3:7, 20:24] = 2.0
    p = dict(BASE, scheme="fv", xi=250.0, delta=30.0)
    b = BatchRunoutSolver(dem, [rel, east], ero, None, [p, p], runout.SCHEMES, runout.BATCH_SCHEMES)
    alone = RunoutSolver(dem, rel, ero, None, schemes=runout.SCHEMES, **p)
    stale = np.zeros(rel.shape, bool)
    stale[0:10, 8:28] = True  # beyond sample 0's spans (columns 1..6), partly in sample 1's
    for k in (b.k._data[0], alone.k._data):
        k[stale] = 1.25
    dt, *_ = runout.fv_batch_substep(b, np.array([0.5, 0.5]), np.array([True, True]))
    dt0, *_ = runout.fv_substep(alone, 0.5)
    assert dt[0] == dt0 > 0.0 and dt[1] > 0.0
    for name in ("h", "mx", "my", "z", "e", "k", "erosion", "hmax", "vmax"):
        assert np.array_equal(getattr(b, name).sample(0).values, getattr(alone, name).values), name
    assert np.all(b.k.sample(0).values[stale] == 1.25)
    assert not np.all(b.k.sample(1).values[stale] == 1.25)  # sample 1's own sweep moved them


@pytest.mark.parametrize("dry_k", [True, False])
def test_sample_spans_are_each_samples_wet_spans(dry_k):
    """Each sample's spans are its one-sample wet_spans, also when searched within the last
    call's spans; a sample that is not active, or dry, gets none."""
    rng = np.random.default_rng(3)
    h = np.where(rng.random((5, 9, 11)) < 0.05, 1.0, 0.0)
    h[2] = 0.0
    k = np.where(rng.random(h.shape) < 0.1, 1.3, 1.0)
    dom = np.ones((9, 11), np.uint8)
    dom[0, :] = 0
    active = np.array([True, True, True, False, True])
    got = sample_spans(h, k, dom, 2, active, dry_k=dry_k)
    again = sample_spans(h, k, dom, 2, active, within=got, dry_k=dry_k)
    for r0, r1, jlo, jhi in (got, again):
        for s in range(5):
            want = wet_spans(h[s], k[s], dom, 2, dry_k=dry_k)
            if want is None or not active[s]:
                assert not (jhi[s] > jlo[s]).any()
                continue
            assert r0 <= want[0] and want[1] <= r1
            assert np.array_equal(jlo[s], want[2]) and np.array_equal(jhi[s], want[3])


def test_batch_refuses_mixed_rheologies_and_schemes():
    dem, rel, ero = slope_case()
    with pytest.raises(RunoutInputError, match="one scheme and one rheology"):
        BatchRunoutSolver(
            dem,
            rel,
            ero,
            None,
            [dict(BASE), dict(BASE, rheology="coulomb")],
            runout.SCHEMES,
            runout.BATCH_SCHEMES,
        )
    with pytest.raises(RunoutInputError, match="one scheme and one rheology"):
        BatchRunoutSolver(
            dem,
            rel,
            ero,
            None,
            [dict(BASE), dict(BASE, scheme="fv")],
            runout.SCHEMES,
            runout.BATCH_SCHEMES,
        )
    with pytest.raises(RunoutInputError, match="release: 1 values for a batch of 2"):
        BatchRunoutSolver(dem, [rel], ero, None, [BASE, BASE], runout.SCHEMES)


def test_finite_promise_is_checked_once_per_solver():
    """The sub-step runs in the finite mode (no MV tests in its kernels): a NaN or an
    infinity in a state array (here a dry cell's bed and a sample's erodible depth) is refused
    at a solver's first sub-step with the argument and the cell named, not computed with."""
    from maplang.compile.finite import MissingValueError

    dem, rel, ero = slope_case()
    p = dict(BASE, xi=250.0, delta=30.0)
    alone = RunoutSolver(dem, rel, ero, None, schemes=runout.SCHEMES, **p)
    alone.z._data[1, 2] = np.nan
    with pytest.raises(MissingValueError, match=r"argument z holds NaN at row 1, col 2"):
        runout.massmov2d_substep(alone, 0.5)
    b = BatchRunoutSolver(dem, [rel, rel], ero, None, [p, p], runout.SCHEMES, runout.BATCH_SCHEMES)
    b.e._data[1, 3, 4] = np.inf
    with pytest.raises(MissingValueError, match=r"argument e holds inf at sample 1, row 3, col 4"):
        runout.massmov2d_batch_substep(b, np.array([0.5, 0.5]), np.array([True, True]))
    ok = RunoutSolver(dem, rel, ero, None, schemes=runout.SCHEMES, **p)
    assert runout.massmov2d_substep(ok, 0.5)[0] > 0.0
