"""Where Monte Carlo samples run: in this process, in local worker processes, or on Dask.

Every executor runs :func:`maplang.framework.montecarlo.run_batch` on jobs ``(batch,
together)`` -- ``batch`` a list of ``(sample, params)``, ``together`` whether a batch-capable
model advances them in one pass -- with one *payload* (the pickled model after ``premcloop``
plus how to import its module) and yields one :class:`~maplang.framework.resume.SampleResult`
per sample as batches finish, in any order; the Monte Carlo framework folds them in sample
order, so results do not depend on the executor or the batch size.

* ``serial``: one sample after the other in this process.
* ``processes``: a pool of ``workers`` local processes (``forkserver`` start method on POSIX,
  ``spawn`` elsewhere), each with one compute thread: ``NUMBA_NUM_THREADS``,
  ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS`` and ``OPENBLAS_NUM_THREADS`` are set to 1 for the
  workers, and each sample calls ``numba.set_num_threads(1)``; two processes with one thread
  each scale best (measured on a 2-core machine). A worker that dies (killed,
  out of memory, segfault) fails its sample with that message. The workers and the fork
  server die with the parent, even when it is killed with SIGKILL: the fork server asks the
  kernel for SIGKILL when its parent dies (Linux ``PR_SET_PDEATHSIG``), and each worker
  watches the parent's process id and exits when it is gone. ``workers`` above the number of
  CPUs is lowered to it with a warning.
* ``dask``: ``dask.distributed`` (the optional extra ``maplang[dask]``): a ``LocalCluster`` of
  ``workers`` single-threaded worker processes by default, or an existing cluster given by
  its scheduler address (``--scheduler tcp://host:8786``). Workers need maplang installed and
  the model file at the same path; per-sample reports are written by the workers, under the
  same ``--out`` path.

Samples also run with one Numba thread in ``serial``, so that kernels whose result depends
on the thread count (parallel reductions) give the same bits in every executor.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .resume import SampleResult

__all__ = ["make_executor", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "EXECUTORS"]

EXECUTORS = ("serial", "processes", "dask")
WORKER_ENV = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}


@contextlib.contextmanager
def _environ(values: dict):
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _no_main_reimport():
    """Keep new worker processes from re-running the parent's ``__main__`` script.

    multiprocessing (spawn/forkserver) re-imports a script run as ``python script.py`` in each
    worker, which re-runs a PCRaster-style script that starts its framework at module level.
    The workers do not need it: the model travels pickled by value (cloudpickle). So the
    script's ``__file__`` is hidden while workers start.
    """
    main = sys.modules.get("__main__")
    spec_name = getattr(getattr(main, "__spec__", None), "name", None)
    path = getattr(main, "__file__", None)
    try:
        import cloudpickle  # noqa: F401
    except ImportError:  # pragma: no cover - without it __main__ classes need the script
        path = None
    if main is None or spec_name or path is None:
        yield
        return
    del main.__file__
    try:
        yield
    finally:
        main.__file__ = path


def _failed(job, message) -> list[SampleResult]:
    batch, _ = job
    return [SampleResult(sample=s, params=p, status="failed", error=message) for s, p in batch]


class SerialExecutor:
    """Runs the samples one after the other in this process.

    Parameters
    ----------
    workers : int
        Ignored (always 1); accepted so every executor has the same constructor.

    Returns
    -------
    SerialExecutor

    Examples
    --------
    >>> ex = SerialExecutor(4)
    >>> ex.name, ex.workers
    ('serial', 1)
    """

    name = "serial"

    def __init__(self, workers: int = 1):
        self.workers = 1
        self._cancelled = False

    def run(self, payload, jobs):
        """Run the jobs in this process, in order; yield the results.

        Parameters
        ----------
        payload : object
            The model payload every sample needs (pickled once per worker).
        jobs : iterable of (batch, together)
            ``batch``: list of ``(sample, params)``; ``together``: run the batch in one call
            (see :func:`~maplang.framework.montecarlo.run_batch`).

        Yields
        ------
        SampleResult
            One result per sample, in completion order.

        Examples
        --------
        A payload that cannot be unpacked gives one failed result per sample:

        >>> jobs = [([(1, {"xi": 1.0}), (2, {"xi": 2.0})], False)]
        >>> [(r.sample, r.status) for r in SerialExecutor().run(None, jobs)]
        [(1, 'failed'), (2, 'failed')]
        """
        import numba

        from .montecarlo import run_batch

        threads = numba.get_num_threads()
        try:
            for batch, together in jobs:
                if self._cancelled:
                    return
                yield from run_batch(payload, batch, together)
        finally:
            numba.set_num_threads(threads)

    def cancel(self):
        """Stop before the next batch (the running one finishes).

        Returns
        -------
        None

        Examples
        --------
        >>> ex = SerialExecutor()
        >>> ex.cancel()
        >>> list(ex.run(None, [([(0, {})], False)]))
        []
        """
        self._cancelled = True

    def close(self):
        """Release resources (none for this executor).

        Returns
        -------
        None

        Examples
        --------
        >>> SerialExecutor().close()
        """
        pass


# -- local processes ----------------------------------------------------------------------------
_WORKER_PAYLOAD = None


def _init_worker(payload, parent_pid=None):
    global _WORKER_PAYLOAD
    _WORKER_PAYLOAD = payload
    os.environ.update(WORKER_ENV)
    die_with_parent()
    if parent_pid is not None:
        _watch_parent(parent_pid)


def die_with_parent(sig: int = 9) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent dies (``prctl(PR_SET_PDEATHSIG)``).

    Called in every worker process, so that a killed run leaves no orphan workers behind.

    Parameters
    ----------
    sig : int
        Signal number (default 9, SIGKILL).

    Returns
    -------
    bool
        True when the kernel accepted the request; False off Linux or without libc's ``prctl``.

    Examples
    --------
    In a child process (the setting lasts for the life of the process that calls it):

    >>> import subprocess, sys
    >>> code = "from maplang.framework.executors import die_with_parent; print(die_with_parent())"
    >>> out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    >>> out.strip() == str(sys.platform.startswith("linux"))
    True
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(1, sig, 0, 0, 0) == 0  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - another user's process: it exists
        return True
    try:  # a killed parent not yet reaped is a zombie: as good as dead
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _watch_parent(pid: int, every: float = 0.5) -> None:
    """Exit this worker (at once, no clean-up) when process ``pid`` is gone."""
    import threading
    import time

    def watch():
        while _alive(pid):
            time.sleep(every)
        os._exit(1)

    threading.Thread(target=watch, name="maplang-parent-watch", daemon=True).start()


def cpu_count() -> int:
    """CPUs this process may run on.

    Returns
    -------
    int
        The size of the CPU affinity set (Linux), else ``os.cpu_count()``.

    Examples
    --------
    >>> cpu_count() >= 1
    True
    """
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def cap_workers(workers: int, what: str = "workers") -> int:
    """``workers`` lowered to the CPU count, with a warning when it was above.

    Parameters
    ----------
    workers : int
        Workers asked for.
    what : str
        Name used in the warning.

    Returns
    -------
    int
        ``min(workers, cpu_count())``.

    Examples
    --------
    >>> cap_workers(1)
    1
    """
    ncpu = cpu_count()
    if workers > ncpu:
        import warnings

        warnings.warn(
            f"{what} {workers} is more than the {ncpu} CPUs of this machine; using {ncpu}",
            UserWarning,
            stacklevel=3,
        )
        return ncpu
    return workers


def _process_job(job):
    from .montecarlo import run_batch

    return run_batch(_WORKER_PAYLOAD, *job)


def _mp_context():
    if sys.platform != "win32" and "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        # the fork server imports maplang (and Numba's cached kernels) once; workers fork from it
        ctx.set_forkserver_preload(["maplang", "maplang.framework._forkserver"])
        return ctx
    return multiprocessing.get_context("spawn")


class ProcessExecutor:
    """A pool of ``workers`` local processes with one compute thread each.

    Parameters
    ----------
    workers : int
        Number of worker processes, >= 1.

    Returns
    -------
    ProcessExecutor

    Raises
    ------
    ValueError
        ``workers < 1``.

    Examples
    --------
    >>> ex = ProcessExecutor(2)
    >>> ex.name, ex.workers
    ('processes', 2)
    """

    name = "processes"

    def __init__(self, workers: int = 2):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self._pool = None
        self._futures = {}

    def run(self, payload, jobs):
        """Start the pool and run the jobs on it; yield results as batches finish.

        Parameters
        ----------
        payload : object
            The model payload every sample needs (pickled once per worker).
        jobs : iterable of (batch, together)
            ``batch``: list of ``(sample, params)``; ``together``: run the batch in one call
            (see :func:`~maplang.framework.montecarlo.run_batch`).

        Yields
        ------
        SampleResult
            One result per sample, in completion order.

        Examples
        --------
        >>> # not run: starting a worker pool takes seconds
        >>> results = list(executor.run(payload, jobs))  # doctest: +SKIP
        """
        with _environ(WORKER_ENV), _no_main_reimport():
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=_mp_context(),
                initializer=_init_worker,
                initargs=(payload, os.getpid()),
            )
            self._futures = {self._pool.submit(_process_job, job): job for job in jobs}
        pending = set(self._futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                job = self._futures.pop(fut)
                if fut.cancelled():
                    continue
                try:
                    results = fut.result()
                except BrokenProcessPool as exc:
                    results = _failed(job, f"worker process died ({exc})")
                except Exception as exc:  # e.g. a result that cannot be unpickled
                    results = _failed(job, f"{type(exc).__name__}: {exc}")
                yield from results

    def cancel(self):
        """Drop the samples not yet started; running ones finish and are still yielded.

        Returns
        -------
        None

        Examples
        --------
        >>> ProcessExecutor(1).cancel()
        """
        for fut in list(self._futures):
            fut.cancel()

    def close(self):
        """Shut the pool down, waiting for running batches.

        Returns
        -------
        None

        Examples
        --------
        >>> ProcessExecutor(1).close()
        """
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


# -- Dask -----------------------------------------------------------------------------------------
def _dask_job(payload, batch, together):
    from .montecarlo import run_batch

    return run_batch(payload, batch, together)


class DaskExecutor:
    """Samples as tasks on a dask.distributed cluster (LocalCluster unless ``scheduler``).

    Parameters
    ----------
    workers : int
        Workers of the LocalCluster (ignored with ``scheduler``).
    scheduler : str or None
        Address of a running scheduler, e.g. ``"tcp://host:8786"``.
    processes : bool
        LocalCluster workers as processes (True) or threads.

    Returns
    -------
    DaskExecutor

    Raises
    ------
    ImportError
        dask.distributed is not installed.

    Examples
    --------
    >>> # skipped: needs the optional dask.distributed
    >>> DaskExecutor(2).name  # doctest: +SKIP
    'dask'
    """

    name = "dask"

    def __init__(self, workers: int = 2, scheduler: str | None = None, processes: bool = True):
        try:
            import distributed
        except ImportError:
            raise ImportError(
                "the dask executor needs dask.distributed: pip install 'maplang[dask]'"
            ) from None
        self._distributed = distributed
        self.workers = workers
        self.scheduler = scheduler
        self.processes = processes
        self._client = None
        self._cluster = None
        self._futures = {}

    def _connect(self):
        d = self._distributed
        if self.scheduler:
            self._client = d.Client(self.scheduler)
        else:
            import dask

            with (
                dask.config.set({"distributed.nanny.pre-spawn-environ": WORKER_ENV}),
                _no_main_reimport(),
            ):
                self._cluster = d.LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=self.processes,
                    dashboard_address=None,
                )
            self._client = d.Client(self._cluster)

    def run(self, payload, jobs):
        """Connect to the cluster and run the jobs as tasks; yield results as they finish.

        Parameters
        ----------
        payload : object
            The model payload every sample needs (pickled once per worker).
        jobs : iterable of (batch, together)
            ``batch``: list of ``(sample, params)``; ``together``: run the batch in one call
            (see :func:`~maplang.framework.montecarlo.run_batch`).

        Yields
        ------
        SampleResult
            One result per sample, in completion order.

        Examples
        --------
        >>> # not run: starting a worker pool takes seconds
        >>> results = list(executor.run(payload, jobs))  # doctest: +SKIP
        """
        import uuid

        self._connect()
        client = self._client
        token = uuid.uuid4().hex[:8]
        [remote] = client.scatter([payload], broadcast=True)
        self._futures = {
            client.submit(
                _dask_job, remote, *job, key=f"maplang-batch-{job[0][0][0]}-{token}", pure=False
            ): job
            for job in jobs
        }
        for fut in self._distributed.as_completed(list(self._futures)):
            job = self._futures.pop(fut)
            if fut.cancelled():
                continue
            try:
                results = fut.result()
            except Exception as exc:  # a worker died or the task could not run
                results = _failed(job, f"dask task failed: {type(exc).__name__}: {exc}")
            fut.release()
            yield from results

    def cancel(self):
        """Cancel the tasks still pending on the cluster.

        Returns
        -------
        None

        Examples
        --------
        >>> # skipped: needs the optional dask.distributed
        >>> DaskExecutor(2).cancel()  # doctest: +SKIP
        """
        if self._client is not None and self._futures:
            pending = [f for f in self._futures if f.status == "pending"]
            if pending:
                self._client.cancel(pending)

    def close(self):
        """Close the client and the LocalCluster, if any.

        Returns
        -------
        None

        Examples
        --------
        >>> # skipped: needs the optional dask.distributed
        >>> DaskExecutor(2).close()  # doctest: +SKIP
        """
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def make_executor(name: str | None, workers: int = 1, scheduler: str | None = None):
    """``serial`` / ``processes`` / ``dask``; None picks serial for 1 worker, processes for
    more, dask when a scheduler address is given.

    Parameters
    ----------
    name : str or None
        ``"serial"``, ``"processes"``, ``"dask"`` or None (choose as above).
    workers : int
        Workers, >= 1; capped to the CPU count without a scheduler.
    scheduler : str or None
        Dask scheduler address (needs the dask executor).

    Returns
    -------
    SerialExecutor, ProcessExecutor or DaskExecutor

    Raises
    ------
    ValueError
        An unknown name, a scheduler without dask, or ``workers < 1``.

    Examples
    --------
    >>> make_executor(None, 1).name
    'serial'
    >>> make_executor("processes", 1).workers
    1
    >>> make_executor("threads")
    Traceback (most recent call last):
    ...
    ValueError: unknown executor 'threads'; expected one of serial, processes, dask
    """
    if name is None:
        name = "dask" if scheduler else ("processes" if workers > 1 else "serial")
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; expected one of {', '.join(EXECUTORS)}")
    if scheduler and name != "dask":
        raise ValueError(f"--scheduler needs the dask executor, not {name!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if name == "serial":
        return SerialExecutor()
    if not scheduler:
        workers = cap_workers(workers)
    if name == "processes":
        return ProcessExecutor(workers)
    return DaskExecutor(workers, scheduler)
