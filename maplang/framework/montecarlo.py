"""Monte Carlo runs: PCRaster's MonteCarloModel/MonteCarloFramework, with Latin-hypercube
sampling of uncertain parameters, executors, streaming aggregates and resume.

Order of a run: ``premcloop()`` once (in the parent process), then for every sample
``s = 1..n`` a fresh copy of the model as ``premcloop`` left it gets the sample's parameter
values and runs ``initial()`` (and the time loop of ``dynamic()`` for a dynamic model), then
``postmcloop()`` once, with the aggregates of every collected variable available through
``self.stats(name)``.

Inside a sample::

    self.collect(field, "hmax", thresholds=[0.1, 1.0], percentiles=[5, 50, 95], range=(0, 20))
    self.record(volume=v, runout=r)              # scalars -> OUT/samples.csv

``collect`` keeps the last Field given for a name in the sample; when the sample ends it is
folded into a :class:`~maplang.framework.aggregation.FieldStats` in the parent (mean,
variance, min, max, and what the keywords ask for). After the samples the framework writes
every aggregate map (``OUT/hmax_mean.tif``, ``hmax_std``, ``hmax_var``, ``hmax_min``,
``hmax_max``, ``hmax_p_gt_0.1``, ``hmax_pct_50``, ...; ``<name>_prob`` for a boolean variable)
unless the model sets ``report_aggregates = False``, then calls ``postmcloop()``.

Reproducibility: the parameter design is drawn once from ``seed``; sample ``s`` also gets
``self.rng = numpy.random.default_rng([seed, s])`` and Python's ``random`` and NumPy's legacy
global generator are seeded from ``(seed, s)``, so a sample computes the same numbers whatever
process runs it. Results are folded in sample order, hence bit-identical across executors.
(With a threaded Dask cluster, ``processes=False``, samples share the global generators;
use ``self.rng`` there.)

Failures: an exception in a sample is reported on stderr with the sample number and its
parameters. ``on_error="stop"`` (default) lets running samples finish, keeps what finished
for ``--resume``, and raises :class:`SampleError`; ``on_error="continue"`` records the sample
as ``failed`` in ``samples.csv`` (aggregates then hold the other samples) and goes on. Either
way a failed sample is never silently dropped.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import pickle
import random
import shutil
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ..errors import InputError, ResumeError
from ..field import Field, ValueScale
from ..grid import Grid
from ..io import default_crs
from .aggregation import FieldStats, StatsConfig, as_float_array
from .base import FrameworkError, ModelBase, context, run_pass
from .dynamic import DynamicFramework, DynamicModel
from .executors import make_executor
from .parameters import parameters_of, resolved_values
from .resume import RunState, SampleResult, atomic_write_text
from .sampling import distribution_from_spec, sample_parameters
from .static import StaticFramework, StaticModel
from .table import SampleTable

__all__ = [
    "MonteCarloModel",
    "MonteCarloFramework",
    "SampleError",
    "run_sample",
    "run_batch",
    "choose_batch",
]

ON_ERROR = ("stop", "continue")


class SampleError(RuntimeError):
    """A Monte Carlo sample raised; the message names the sample and its parameters.

    Parameters
    ----------
    message : str
        What failed, naming the sample.
    sample : int or None
        The sample number.
    params : dict or None
        The sample's uncertain parameter values.
    input_error : bool
        The sample failed on a bad input (an InputError), not a bug: the CLI exits 2.

    Examples
    --------
    >>> e = SampleError("sample 3 failed", sample=3, params={"xi": 1.0})
    >>> e.sample, e.params, e.input_error
    (3, {'xi': 1.0}, False)
    """

    def __init__(self, message, sample=None, params=None, input_error=False):
        super().__init__(message)
        self.sample = sample
        self.params = params or {}
        #: the sample failed on a bad input (an InputError), not a bug: the CLI exits 2
        self.input_error = input_error


class MonteCarloModel(ModelBase):
    """Mix-in for Monte Carlo runs: ``class M(DynamicModel, MonteCarloModel)``.

    Hooks: ``premcloop()`` (once, before the samples: read deterministic inputs here),
    ``postmcloop()`` (once, after them). ``default_samples``: number of samples when
    ``--samples`` is not given. ``report_aggregates``: write every aggregate map after the
    samples (default True). In a sample, ``collect(field, name, ...)`` keeps a Field for the
    per-cell aggregates and ``record(**numbers)`` adds numbers to ``samples.csv``; in
    ``postmcloop()``, ``stats(name)`` gives the aggregates.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from maplang import Field, Grid, MonteCarloFramework, MonteCarloModel, Normal, Parameter
    >>> from maplang import StaticFramework, StaticModel
    >>> class Depth(StaticModel, MonteCarloModel):
    ...     d = Parameter(2.0, dist=Normal(2.0, 0.5))
    ...     def initial(self):
    ...         grid = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
    ...         self.collect(Field.full(self.d, grid), "d", thresholds=[2.5])
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> fw = MonteCarloFramework(StaticFramework(Depth(), out=out), 200, quiet=True)
    >>> fw.run()
    0
    >>> from maplang import readmap
    >>> p = float(readmap(out / "d_p_gt_2.5.tif").values[0, 0])  # P(d > 2.5) = 1 - Phi(1)
    >>> abs(p - 0.1587) < 0.01
    True
    """

    default_samples: int | None = None
    report_aggregates = True
    batch_capable = False

    def batch_bytes_per_sample(self) -> int | None:
        """Memory one sample of a batch needs, in bytes (override in a batch-capable model).

        Called after ``premcloop``; the framework sizes the default ``--batch`` from it and
        refuses a batch that would not fit. None: unknown.

        Returns
        -------
        int or None
            Bytes per sample, or None (the default).

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> M().batch_bytes_per_sample() is None
        True
        """
        return None

    def premcloop(self):
        """Before the samples, once (override): read deterministic inputs here.

        Returns
        -------
        None

        Examples
        --------
        See :meth:`stats`.
        """

    def postmcloop(self):
        """After the samples, once (override); ``self.stats(name)`` holds the aggregates.

        Returns
        -------
        None

        Examples
        --------
        See :meth:`stats`.
        """

    # -- PCRaster's queries --------------------------------------------------------------------
    def nrSamples(self) -> int:
        """The number of samples of the run (PCRaster's ``nrSamples()``).

        Returns
        -------
        int
            0 outside a Monte Carlo run.

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> M().nrSamples()
        0
        """
        return context(self).nr_samples

    def currentSampleNumber(self) -> int:
        """The running sample's number, 1..nrSamples().

        Returns
        -------
        int

        Raises
        ------
        FrameworkError
            Called outside a sample.

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> M().currentSampleNumber()
        Traceback (most recent call last):
        ...
        maplang.errors.FrameworkError: currentSampleNumber() called outside a sample
        """
        ctx = context(self)
        if ctx.sample is None:
            raise FrameworkError("currentSampleNumber() called outside a sample")
        return ctx.sample

    def sampleNumbers(self) -> range:
        """The numbers of the run's samples, ``1 .. nrSamples()`` (PCRaster's ``sampleNumbers()``).

        Returns
        -------
        range

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> list(M().sampleNumbers())  # outside a run
        []
        """
        ctx = context(self)
        return range(ctx.first_sample, ctx.first_sample + ctx.nr_samples)

    def batchSamples(self) -> list[int] | None:
        """Numbers of the samples the running batch advances together (batch-capable models
        under ``--batch``), else None.

        Returns
        -------
        list of int or None

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> M().batchSamples() is None
        True
        """
        return context(self).batch

    def batchRngs(self) -> list[np.random.Generator]:
        """One generator per sample of the running batch, ``default_rng([seed, sample])``.

        Returns
        -------
        list of numpy.random.Generator
            In sample order; outside a batch ``[self.rng]``.

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> len(M().batchRngs())
        1
        """
        ctx = context(self)
        if ctx.batch is None:
            return [self.rng]
        return [np.random.default_rng([ctx.seed, s]) for s in ctx.batch]

    def readDeterministic(self, name) -> Field:
        """Read a map from the current directory, never the sample folder (PCRaster's name).

        Parameters
        ----------
        name : str or Path
            Raster file name (relative to the current directory, or absolute).

        Returns
        -------
        Field

        Raises
        ------
        FileNotFoundError
            No such file.
        InputError
            The file is not a readable raster (see :meth:`readmap`).

        Examples
        --------
        >>> import pathlib, tempfile
        >>> from maplang import Field, Grid, StaticModel, report
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> z = pathlib.Path(tempfile.mkdtemp()) / "z.tif"
        >>> _ = report(Field.full(3.0, Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")), z)
        >>> float(M().readDeterministic(z).values[0, 0])
        3.0
        """
        return self._read(name, deterministic=True, what="readDeterministic")

    # -- maplang's sample API ------------------------------------------------------------------
    @property
    def rng(self) -> np.random.Generator:
        """This sample's random generator, ``default_rng([seed, sample])``.

        The same sample gets the same stream whatever executor runs it.

        Returns
        -------
        numpy.random.Generator

        Raises
        ------
        FrameworkError
            In a batch (use :meth:`batchRngs`).

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> m = M()
        >>> m.rng is m.rng  # one generator for the sample
        True
        """
        ctx = context(self)
        if ctx.batch is not None:
            raise FrameworkError(
                "self.rng is one sample's generator; in a batch use self.batchRngs()"
            )
        if ctx.rng is None:
            ctx.rng = np.random.default_rng([ctx.seed, ctx.sample or 0])
        return ctx.rng

    def sampleParameters(self) -> dict:
        """The uncertain parameters' values in this sample (name -> value).

        Returns
        -------
        dict
            A copy; empty outside a sample.

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> M().sampleParameters()
        {}
        """
        return dict(context(self).sample_params)

    def collect(
        self, field, name, *, thresholds=(), bins=None, percentiles=(), range=None, nbins=100
    ) -> None:
        """Keep ``field`` as this sample's value of variable ``name`` for the aggregates.

        Call it any time in the sample; the last Field given for ``name`` counts. Every
        sample must give the same keywords. Outside a Monte Carlo sample it does nothing.
        After the samples, ``stats(name)`` holds the per-cell aggregates (see
        :class:`~maplang.framework.aggregation.FieldStats`) and, unless ``report_aggregates``
        is False, they are written as ``OUT/<name>_mean.tif``, ``<name>_p_gt_<t>.tif``, ...

        Parameters
        ----------
        field : Field or sequence of Field
            This sample's value. In a batch (:meth:`batchSamples`) a sequence with one Field
            per sample of the batch, or one Field that holds for all of them.
        name : str
            Variable name (used in output file names).
        thresholds : sequence of float
            Values t for exceedance maps P(X > t).
        bins : sequence of float, optional
            Class edges for class probabilities P(e_j <= X < e_j+1).
        percentiles : sequence of float
            Percentiles (0..100) to map, from a per-cell histogram.
        range : tuple of float, optional
            ``(lo, hi)`` of the percentile histogram (needed with ``percentiles``).
        nbins : int
            Number of histogram bins in ``range``.

        Returns
        -------
        None

        Raises
        ------
        TypeError
            ``field`` is not a Field (or a batch's sequence of the wrong length).

        Examples
        --------
        See :meth:`stats`.
        """
        ctx = context(self)
        fields = list(field) if isinstance(field, list | tuple) else [field]
        for f in fields:
            if not isinstance(f, Field):
                raise TypeError(f"collect({name!r}): expected a Field, got {type(f).__name__}")
        if ctx.batch is None and len(fields) != 1:
            raise TypeError(f"collect({name!r}): expected one Field outside a batch")
        if ctx.batch is not None and len(fields) not in (1, len(ctx.batch)):
            raise TypeError(
                f"collect({name!r}): got {len(fields)} Fields for a batch of {len(ctx.batch)}"
            )
        cfg = StatsConfig(str(name), thresholds, bins, percentiles, range, nbins)
        if ctx.in_mc and (ctx.sample is not None or ctx.batch is not None):
            ctx.collected[str(name)] = (field if ctx.batch is None else fields, cfg)

    def record(self, **scalars) -> None:
        """Record numbers of this sample (``self.record(volume=v)``) in ``OUT/samples.csv``.

        One row per sample, one column per keyword, beside the sample's parameter values.

        Parameters
        ----------
        **scalars : float
            ``name=value``. In a batch each value is a number for all samples or a sequence
            with one per sample.

        Returns
        -------
        None

        Raises
        ------
        TypeError
            A value is not a number (or a batch's sequence of the wrong length).

        Examples
        --------
        See :meth:`stats`.
        """
        ctx = context(self)
        for k, v in scalars.items():
            if ctx.batch is not None and np.ndim(v) == 1:
                if len(v) != len(ctx.batch):
                    raise TypeError(
                        f"record({k}=...): {len(v)} values for a batch of {len(ctx.batch)}"
                    )
                ctx.scalars[k] = [float(x) for x in v]
                continue
            try:
                ctx.scalars[k] = float(v)
            except (TypeError, ValueError):
                raise TypeError(f"record({k}=...): expected a number, got {v!r}") from None

    def stats(self, name) -> FieldStats:
        """Aggregates of collected variable ``name``, in ``postmcloop()``.

        Parameters
        ----------
        name : str
            A variable given to :meth:`collect`.

        Returns
        -------
        FieldStats
            Per-cell count, mean, variance, exceedance, ... over the samples.

        Raises
        ------
        KeyError
            ``name`` was not collected (the message lists what was).

        Examples
        --------
        >>> import csv, tempfile, pathlib
        >>> from maplang import Field, Grid, MonteCarloFramework, Normal, Parameter, StaticModel
        >>> class Depth(StaticModel, MonteCarloModel):
        ...     d = Parameter(2.0, dist=Normal(2.0, 0.5))
        ...     def premcloop(self):
        ...         self.grid = Grid.from_origin(0, 10, 10, (1, 2), crs="EPSG:32643")
        ...     def initial(self):
        ...         self.collect(Field.full(self.d, self.grid), "d", thresholds=[2.5])
        ...         self.record(twice=2 * self.d)
        ...     def postmcloop(self):
        ...         self.mean = float(self.stats("d").mean().values[0, 0])
        >>> out = pathlib.Path(tempfile.mkdtemp())
        >>> model = Depth()
        >>> MonteCarloFramework(model, 100, out=out, quiet=True).run()
        0
        >>> abs(model.mean - 2.0) < 0.01  # a Latin hypercube matches the mean closely
        True
        >>> rows = list(csv.DictReader(open(out / "samples.csv")))
        >>> len(rows), float(rows[0]["twice"]) == 2 * float(rows[0]["d"])
        (100, True)
        """
        ctx = context(self)
        if name not in ctx.stats:
            known = ", ".join(ctx.stats) or "none"
            raise KeyError(f"stats({name!r}): no such collected variable; collected: {known}")
        return ctx.stats[name]


# ---------------------------------------------------------------------------------------------
# worker side
# ---------------------------------------------------------------------------------------------
def _ensure_module(loader):
    if loader is None:
        return
    name, path, folder = loader
    if name in sys.modules:
        return
    if folder and folder not in sys.path:
        sys.path.insert(0, folder)
    try:
        importlib.import_module(name)
        return
    except ImportError:
        if not path:
            raise
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)


def _grid_meta(grid: Grid) -> dict:
    return {
        "shape": list(grid.shape),
        "transform": list(grid.transform)[:6],
        "crs": grid.crs.to_wkt() if grid.crs is not None else None,
    }


def _seed_globals(seed: int, sample: int) -> None:
    ss = np.random.SeedSequence([seed, sample])
    state = ss.generate_state(2)
    random.seed(int(state[0]) << 32 | int(state[1]))
    np.random.seed(int(state[0]))  # noqa: NPY002 - PCRaster-style scripts use the global RNG


def _unpack(payload):
    import numba

    loader, model_bytes, spec = payload
    numba.set_num_threads(1)
    _ensure_module(loader)
    return pickle.loads(model_bytes), spec


def _collected_arrays(ctx, k=None) -> dict:
    fields = {}
    for name, (f, cfg) in ctx.collected.items():
        if k is not None:
            f = f[k] if len(f) > 1 else f[0]
        fields[name] = (
            as_float_array(f).reshape(f.grid.shape),
            f.scale.value,
            _grid_meta(f.grid),
            cfg.as_dict(),
        )
    return fields


def _failed_result(sample, params, exc, seconds) -> SampleResult:
    return SampleResult(
        sample,
        dict(params),
        "failed",
        error=f"{type(exc).__name__}: {exc}",
        traceback=traceback.format_exc(),
        seconds=seconds,
        input_error=isinstance(exc, InputError | OSError),
    )


def run_sample(payload, sample: int, params: dict) -> SampleResult:
    """Run sample ``sample`` of a Monte Carlo (in whatever process); never raises for an
    exception of the model, which comes back as a failed result.

    Parameters
    ----------
    payload : object
        The pickled model and run spec the framework sends to workers.
    sample : int
        Sample number (seeds the sample's random generators).
    params : dict
        ``{name: value}`` of the sampled parameters, set on the model before the pass.

    Returns
    -------
    SampleResult
        ``status`` ``"ok"`` with the scalars and collected arrays, or ``"failed"`` with the
        error and traceback.

    Examples
    --------
    A payload that cannot be unpacked gives a failed result, not an exception:

    >>> r = run_sample(None, 3, {"xi": 1.0})
    >>> r.sample, r.status, r.params
    (3, 'failed', {'xi': 1.0})
    """
    t0 = time.perf_counter()
    try:
        model, spec = _unpack(payload)
        ctx = context(model)
        ctx.sample = sample
        ctx.batch = None
        ctx.sample_params = dict(params)
        ctx.collected, ctx.scalars, ctx.stats = {}, {}, {}
        ctx.rng = None
        _seed_globals(ctx.seed, sample)
        for name, value in params.items():
            model.__dict__[name] = value
        with default_crs(ctx.crs):
            run_pass(model, spec)
        return SampleResult(
            sample,
            dict(params),
            "ok",
            dict(ctx.scalars),
            _collected_arrays(ctx),
            seconds=time.perf_counter() - t0,
        )
    except Exception as exc:
        return _failed_result(sample, params, exc, time.perf_counter() - t0)


def _run_together(payload, batch) -> list[SampleResult]:
    """One pass of a batch-capable model over all samples of ``batch``; raises on error."""
    t0 = time.perf_counter()
    model, spec = _unpack(payload)
    ctx = context(model)
    samples = [s for s, _ in batch]
    ctx.sample = None
    ctx.batch = samples
    ctx.sample_params = {}
    ctx.collected, ctx.scalars, ctx.stats = {}, {}, {}
    ctx.rng = None
    _seed_globals(ctx.seed, samples[0])
    for name in batch[0][1]:
        model.__dict__[name] = np.array([p[name] for _, p in batch], dtype=np.float64)
    with default_crs(ctx.crs):
        run_pass(model, spec)
    seconds = (time.perf_counter() - t0) / len(batch)
    results = []
    for k, (sample, params) in enumerate(batch):
        scalars = {n: (v[k] if isinstance(v, list) else v) for n, v in ctx.scalars.items()}
        results.append(
            SampleResult(
                sample, dict(params), "ok", scalars, _collected_arrays(ctx, k), seconds=seconds
            )
        )
    return results


def run_batch(payload, batch, together: bool = False) -> list[SampleResult]:
    """Run the samples ``batch`` (a list of ``(sample, params)``) in this process.

    together: the model is batch-capable (``batch_capable = True``): one pass advances all the
    samples, its uncertain parameters given as arrays with one value per sample. When that pass
    fails, each sample is run again alone (a batch of one) so that only the failing sample is
    reported failed. Otherwise the samples run one after the other. Never raises for an
    exception of the model: it comes back as a failed result.

    Parameters
    ----------
    payload : object
        As for :func:`run_sample`.
    batch : list of (int, dict)
        ``(sample, params)`` pairs.
    together : bool
        Run the batch in one pass of a batch-capable model.

    Returns
    -------
    list of SampleResult
        One per sample, in the order of ``batch``.

    Examples
    --------
    >>> [r.status for r in run_batch(None, [(0, {}), (1, {})], together=True)]
    ['failed', 'failed']
    """
    if not together:
        return [run_sample(payload, s, p) for s, p in batch]
    t0 = time.perf_counter()
    try:
        return _run_together(payload, batch)
    except Exception as exc:
        if len(batch) == 1:
            return [_failed_result(*batch[0], exc, time.perf_counter() - t0)]
    return [r for job in batch for r in run_batch(payload, [job], True)]


# ---------------------------------------------------------------------------------------------
# parent side
# ---------------------------------------------------------------------------------------------
def _available_memory() -> int:
    """Bytes of memory available to new allocations (MemAvailable; 4 GiB if unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - non-Linux
        pass
    return 4 << 30


def _size(n: float) -> str:
    """A byte count in the largest binary unit it fills.

    >>> _size(512), _size(3.5 * 2**20), _size(2**41)
    ('512 B', '3.5 MiB', '2048 GiB')
    """
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            v = n / scale
            return f"{v:.3g} {unit}" if v < 1000 else f"{v:.0f} {unit}"
    return f"{int(n)} B"


#: the default batch holds at most this much per worker (B x bytes per sample): a batch
#: sweeps every sample's cells each sub-step, and beyond what the caches hold it is slower
#: (Peringalam, 9,600 cells, ~4.3 MiB a sample: B = 64 took 1.15x the one-at-a-time wall
#: time, B = 8-32 1.03-1.04x; docs/runout_mc.md)
BATCH_CACHE_BYTES = 64 << 20


def choose_batch(n_todo: int, workers: int, bytes_per_sample, requested=None) -> int:
    """Samples per job.

    Default: 1 for a model that is not batch-capable (``bytes_per_sample`` None); else the
    largest of 64 or fewer that still gives every worker at least two jobs, holds at most
    :data:`BATCH_CACHE_BYTES` per batch and keeps all workers' batches within half the
    available memory. A ``requested`` batch (``--batch``) is
    used as given, capped at ``n_todo`` (a job never holds more samples than there are), unless
    ``workers x batch x bytes_per_sample`` exceeds 80 % of the available memory: then
    FrameworkError names ``--batch`` and the largest batch that fits.

    Parameters
    ----------
    n_todo : int
        Samples still to run.
    workers : int
        Workers running jobs at the same time.
    bytes_per_sample : int or None
        Memory one sample of a batch needs (bytes); None: the model is not batch-capable.
    requested : int or None
        The ``--batch`` option, if given.

    Returns
    -------
    int
        Samples per job, >= 1.

    Raises
    ------
    FrameworkError
        ``requested`` does not fit in 80 % of the available memory.

    Examples
    --------
    >>> choose_batch(100, 2, None), choose_batch(100, 2, 1000), choose_batch(10, 2, 1000)
    (1, 25, 3)
    >>> choose_batch(2000, 2, 1000), choose_batch(2000, 2, 4 << 20)  # 4 MiB a sample: 16
    (64, 16)
    >>> choose_batch(100, 2, None, requested=8), choose_batch(4, 2, 1000, requested=10**8)
    (8, 4)
    """
    avail = _available_memory()
    workers = max(1, int(workers))
    if requested is not None:
        size = max(1, min(int(requested), int(n_todo)))
        if bytes_per_sample:
            need = size * bytes_per_sample * workers
            if need > 0.8 * avail:
                fits = max(1, int(0.8 * avail / (bytes_per_sample * workers)))
                raise FrameworkError(
                    f"--batch {requested} needs about {_size(need)} ({workers} workers x "
                    f"{size} samples x {_size(bytes_per_sample)}), more than 80 % of the "
                    f"{_size(avail)} available; use --batch {fits} or less"
                )
        return size
    if bytes_per_sample is None:
        return 1
    size = max(1, min(64, -(-n_todo // (2 * workers))))
    by_memory = int(0.5 * avail / (max(1, bytes_per_sample) * workers))
    by_cache = int(BATCH_CACHE_BYTES / max(1, bytes_per_sample))
    return max(1, min(size, by_memory, by_cache))


def _dumps(model) -> bytes:
    try:
        import cloudpickle  # pickles classes defined in __main__ by value

        return cloudpickle.dumps(model)
    except ImportError:  # pragma: no cover - cloudpickle comes with dask
        return pickle.dumps(model)


def _loader_of(cls):
    mod = sys.modules.get(cls.__module__)
    if mod is None or cls.__module__ == "__main__":
        return None
    path = getattr(mod, "__file__", None)
    folder = str(Path(path).resolve().parent) if path else None
    return (cls.__module__, path, folder)


def _last_frame(tb_text: str) -> str:
    """`` (at file.py:123)`` of the innermost frame of a formatted traceback, or ''."""
    import re

    frames = re.findall(r'File "([^"]+)", line (\d+)', tb_text)
    if not frames:
        return ""
    path, line = frames[-1]
    return f" (at {Path(path).name}:{line}; --debug prints the traceback)"


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: files that belong to a data set named by another (shapefile parts, GDAL side cars)
_SIDECARS = (".shx", ".dbf", ".prj", ".cpg", ".aux.xml", ".tfw", ".asc.aux.xml")


def _input_hashes(values: dict) -> dict:
    """parameter -> SHA-256 of the file its value names (and of the file's side cars), for
    every string parameter that names an existing file: a resume must not mix runs made on
    different input data."""
    out = {}
    for name, value in values.items():
        if not isinstance(value, str) or not value or len(value) > 4096:
            continue
        path = Path(value)
        try:
            if not path.is_file():
                continue
        except OSError:  # e.g. a name too long for the file system
            continue
        h = hashlib.sha256(_file_sha256(path).encode())
        for suffix in _SIDECARS:
            for side in (path.with_suffix(suffix), Path(str(path) + suffix)):
                if side != path and side.is_file():
                    h.update(side.name.encode() + _file_sha256(side).encode())
        out[name] = h.hexdigest()
    return out


def _source_hash(cls) -> str | None:
    """SHA-256 of the file that defines the model class (None when it has no file)."""
    mod = sys.modules.get(cls.__module__)
    path = getattr(mod, "__file__", None)
    if not path or not Path(path).is_file():
        return None
    return _file_sha256(Path(path))


def _short(value, limit: int = 60) -> str:
    import reprlib

    r = reprlib.Repr()
    r.maxstring = r.maxother = limit
    return r.repr(value)


def fingerprint_differences(old: dict, new: dict) -> list[str]:
    """What differs between two run fingerprints, for the ``--resume`` refusal message.

    Nested dicts (parameters, input hashes) are compared key by key, so only what differs is
    listed.

    Parameters
    ----------
    old, new : dict
        The stored fingerprint and this run's.

    Returns
    -------
    list of str
        ``"key: was X, now Y"`` lines (at least one).

    Examples
    --------
    >>> fingerprint_differences({"samples": 100, "parameters": {"xi": 250.0, "delta": 20.0}},
    ...                         {"samples": 200, "parameters": {"xi": 300.0, "delta": 20.0}})
    ['samples: was 100, now 200', 'parameters.xi: was 250.0, now 300.0']
    """
    diffs = []
    for key in dict.fromkeys([*new, *old]):
        a, b = old.get(key), new.get(key)
        if a == b:
            continue
        if key == "design_sha256":
            continue  # follows from samples/seed/uncertain, listed on their own
        if isinstance(a, dict) and isinstance(b, dict):
            for k in dict.fromkeys([*b, *a]):
                if a.get(k) != b.get(k):
                    if key == "inputs_sha256":
                        diffs.append(f"input file of {k} changed")
                    else:
                        diffs.append(f"{key}.{k}: was {_short(a.get(k))}, now {_short(b.get(k))}")
        elif key == "model_source_sha256":
            diffs.append("the model source file changed")
        else:
            diffs.append(f"{key}: was {_short(a)}, now {_short(b)}")
    return diffs or ["the parameter design differs"]


def _fmt_params(params: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in params.items()) or "no uncertain parameters"


class MonteCarloFramework:
    """Runs a Monte Carlo: ``MonteCarloFramework(DynamicFramework(model, n), nrSamples).run()``.

    Parameters
    ----------
    userModel : DynamicFramework, StaticFramework or model
        A framework wrapping a model that also derives from MonteCarloModel (as in PCRaster),
        or such a static model itself.
    nrSamples : int
        Number of samples.
    seed : int
        Seed of the Latin-hypercube design and the per-sample generators.
    executor : {"serial", "processes", "dask"}, optional
        Default: serial for one worker, processes for more.
    workers : int
        Number of worker processes.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    uncertain : dict, optional
        name -> distribution (or TOML table) of the parameters to sample; default the
        Parameters declared with ``dist=``.
    resume : bool
        Continue the run in ``out``.
    on_error : {"stop", "continue"}
        What a failed sample does.
    checkpoint_every : float
        Seconds between checkpoints (0: after every sample).
    sample_reports : list of str, optional
        Names of per-sample reports to keep (None: all).
    quiet : bool, optional
        No progress bars.
    out : str or Path, optional
        Output folder (default: the inner framework's, i.e. the current directory).
    batch : int, optional
        Samples per job (``--batch``); None picks it (see :func:`choose_batch`). A
        batch-capable model advances a job's samples together; others run them one by one.
    remove_dirs : bool
        A fresh (not resumed) run first deletes sample folders ``OUT/1 .. OUT/n`` left by an
        earlier run, as PCRaster does; ``premcloop`` may then write sample input there.

    Examples
    --------
    See :class:`MonteCarloModel`.
    """

    def __init__(
        self,
        userModel,
        nrSamples=0,
        *,
        seed=0,
        executor=None,
        workers=1,
        scheduler=None,
        uncertain=None,
        resume=False,
        on_error="stop",
        checkpoint_every=30.0,
        sample_reports=None,
        quiet=None,
        out=None,
        remove_dirs=True,
        batch=None,
    ):
        if isinstance(userModel, DynamicFramework | StaticFramework):
            inner = userModel
        elif isinstance(userModel, DynamicModel):
            raise FrameworkError(
                "MonteCarloFramework: wrap a dynamic model in DynamicFramework(model, "
                "lastTimeStep) first, as in PCRaster"
            )
        elif isinstance(userModel, StaticModel):
            inner = StaticFramework(userModel, out=out)
        else:
            raise FrameworkError(
                f"Cannot run MonteCarlo framework: expected a DynamicFramework or "
                f"StaticFramework, got {type(userModel).__name__}"
            )
        model = inner._userModel()
        if not isinstance(model, MonteCarloModel):
            raise FrameworkError(
                f"MonteCarloFramework: {type(model).__name__} must also derive from MonteCarloModel"
            )
        if not isinstance(nrSamples, int) or isinstance(nrSamples, bool) or nrSamples < 1:
            raise FrameworkError(
                f"number of samples argument ({nrSamples!r}) of MonteCarloFramework must be an "
                f"int > 0"
            )
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise FrameworkError(f"MonteCarloFramework: seed must be an int >= 0, got {seed!r}")
        if on_error not in ON_ERROR:
            raise FrameworkError(
                f"MonteCarloFramework: on_error must be one of {', '.join(ON_ERROR)}, "
                f"got {on_error!r}"
            )
        self._inner = inner
        self._model = model
        self._n = nrSamples
        self._seed = seed
        self._executor_name = executor
        self._workers = workers
        self._scheduler = scheduler
        self._resume = resume
        self._on_error = on_error
        self._checkpoint_every = float(checkpoint_every)
        self._remove_dirs = bool(remove_dirs)
        if batch is not None and (
            not isinstance(batch, int) or isinstance(batch, bool) or batch < 1
        ):
            raise FrameworkError(f"--batch must be an int >= 1, got {batch!r}")
        self._batch = batch
        ctx = context(model)
        if out is not None:
            ctx.out_dir = Path(out)
        if quiet is not None:
            ctx.quiet = quiet
        ctx.sample_reports = None if sample_reports is None else set(sample_reports)
        self._uncertain = self._resolve_uncertain(uncertain)
        self.summary = {}

    # -- PCRaster's switches --------------------------------------------------------------------
    def setQuiet(self, quiet=True):
        """Switch the progress bars off (PCRaster's ``setQuiet``).

        Parameters
        ----------
        quiet : bool
            True: no progress output.

        Returns
        -------
        None

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> MonteCarloFramework(M(), 2).setQuiet(True)
        """
        context(self._model).quiet = quiet

    def setForkSamples(self, fork, nrCPUs=1):
        """Run samples in worker processes (PCRaster forks; maplang uses a process pool).

        Parameters
        ----------
        fork : bool
            True: a process pool; False: serially in this process.
        nrCPUs : int
            Number of workers; 1 means all cores, as in PCRaster.

        Returns
        -------
        None

        Examples
        --------
        >>> from maplang import StaticModel
        >>> class M(StaticModel, MonteCarloModel):
        ...     def initial(self):
        ...         pass
        >>> fw = MonteCarloFramework(M(), 4)
        >>> fw.setForkSamples(True, 2)
        >>> fw._executor_name, fw._workers
        ('processes', 2)
        """
        if fork:
            import os

            self._executor_name = "processes"
            self._workers = (os.cpu_count() or 1) if nrCPUs == 1 else int(nrCPUs)
        else:
            self._executor_name = "serial"
            self._workers = 1

    # -- set-up ---------------------------------------------------------------------------------
    def _resolve_uncertain(self, uncertain):
        params = parameters_of(type(self._model))
        if uncertain is None:
            uncertain = {n: p.dist for n, p in params.items() if p.dist is not None}
        dists = {}
        for name, spec in uncertain.items():
            if name not in params:
                known = ", ".join(params) or "none"
                raise FrameworkError(
                    f"uncertain parameter '{name}' is not a Parameter of "
                    f"{type(self._model).__name__}; declared: {known}"
                )
            if params[name].type is not float:
                raise FrameworkError(
                    f"uncertain parameter '{name}' must be a float Parameter, is "
                    f"{params[name].type.__name__}"
                )
            dists[name] = distribution_from_spec(spec, name)
        order = [n for n in params if n in dists]  # declaration order fixes LHS dimensions
        return {n: dists[n] for n in order}

    def _fingerprint(self, design) -> dict:
        from .. import __version__

        fixed = {k: v for k, v in resolved_values(self._model).items() if k not in design}
        digest = hashlib.sha256()
        for name in design:
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(design[name]).tobytes())
        return {
            "model": type(self._model).__qualname__,
            "samples": self._n,
            "seed": self._seed,
            "run": self._inner.spec(),
            "parameters": json.loads(json.dumps(fixed, default=str)),
            "uncertain": {n: d.spec() for n, d in self._uncertain.items()},
            "design_sha256": digest.hexdigest(),
            "inputs_sha256": _input_hashes(fixed),
            "model_source_sha256": _source_hash(type(self._model)),
            "maplang_version": __version__,
        }

    # -- the run --------------------------------------------------------------------------------
    def run(self):
        """Run premcloop, the samples, the aggregate reports and postmcloop.

        Samples are recorded as they finish (``OUT/.maplang/``), so an interrupted run can be
        resumed; the aggregates are folded in sample order, whatever the executor.

        Returns
        -------
        int
            0 (every sample ran, or failed samples were skipped with ``on_error="continue"``).

        Raises
        ------
        SampleError
            A sample failed and ``on_error`` is ``"stop"``.
        FrameworkError
            The design cannot be drawn, or ``resume`` meets a run with other settings.

        Examples
        --------
        See :class:`MonteCarloModel` and :meth:`MonteCarloModel.stats`.
        """
        model, ctx = self._model, context(self._model)
        out = ctx.out_dir
        out.mkdir(parents=True, exist_ok=True)
        ctx.in_mc = True
        ctx.nr_samples = self._n
        ctx.first_sample = 1
        ctx.seed = self._seed
        ctx.sample = None
        params = parameters_of(type(model))
        try:
            design = sample_parameters(self._uncertain, self._n, self._seed, ranges=params)
        except ValueError as exc:
            raise FrameworkError(str(exc)) from None
        fingerprint = self._fingerprint(design)
        state = RunState(out)
        loaded = self._start_state(state, fingerprint)
        table, stats, next_sample, complete = loaded

        self._message_start(state, next_sample, complete)
        ctx.phase = "premc"
        try:
            model.premcloop()
        finally:
            ctx.phase = None

        failed = [r["sample"] for r in table.rows if r["status"] == "failed"]
        if not complete:
            stats, table, next_sample, failed = self._run_samples(
                state, fingerprint, design, stats, table, next_sample, failed
            )

        ctx.stats = stats
        table.write(out / "samples.csv")
        ok = self._n - len(failed)
        if ok == 0:  # on_error="continue" and every sample failed: nothing to aggregate
            self.summary = {"samples": self._n, "ok": 0, "failed": failed}
            print(
                f"maplang: all {self._n} samples failed; no aggregates written and "
                f"postmcloop() not run (errors in {out / 'samples.csv'})",
                file=sys.stderr,
            )
            return 0
        if model.report_aggregates:
            ctx.phase = "postmc"
            try:
                for fs in stats.values():
                    for name, f in fs.results().items():
                        model.report(f, name)
            finally:
                ctx.phase = None
        ctx.phase = "postmc"
        try:
            model.postmcloop()
        finally:
            ctx.phase = None
        self.summary = {"samples": self._n, "ok": ok, "failed": failed}
        if failed:
            shown = ", ".join(map(str, failed[:20])) + (" ..." if len(failed) > 20 else "")
            print(
                f"maplang: {ok} of {self._n} samples succeeded; {len(failed)} failed "
                f"(samples {shown}; see {out / 'samples.csv'})",
                file=sys.stderr,
            )
        return 0

    def _message_start(self, state, next_sample, complete):
        ctx = context(self._model)
        if ctx.quiet:
            return
        if complete:
            print(
                f"maplang: all {self._n} samples already done in {ctx.out_dir}; running postmcloop",
                file=sys.stderr,
            )
        elif next_sample > 1 or state.recorded_samples():
            print(
                f"maplang: resuming in {ctx.out_dir}: samples 1..{next_sample - 1} folded, "
                f"{len(state.recorded_samples())} more recorded",
                file=sys.stderr,
            )

    def _refuse(self, state, old, fingerprint, what):
        diffs = fingerprint_differences(old, fingerprint)
        shown = "; ".join(diffs[:6]) + (f"; and {len(diffs) - 6} more" if len(diffs) > 6 else "")
        raise ResumeError(
            f"cannot resume the run in {state.dir.parent}: its {what} were made with other "
            f"settings ({shown}).\nUse the same settings and inputs, or run without --resume "
            f"to start over."
        )

    def _warn_state(self, message):
        print(f"maplang: warning: {message}", file=sys.stderr)

    def _start_state(self, state: RunState, fingerprint: dict):
        if self._resume:
            stored = state.read_fingerprint()
            if stored is not None and stored != fingerprint:
                self._refuse(state, stored, fingerprint, "checkpoint and sample records")

            def damaged(message):
                self._warn_state(
                    f"{message}; continuing from the previous checkpoint or the sample records "
                    f"(samples not covered run again)"
                )

            loaded = state.load_checkpoint(on_damage=damaged)
            state.prepare()
            for path, reason in state.drop_damaged_records():
                self._warn_state(
                    f"sample record {path} is damaged ({reason}); deleted, the sample runs again"
                )
            if loaded is not None:
                header, arrays = loaded
                old = header["fingerprint"]
                if old != fingerprint:
                    self._refuse(state, old, fingerprint, "checkpoint")
                try:
                    stats = {
                        name: FieldStats.restore(
                            name, meta, {k: arrays[f"s{i}_{k}"] for k in _STATE_KEYS}
                        )
                        for i, (name, meta) in enumerate(header["stats"].items())
                    }
                    table = SampleTable.from_state(header["table"])
                except Exception as exc:
                    raise ResumeError(
                        f"checkpoint {state.checkpoint_path} is damaged ({type(exc).__name__}: "
                        f"{exc}); delete it to continue from the sample records, or run "
                        f"without --resume to start over"
                    ) from exc
                return table, stats, header["next_sample"], header["complete"]
            self._check_records(state, fingerprint)
        else:
            state.reset()
            if self._remove_dirs:  # a fresh run starts with empty sample folders (PCRaster)
                out = context(self._model).out_dir
                for s in range(1, self._n + 1):
                    if (out / str(s)).is_dir():
                        shutil.rmtree(out / str(s))
        return SampleTable(list(self._uncertain)), {}, 1, False

    def _check_records(self, state, fingerprint):
        """Records without a checkpoint: keep only those made with the same settings."""
        if state.recorded_samples() and state.read_fingerprint() is None:
            raise ResumeError(
                f"cannot resume the run in {state.dir.parent}: its sample records have no "
                f"fingerprint ({state.dir / 'fingerprint.json'} is missing), so they cannot be "
                f"matched to the settings; run without --resume to start over"
            )

    def _save(self, state, fingerprint, stats, table, next_sample, complete):
        header = {
            "fingerprint": fingerprint,
            "next_sample": next_sample,
            "complete": complete,
            "stats": {name: fs.meta() for name, fs in stats.items()},
            "table": table.state(),
        }
        arrays = {}
        for i, fs in enumerate(stats.values()):
            for k, a in fs.state().items():
                arrays[f"s{i}_{k}"] = a
        state.save_checkpoint(header, arrays)
        state.delete_records([s for s in state.recorded_samples() if s < next_sample])
        table.write(context(self._model).out_dir / "samples.csv")

    def _fold(self, result: SampleResult, stats: dict, table: SampleTable):
        if not result.ok:
            table.add(result.sample, "failed", result.params, {}, result.error)
            return
        for name, (arr, scale, gmeta, cfg_dict) in result.fields.items():
            cfg = StatsConfig.from_dict(name, cfg_dict)
            grid = Grid(tuple(gmeta["shape"]), gmeta["transform"], gmeta["crs"])
            fs = stats.get(name)
            if fs is None:
                fs = stats[name] = FieldStats(cfg, grid, scale, max_count=self._n)
            elif fs.config != cfg:
                raise SampleError(
                    f"sample {result.sample}: collect({name!r}) was given "
                    f"{cfg.as_dict()} but earlier samples {fs.config.as_dict()}",
                    result.sample,
                    result.params,
                )
            elif ValueScale(scale) is not fs.scale:
                raise SampleError(
                    f"sample {result.sample}: collected {name!r} is {scale}, earlier samples "
                    f"{fs.scale}",
                    result.sample,
                    result.params,
                )
            fs.grid.check_same(
                grid, f"sample {result.sample}: collected {name!r} and earlier samples"
            )
            fs.add(arr)
        table.add(result.sample, "ok", result.params, result.scalars)

    def _report_failure(self, result: SampleResult, bar):
        msg = (
            f"maplang: sample {result.sample} failed ({_fmt_params(result.params)}): {result.error}"
        )
        if result.traceback and os.environ.get("MAPLANG_DEBUG"):
            msg += "\n" + result.traceback.rstrip()
        elif result.traceback and not result.input_error:
            msg += _last_frame(result.traceback)
        if bar is not None:
            bar.write(msg, file=sys.stderr)
        else:
            print(msg, file=sys.stderr)

    def _run_samples(self, state, fingerprint, design, stats, table, next_sample, failed):
        from tqdm import tqdm

        model, ctx = self._model, context(self._model)
        atomic_write_text(state.dir / "fingerprint.json", json.dumps(fingerprint))
        names = list(design)

        def params_of(s):
            return {n: float(design[n][s - 1]) for n in names}

        recorded = {s for s in state.recorded_samples() if s >= next_sample}
        state.delete_records([s for s in state.recorded_samples() if s < next_sample])
        todo = [s for s in range(next_sample, self._n + 1) if s not in recorded]
        loader = _loader_of(type(model))
        try:
            model_bytes = _dumps(model)
        except Exception as exc:
            raise FrameworkError(
                f"the model after premcloop() cannot be pickled for the samples ({exc}); keep "
                f"only Fields, arrays and plain values as attributes"
            ) from exc
        payload = (loader, model_bytes, self._inner.spec())
        executor = make_executor(self._executor_name, self._workers, self._scheduler)

        bar = tqdm(
            total=self._n,
            initial=next_sample - 1 + len(recorded),
            desc="samples",
            unit="sample",
            file=sys.stderr,
            disable=ctx.quiet,
        )
        last_save = time.monotonic()
        stop_error = None
        folded_since_save = 0

        def fold_ready():
            nonlocal next_sample, folded_since_save
            while next_sample in recorded:
                result = state.read_record(next_sample)
                self._fold(result, stats, table)
                if not result.ok:
                    failed.append(next_sample)
                recorded.discard(next_sample)
                next_sample += 1
                folded_since_save += 1

        together = bool(getattr(model, "batch_capable", False))
        size = choose_batch(
            len(todo),
            self._workers,
            model.batch_bytes_per_sample() if together else None,
            self._batch,
        )
        ctx.batch_size = size
        try:
            fold_ready()
            jobs = [
                ([(s, params_of(s)) for s in todo[i : i + size]], together)
                for i in range(0, len(todo), size)
            ]
            for result in executor.run(payload, jobs):
                bar.update(1)
                if not result.ok:
                    self._report_failure(result, bar)
                    if self._on_error == "stop":
                        if stop_error is None:
                            executor.cancel()
                        if stop_error is None or result.sample < stop_error.sample:
                            stop_error = result
                        continue  # not recorded: a --resume runs it again
                state.write_record(result)
                recorded.add(result.sample)
                fold_ready()
                if folded_since_save and (time.monotonic() - last_save >= self._checkpoint_every):
                    self._save(state, fingerprint, stats, table, next_sample, False)
                    last_save, folded_since_save = time.monotonic(), 0
        except BaseException:
            # keep what was folded: a later --resume continues from here
            try:
                self._save(state, fingerprint, stats, table, next_sample, False)
            finally:
                bar.close()
                executor.close()
            raise
        bar.close()
        executor.close()
        if stop_error is not None:
            self._save(state, fingerprint, stats, table, next_sample, False)
            raise SampleError(
                f"sample {stop_error.sample} failed ({_fmt_params(stop_error.params)}): "
                f"{stop_error.error}\nThe run stopped; samples 1..{next_sample - 1} are "
                f"folded and later finished samples are kept: fix the cause and rerun with "
                f"--resume, or use --on-error continue to record failures and go on.",
                stop_error.sample,
                stop_error.params,
                input_error=stop_error.input_error,
            )
        if next_sample != self._n + 1:  # pragma: no cover - guards the bookkeeping
            raise FrameworkError(
                f"internal error: samples {next_sample}..{self._n} were not all folded"
            )
        self._save(state, fingerprint, stats, table, next_sample, True)
        return stats, table, next_sample, failed


_STATE_KEYS = ("n", "mean", "m2", "min", "max", "exceed", "classes", "hist")
