"""Many runout simulations on one grid advanced together: a Monte Carlo batch of S samples.

:class:`BatchRunoutSolver` holds the state of S samples as :class:`~maplang.compile.batch.
FieldBatch` arrays of shape (S, rows, cols) (``h``, ``mx``, ``my``, ``z``, ``e``, ``k``,
``erosion``, ``hmax``, ``vmax``; see :class:`~maplang.runout.solver.RunoutSolver` for units).
Every sample also keeps its own :class:`~maplang.runout.solver.RunoutSolver` (``solvers[s]``)
whose state Fields are views of sample s of the batch, so the bookkeeping is the one-sample
code itself: mass balance, stopping rules, records, results and the per-master-step callback.
Only the sub-step is batched: a *batch scheme*
``substep(batch, dt_limit, active) -> (dt, outflow_m3, correction_m3, entrained_bed_m3)``
(arrays of length S) advances every ``active`` sample by one CFL sub-step of its own ``dt``
in one call of the compiled kernels (``models/runout.py`` gives ``massmov2d``'s).

Per sample, exactly as :func:`~maplang.runout.solver.simulate` does it alone: its own CFL
step ``dt_s = min(cfl dx / max(|u| + |v| + 2 sqrt(k g h)), t_target_s - t_s, dt_max)``
(a per-sample ``mapmaximum``), its own master-step target ``min(t_s + dt_report, t_end)``,
stopping rule and stop time. A sample that stopped is frozen: ``active`` is false for it, so
the kernels skip its rows (one flag test per row) and its state is not touched again.

Active region: per sample, the cells its one-sample run sweeps
(:func:`~maplang.runout.region.sample_spans`: each sample's
:func:`~maplang.runout.region.wet_spans`, the wet cells grown by the scheme's margin), passed
to the compiled sub-step as (S, rows) spans, so one kernel call serves all samples and each
sample costs what it costs alone. Every sample's results equal running it alone, bit for
bit (tests/test_runout_batch.py).
"""

from __future__ import annotations

import numpy as np

from ..compile.batch import FieldBatch
from ..field import Field, ValueScale
from .inputs import RunoutInputError
from .region import sample_spans
from .solver import RunoutResult, RunoutSolver

__all__ = ["STATE", "BatchRunoutSolver", "simulate_batch"]

#: the per-sample state arrays held as FieldBatches, in the order schemes take them
STATE = ("h", "mx", "my", "z", "e", "k", "erosion", "hmax", "vmax")

_CLOCK_EPS = 1e-12  # RunoutSolver.advance's tolerance on reaching a master step's target


def _as_list(x, n: int, name: str) -> list:
    if isinstance(x, list | tuple):
        if len(x) != n:
            raise RunoutInputError(f"{name}: {len(x)} values for a batch of {n} samples")
        return list(x)
    return [x] * n


class BatchRunoutSolver:
    """State and time stepping of S runout simulations on one grid (module docstring).

    Parameters
    ----------
    dem : Field
        DEM (m), shared by the samples.
    release : Field, numpy.ndarray or list of them
        Release thickness (m): one for all samples or one per sample.
    erodible : Field, numpy.ndarray, float or list of them
        Erodible depth (m): one for all samples or one per sample.
    outlet : Field, numpy.ndarray or None
        Open-boundary mask, shared.
    params : list of dict
        One :class:`~maplang.runout.solver.RunoutSolver` keyword dict per sample (``scheme``,
        ``rheology``, ``xi``, ``delta``, ...). All samples need the same scheme and rheology
        (the law is compiled in) and the same inputs' grid.
    schemes : dict
        One-sample sub-steps ``{name: substep(solver, dt_limit)}`` (as for RunoutSolver).
    batch_schemes : dict
        Batch sub-steps ``{name: substep(batch, dt_limit, active)}``; the samples' scheme must
        be one of them.

    Raises
    ------
    RunoutInputError
        No samples, mixed schemes or rheologies, a scheme with no batch form, or a sample's
        parameter or input that RunoutSolver refuses.

    Examples
    --------
    Two samples that differ in ``xi`` (``models/runout.py`` has the real batch scheme,
    ``massmov2d``'s; this one keeps the example free of compiling):

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
    >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
    >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
    >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
    ...     zero = np.zeros(batch.samples)
    ...     return zero, zero, zero, zero
    >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
    ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
    >>> b.samples, b.h.samples, b.values("xi").tolist()
    (2, 2, [200.0, 300.0])
    """

    def __init__(self, dem, release, erodible, outlet, params, schemes=None, batch_schemes=None):
        params = [dict(p) for p in params]
        if not params:
            raise RunoutInputError("a batch of runout simulations needs at least one sample")
        S = len(params)
        rels, eros = _as_list(release, S, "release"), _as_list(erodible, S, "erodible")
        self.solvers = [
            RunoutSolver(dem, r, e, outlet, schemes=schemes, **p)
            for r, e, p in zip(rels, eros, params, strict=True)
        ]
        first = self.solvers[0]
        scheme, rheology = first.scheme, first.p.rheology
        for s in self.solvers[1:]:
            if s.scheme != scheme or s.p.rheology != rheology:
                raise RunoutInputError(
                    "a batch of runout simulations needs one scheme and one rheology, got "
                    f"{scheme}/{rheology} and {s.scheme}/{s.p.rheology}"
                )
        available = batch_schemes or {}
        if scheme not in available:
            raise RunoutInputError(
                f"scheme {scheme!r} has no batch form (batched: {sorted(available) or 'none'});"
                " run its samples one by one"
            )
        self.substep_fn = available[scheme]
        self.scheme, self.rheology = scheme, rheology
        self.grid, self.dx = first.grid, first.dx
        self.dom, self.outlet = first.dom, first.outlet
        for s in self.solvers[1:]:  # same DEM and outlet: share one copy
            s.dom, s.outlet = first.dom, first.outlet
            if np.array_equal(s.z0, first.z0):
                s.z0 = first.z0
        # the state as FieldBatches; each sample's solver sees views of its sample
        for name in STATE:
            data = np.stack([getattr(s, name)._data for s in self.solvers])
            batch = FieldBatch(data, self.grid, ValueScale.SCALAR)
            setattr(self, name, batch)
            for i, s in enumerate(self.solvers):
                setattr(s, name, Field(data[i], self.grid, ValueScale.SCALAR))
        self.track = True  # False: every sub-step sweeps the whole grid (for checks)
        self.target = np.array([s.next_target() for s in self.solvers])

    @property
    def samples(self) -> int:
        """Number of samples S.

        Returns
        -------
        int
            The number of samples.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
        ...     zero = np.zeros(batch.samples)
        ...     return zero, zero, zero, zero
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
        ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
        >>> b.samples
        2
        """
        return len(self.solvers)

    @property
    def running(self) -> np.ndarray:
        """(S,) bool: the samples that have not stopped.

        Returns
        -------
        numpy.ndarray
            True for each sample still running.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
        ...     zero = np.zeros(batch.samples)
        ...     return zero, zero, zero, zero
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
        ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
        >>> b.running.tolist()
        [True, True]
        """
        return np.array([not s.stopped for s in self.solvers])

    def state(self) -> tuple:
        """The FieldBatches of :data:`STATE`, in that order.

        Returns
        -------
        tuple of FieldBatch
            ``h, mx, my, z, e, k, erosion, hmax, vmax``.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
        ...     zero = np.zeros(batch.samples)
        ...     return zero, zero, zero, zero
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
        ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
        >>> state = b.state()
        >>> len(state), state[0] is b.h
        (9, True)
        """
        return tuple(getattr(self, name) for name in STATE)

    def values(self, name: str) -> np.ndarray:
        """A per-sample number of the samples' :class:`~maplang.ops.shallow_flow.FlowParams`
        (``"xi"``, ``"cfl"``, ``"k_active"``, ...) as an (S,) float64 array.

        Parameters
        ----------
        name : str
            A FlowParams attribute.

        Returns
        -------
        numpy.ndarray
            Its value for each sample.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
        ...     zero = np.zeros(batch.samples)
        ...     return zero, zero, zero, zero
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
        ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
        >>> b.values("xi").tolist(), b.values("cfl").tolist()
        ([200.0, 300.0], [0.45, 0.45])
        """
        return np.array([float(getattr(s.p, name)) for s in self.solvers])

    def masks(self) -> tuple:
        """The domain and outlet masks as boolean Fields (made once, shared by the samples).

        Returns
        -------
        tuple of Field
            ``(domain, outlet)``: True inside the domain / on open-boundary cells.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv"}] * 2,
        ...                       batch_schemes={"fv": None})
        >>> dom, outlet = b.masks()
        >>> int(dom.values.sum()), int(outlet.values.sum()), b.masks()[0] is dom
        (16, 0, True)
        """
        if not hasattr(self, "_masks"):
            self._masks = (
                Field.from_numpy(self.dom != 0, like=self.grid),
                Field.from_numpy(self.outlet != 0, like=self.grid),
            )
        return self._masks

    def per_sample(self, numbers, names) -> dict:
        """Per-sample number arrays of a sub-step (made once).

        Parameters
        ----------
        numbers : callable
            ``numbers(FlowParams) -> dict`` of one sample's numbers.
        names : sequence of str
            The keys to keep.

        Returns
        -------
        dict of str to numpy.ndarray
            ``{name: (S,) float64}``.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> b = BatchRunoutSolver(dem, release, 0.0, None,
        ...                       [{"scheme": "fv", "xi": 200.0}, {"scheme": "fv", "xi": 300.0}],
        ...                       batch_schemes={"fv": None})
        >>> b.per_sample(lambda p: {"xi": p.xi, "twice": 2 * p.xi}, ["twice"])["twice"].tolist()
        [400.0, 600.0]
        """
        if not hasattr(self, "_numbers"):
            per = [numbers(s.p) for s in self.solvers]
            self._numbers = {n: np.array([q[n] for q in per], dtype=np.float64) for n in names}
        return self._numbers

    def active_region(self, active, margin: int, dry_k: bool = True):
        """The samples to advance and each sample's cells to sweep: its own
        :func:`~maplang.runout.region.wet_spans` (:func:`~maplang.runout.region.sample_spans`).

        Parameters
        ----------
        active : array_like of bool
            (S,) the samples not yet stopped.
        margin : int
            Cells added around each sample's wet cells.
        dry_k : bool, optional
            A sample's region includes the dry cells of its box with ``k != 1`` (default
            True; the ``fv`` scheme: False).

        Returns
        -------
        region : tuple or None
            ``(r0, r1, jlo, jhi)`` with (S, rows) spans, a batched ``@fused`` call's
            ``region=``; None when no active sample holds flow.
        act : numpy.ndarray
            (S,) bool: active samples that hold flow.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 80.0, 10.0, (8, 8))
        >>> dem = Field.from_numpy(np.repeat(np.arange(8.0)[::-1, None], 8, axis=1), like=g)
        >>> r1 = np.zeros((8, 8)); r1[1, 1] = 1.0
        >>> r2 = np.zeros((8, 8)); r2[5, 6] = 1.0
        >>> b = BatchRunoutSolver(dem, [r1, r2], 0.0, None, [{"scheme": "fv"}] * 2,
        ...                       batch_schemes={"fv": None})
        >>> (r0, r1, jlo, jhi), act = b.active_region([True, True], 1)
        >>> (r0, r1), jlo[:, r0:r1].tolist()
        ((0, 7), [[0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 5, 5, 5]])
        >>> jhi[:, r0:r1].tolist()
        [[3, 3, 3, 0, 0, 0, 0], [0, 0, 0, 0, 8, 8, 8]]
        >>> act.tolist(), b.active_region([True, False], 1)[0][:2]
        ([True, True], (0, 3))
        """
        S = self.samples
        ny, nx = self.grid.shape
        act = np.asarray(active, bool)
        if not self.track:
            jhi = np.repeat(np.where(act, nx, 0)[:, None], ny, axis=1).astype(np.int64)
            full = (0, ny, np.zeros((S, ny), np.int64), jhi)
            return (full if act.any() else None), act
        # a sample's wet cells lie in its last spans (one sub-step since, margin > reach)
        last = getattr(self, "last_spans", None)
        region = sample_spans(self.h._data, self.k._data, self.dom, margin, act, last, dry_k)
        self.last_spans = region
        if region is None:
            return None, np.zeros(S, bool)
        r0, r1, jlo, jhi = region
        act = act & (jhi[:, r0:r1] > jlo[:, r0:r1]).any(axis=1)
        return region, act

    def cfl_steps(self, amax, dt_limit, act):
        """Each sample's CFL step ``min(cfl dx / amax, dt_limit)`` (s).

        Parameters
        ----------
        amax : array_like
            (S,) largest wave speed of each sample (m/s).
        dt_limit : array_like
            (S,) time left to each sample's master-step target (s).
        act : array_like of bool
            (S,) samples to advance.

        Returns
        -------
        dt : numpy.ndarray
            (S,) the steps; 0 where a sample does not move.
        go : numpy.ndarray
            (S,) bool: active samples with ``amax > 0``.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> b = BatchRunoutSolver(dem, release, 0.0, None,
        ...                       [{"scheme": "fv", "cfl": 0.5}] * 3, batch_schemes={"fv": None})
        >>> dt, go = b.cfl_steps([5.0, 0.0, 1.0], np.array([2.0, 2.0, 2.0]), [True, True, True])
        >>> dt.tolist(), go.tolist()
        ([1.0, 0.0, 2.0], [True, False, True])
        """
        amax = np.asarray(amax, dtype=np.float64)
        go = np.asarray(act, bool) & (amax > 0.0)
        dt = np.zeros(self.samples)
        cfl = self.values("cfl")
        dt[go] = np.minimum(cfl[go] * self.dx / amax[go], np.asarray(dt_limit)[go])
        return dt, go

    def count_substep(self, go, region, n_limited) -> None:
        """Per-sample sub-step counters: cells swept (``active_cells``, the sample's own
        spans) and cells whose outflow the positivity limiter scaled (``n_limited``).

        Parameters
        ----------
        go : array_like of bool
            (S,) samples that moved.
        region : tuple
            ``(r0, r1, jlo, jhi)`` with (S, rows) spans (:meth:`active_region`).
        n_limited : array_like
            (S,) limited cells of this sub-step.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv"}] * 2,
        ...                       batch_schemes={"fv": None})
        >>> jlo = np.array([[0, 1, 0, 0], [0, 0, 0, 0]])
        >>> jhi = np.array([[3, 3, 0, 0], [4, 4, 0, 0]])
        >>> spans = (0, 2, jlo, jhi)
        >>> b.count_substep([True, False], spans, [2, 5])
        >>> b.solvers[0].active_cells, b.solvers[0].n_limited
        (5, 2)
        """
        _, _, jlo, jhi = region
        cells = (jhi - jlo).sum(axis=1)
        for i in np.flatnonzero(np.asarray(go, bool)):
            s = self.solvers[i]
            s.active_cells = int(cells[i])
            s.n_limited = getattr(s, "n_limited", 0) + int(n_limited[i])

    def step(self, callback=None, on_master_step=None) -> np.ndarray:
        """One batched sub-step of every running sample, then the end of the master step of
        each sample that reached its target (record, stopping rules, ``callback(solver,
        record)``, ``on_master_step(i, solver)``). Returns the (S,) steps taken (0 where a
        sample did not move: nothing flows, or it has stopped).

        Parameters
        ----------
        callback : callable, list of callables or None
            ``callback(solver, record)`` after each master step of a sample (as in
            :func:`~maplang.runout.solver.simulate`; a list: one per sample); it may set
            ``solver.stopped = True``.
        on_master_step : callable or None
            ``on_master_step(i, solver)`` after that (point series).

        Returns
        -------
        numpy.ndarray
            (S,) float64 steps (s).

        Examples
        --------
        Nothing flows: both samples jump to the end of their first master step and stop on
        the speed rule:

        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
        ...     zero = np.zeros(batch.samples)
        ...     return zero, zero, zero, zero
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
        ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
        >>> b.step().tolist(), [s.t for s in b.solvers], b.running.tolist()
        ([0.0, 0.0], [1.0, 1.0], [False, False])
        """
        act = self.running
        dt = np.zeros(self.samples)
        if act.any():
            t = np.array([s.t for s in self.solvers])
            dt_max = np.array([s.dt_max for s in self.solvers])
            dt_limit = np.minimum(self.target - t, dt_max)
            dt, out, corr, ent = self.substep_fn(self, dt_limit, act)
        for i in np.flatnonzero(act):
            s = self.solvers[i]
            if dt[i] == 0.0:  # nothing flows: the master step jumps to its target
                s.t = float(self.target[i])
            else:
                s.account(float(dt[i]), float(out[i]), float(corr[i]), float(ent[i]))
            while not s.stopped and not s.t < self.target[i] - _CLOCK_EPS:
                rec = s.end_master_step()
                if on_master_step is not None:
                    on_master_step(i, s)
                cb = callback[i] if isinstance(callback, list | tuple) else callback
                if cb is not None:
                    cb(s, rec)
                if not s.stopped:
                    self.target[i] = s.next_target()
        return dt

    def run(self, callback=None, points=None) -> list[RunoutResult]:
        """Run every sample to its stop; returns one :class:`RunoutResult` per sample, each
        what :func:`~maplang.runout.solver.simulate` returns for that sample alone.

        Parameters
        ----------
        callback : callable, list of callables or None
            ``callback(solver, record)`` after each master step of each sample (a list: one
            per sample).
        points : dict or None
            ``{name: (row, col)}`` for time series of h and ``|v|`` at every master step.

        Returns
        -------
        list of RunoutResult
            One per sample.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> def still(batch, dt_limit, active):  # a batch scheme in which nothing flows
        ...     zero = np.zeros(batch.samples)
        ...     return zero, zero, zero, zero
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv", "xi": 200.0},
        ...                       {"scheme": "fv", "xi": 300.0}], batch_schemes={"fv": still})
        >>> results = b.run(points={"P": (1, 1)})
        >>> [r.stop_reason for r in results], results[0].points["P"]  # (t, h, |v|)
        (['speed', 'speed'], [(1.0, 2.0, 0.0)])
        """
        series = [{name: [] for name in (points or {})} for _ in self.solvers]

        def sample_points(i, s):
            if points:
                sp = s.speed().values
                for name, (r, c) in points.items():
                    series[i][name].append((s.t, float(s.h.values[r, c]), float(sp[r, c])))

        for s in self.solvers:
            s.record()
        while self.running.any():
            self.step(callback, sample_points)
        out = []
        for i, s in enumerate(self.solvers):
            if not s.stop_reason:  # the callback set solver.stopped
                s.stop_reason = "callback"
            out.append(s.result(series[i]))
        return out


def simulate_batch(
    dem,
    release,
    erodible=0.0,
    params=None,
    outlet=None,
    points=None,
    callback=None,
    schemes=None,
    batch_schemes=None,
) -> list[RunoutResult]:
    """Run S runout simulations together; sample s gives what
    :func:`~maplang.runout.solver.simulate` gives with ``params[s]`` (and ``release[s]``,
    ``erodible[s]`` when lists), bit for bit.

    Parameters
    ----------
    dem : Field
        DEM (m).
    release : Field, numpy.ndarray or list of them
        Release thickness (m), shared or one per sample.
    erodible : Field, numpy.ndarray, float or list of them
        Erodible depth (m), shared or one per sample.
    params : list of dict
        One solver/flow parameter dict per sample (see :func:`~maplang.runout.solver.simulate`).
    outlet : Field, numpy.ndarray or None
        Open-boundary mask.
    points : dict or None
        ``{name: (row, col)}``.
    callback : callable or None
        ``callback(solver, record)`` after each master step of each sample.
    schemes, batch_schemes : dict or None
        One-sample and batch sub-steps (``models/runout.py`` passes massmov2d's).

    Returns
    -------
    list of RunoutResult
        One per sample, in the order of ``params``.

    Examples
    --------
    One release per sample (with a batch scheme in which nothing flows, see
    :class:`BatchRunoutSolver`):

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
    >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
    >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
    >>> def still(batch, dt_limit, active):
    ...     zero = np.zeros(batch.samples)
    ...     return zero, zero, zero, zero
    >>> results = simulate_batch(dem, [release, 2 * release], params=[{"scheme": "fv"}] * 2,
    ...                          batch_schemes={"fv": still})
    >>> [float(np.nansum(r.h_final)) for r in results]
    [2.0, 4.0]
    """
    params = params or [{}]
    return BatchRunoutSolver(dem, release, erodible, outlet, params, schemes, batch_schemes).run(
        callback, points
    )
