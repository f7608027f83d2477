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

Active region: one region for the whole batch, per row the hull of the active samples' own
regions (:func:`~maplang.runout.region.union_spans` of their
:func:`~maplang.runout.region.wet_spans`: the wet cells grown by the scheme's margin), so one
kernel call serves all samples and a flow that follows a channel sweeps about the channel,
not its bounding box. A sample gets, in the cells between its own region and the union, what
a sweep of the whole grid gives there (dry cells stay dry); the scheme restores what its
one-sample run would have left there (the Rankine ``k`` of cells the flow has left: outside
the sample's box for ``massmov2d``, outside its spans for ``fv``), which makes every sample's
results equal to running it alone, bit for bit (tests/test_runout_batch.py).
"""

from __future__ import annotations

import numpy as np

from ..compile.batch import FieldBatch
from ..field import Field, ValueScale
from .inputs import RunoutInputError
from .region import span_mask, spans_box, union_spans
from .solver import RunoutResult, RunoutSolver

__all__ = ["STATE", "BatchRunoutSolver", "simulate_batch", "wet_boxes"]

#: the per-sample state arrays held as FieldBatches, in the order schemes take them
STATE = ("h", "mx", "my", "z", "e", "k", "erosion", "hmax", "vmax")

_CLOCK_EPS = 1e-12  # RunoutSolver.advance's tolerance on reaching a master step's target


def wet_boxes(h: np.ndarray, dom: np.ndarray, margin: int, window=None):
    """Per-sample wet box: the bounding rows and columns of the cells with ``h > 0`` on the
    domain, grown by ``margin`` cells and clipped to the grid (what
    :func:`~maplang.runout.region.wet_box` gives each sample).

    Parameters
    ----------
    h : numpy.ndarray
        Flow thickness (m), (S, rows, cols).
    dom : numpy.ndarray
        Flow domain (non-zero inside), (rows, cols).
    margin : int
        Cells added on every side.
    window : tuple of int, optional
        ``(r0, r1, c0, c1)`` half-open: look for wet cells there only (a caller that knows
        no cell outside it is wet, e.g. the last sub-step's region); default the grid.

    Returns
    -------
    boxes : numpy.ndarray
        (S, 4) int64 ``(r0, r1, c0, c1)``, inclusive (undefined where ``wet`` is false).
    wet : numpy.ndarray
        (S,) bool, the sample has a wet cell.

    Examples
    --------
    >>> import numpy as np
    >>> h = np.zeros((2, 5, 6)); h[0, 2, 3] = 1.0
    >>> boxes, wet = wet_boxes(h, np.ones((5, 6)), 1)
    >>> boxes[0].tolist(), wet.tolist()
    ([1, 3, 2, 4], [True, False])
    >>> wet_boxes(h, np.ones((5, 6)), 1, window=(1, 4, 2, 6))[0][0].tolist()
    [1, 3, 2, 4]
    """
    ny, nx = h.shape[1:]
    w0, w1, v0, v1 = window if window is not None else (0, ny, 0, nx)
    w = (h[:, w0:w1, v0:v1] > 0.0) & (dom[w0:w1, v0:v1] != 0)[None]
    rows, cols = w.any(axis=2), w.any(axis=1)
    first_r = w0 + rows.argmax(axis=1)
    last_r = w1 - 1 - rows[:, ::-1].argmax(axis=1)
    first_c = v0 + cols.argmax(axis=1)
    last_c = v1 - 1 - cols[:, ::-1].argmax(axis=1)
    boxes = np.stack(
        [
            np.maximum(first_r - margin, 0),
            np.minimum(last_r + margin, ny - 1),
            np.maximum(first_c - margin, 0),
            np.minimum(last_c + margin, nx - 1),
        ],
        axis=1,
    ).astype(np.int64)
    return boxes, rows.any(axis=1)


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
        """The samples to advance and the cells to sweep: per row, the hull of the active
        samples' own regions (:func:`~maplang.runout.region.union_spans`: each sample's
        :func:`~maplang.runout.region.wet_spans`), and each sample's wet box.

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
            ``(r0, r1, jlo, jhi)`` spans, the fused kernels' ``region=``; None when no active
            sample holds flow.
        boxes : numpy.ndarray
            (S, 4) inclusive ``(r0, r1, c0, c1)`` wet box of each sample (grown by
            ``margin``).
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
        >>> (r0, r1, jlo, jhi), boxes, act = b.active_region([True, True], 1)
        >>> (r0, r1), jlo[r0:r1].tolist(), jhi[r0:r1].tolist()
        ((0, 7), [0, 0, 0, 0, 5, 5, 5], [3, 3, 3, 0, 8, 8, 8])
        >>> boxes.tolist(), act.tolist()
        ([[0, 2, 0, 2], [4, 6, 5, 7]], [True, True])
        >>> spans_box(b.active_region([True, False], 1)[0])
        (0, 3, 0, 3)
        """
        S = self.samples
        ny, nx = self.grid.shape
        if not self.track:
            boxes = np.tile(np.array([0, ny - 1, 0, nx - 1], np.int64), (S, 1))
            act = np.asarray(active, bool)
            full = (0, ny, np.zeros(ny, np.int64), np.full(ny, nx, np.int64))
            return (full if act.any() else None), boxes, act
        # no cell outside the last region can have become wet (margin > reach)
        last = getattr(self, "last_spans", None)
        boxes, wet = wet_boxes(self.h._data, self.dom, margin, spans_box(last) if last else None)
        act = np.asarray(active, bool) & wet
        region = None
        if act.any():
            region = union_spans(self.h._data, self.k._data, self.dom, margin, act, last, dry_k)
        self.last_spans = region
        return region, boxes, act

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

    def keep_outside(self, batch, region, boxes=None, margin=None, active=None):
        """Snapshot ``batch`` on ``region`` and return a function that puts the snapshot back
        in every sample's cells outside its own region, so a sweep of the union leaves each
        sample as its one-sample run would: outside its box (``boxes``; ``massmov2d``, whose
        one-sample sweep equals its box's), or outside its wet spans grown by ``margin``
        (:func:`~maplang.runout.region.span_mask` of the state now; ``fv``, which sweeps
        those spans only).

        Parameters
        ----------
        batch : FieldBatch
            A state array of this batch (e.g. ``k``).
        region : tuple
            Half-open ``(r0, r1, c0, c1)``, or ``(r0, r1, jlo, jhi)`` spans (their box).
        boxes : numpy.ndarray, optional
            (S, 4) inclusive boxes.
        margin : int, optional
            Without ``boxes``: the scheme's margin around the wet cells.
        active : array_like of bool, optional
            Without ``boxes``: (S,) the samples the sub-step advances (the others are not
            touched).

        Returns
        -------
        callable
            ``restore()``, in place.

        Examples
        --------
        >>> import numpy as np
        >>> from maplang import Field, Grid
        >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4))
        >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
        >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
        >>> b = BatchRunoutSolver(dem, release, 0.0, None, [{"scheme": "fv"}] * 2,
        ...                       batch_schemes={"fv": None})
        >>> boxes = np.array([[0, 1, 0, 1], [0, 3, 0, 3]])
        >>> restore = b.keep_outside(b.k, (0, 4, 0, 4), boxes)
        >>> b.k._data[:] = 7.0
        >>> restore()
        >>> b.k._data[0].tolist()[0], b.k._data[0].tolist()[3], float(b.k._data[1].min())
        ([7.0, 7.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0], 7.0)
        >>> restore = b.keep_outside(b.k, (0, 4, 0, 4), margin=1, active=[True, True])
        >>> b.k._data[:] = 7.0
        >>> restore()
        >>> b.k._data[0].tolist()  # the wet cell (1, 1) grown by one cell
        [[7.0, 7.0, 7.0, 1.0], [7.0, 7.0, 7.0, 1.0], [7.0, 7.0, 7.0, 1.0], [1.0, 1.0, 1.0, 1.0]]
        """
        r0, r1, c0, c1 = region = spans_box(region)
        if boxes is not None:
            rows, cols = np.arange(r0, r1), np.arange(c0, c1)
            own = ((rows >= boxes[:, :1]) & (rows <= boxes[:, 1:2]))[:, :, None] & (
                (cols >= boxes[:, 2:3]) & (cols <= boxes[:, 3:4])
            )[:, None, :]
        else:
            own = span_mask(self.h._data, self.dom, margin, region, active)
            own |= ~np.asarray(active, bool)[:, None, None]  # untouched: nothing to put back
        window = batch._data[:, r0:r1, c0:c1]
        before = window.copy()

        def restore():
            np.copyto(window, before, where=~own)

        return restore

    def count_substep(self, go, boxes, n_limited) -> None:
        """Per-sample sub-step counters: cells swept (``active_cells``, the sample's own box)
        and cells whose outflow the positivity limiter scaled (``n_limited``).

        Parameters
        ----------
        go : array_like of bool
            (S,) samples that moved.
        boxes : numpy.ndarray
            (S, 4) inclusive boxes.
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
        >>> b.count_substep([True, False], np.array([[0, 1, 0, 2], [0, 3, 0, 3]]), [2, 5])
        >>> b.solvers[0].active_cells, b.solvers[0].n_limited
        (6, 2)
        """
        for i in np.flatnonzero(np.asarray(go, bool)):
            s = self.solvers[i]
            box = boxes[i]
            s.active_cells = int((box[1] - box[0] + 1) * (box[3] - box[2] + 1))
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
