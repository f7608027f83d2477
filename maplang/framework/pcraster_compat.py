"""PCRaster's Monte Carlo aggregation functions, reading the per-sample files a run wrote.

``mcaveragevariance(names, sampleNumbers, timeSteps)`` and ``mcpercentiles(names,
percentiles, sampleNumbers, timeSteps)`` behave as in ``pcraster.framework``, so a PCRaster
``postmcloop`` runs unchanged: ``timeSteps == [0]`` means static maps (``<s>/<name>``), else one
map per step. They look for maplang's names (``<s>/h.tif``, ``<s>/h_0001.tif``) and then
PCRaster's (``<s>/h.map``, ``<s>/h0000000.001``) under ``out`` (default: the current directory,
where PCRaster-style frameworks write) and write their results there, in the naming the
inputs used:

* ``mcaveragevariance``: ``<name>-ave``, ``<name>-var`` (sample variance, n - 1) and
  ``<name>-err`` (= sqrt(var) / mean) per step, plus ``<name>-min`` and ``<name>-max`` for
  static maps. Mean and variance are streamed (:class:`FieldStats`), one sample in memory.
* ``mcpercentiles``: ``<name>_<p>`` (static) or ``<name>_<step>_<p>`` with ``p`` a level in
  [0, 1], computed exactly (linear interpolation between order statistics, as PCRaster) from
  the stack of all samples of one map, which is held in memory as PCRaster does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..field import Field, ValueScale
from ..io import readmap, report
from .aggregation import FieldStats, StatsConfig, as_float_array
from .base import FrameworkError, generateNameT, step_name

__all__ = ["mcaveragevariance", "mcpercentiles"]


def _static(time_steps) -> bool:
    steps = list(time_steps)
    return len(steps) == 1 and steps[0] == 0


def _find(out: Path, sample: int, name: str, step: int | None, last: int):
    """(path, pcraster_style) of a sample's map, or FileNotFoundError naming what was tried."""
    sdir = out / str(sample)
    if step is None:
        cands = [(sdir / f"{name}.tif", False), (sdir / f"{name}.map", True)]
    else:
        cands = [(sdir / (step_name(name, step, last) + ".tif"), False)]
        try:
            cands.append((sdir / generateNameT(name, step), True))
        except FrameworkError:
            pass
    for path, pcr in cands:
        if path.is_file():
            return path, pcr
    raise FileNotFoundError(
        f"no map of '{name}' for sample {sample}"
        + (f", step {step}" if step is not None else "")
        + f"; tried {', '.join(str(p) for p, _ in cands)}"
    )


def _out_name(out: Path, name: str, step: int | None, last: int, pcr: bool) -> Path:
    if step is None:
        return out / (name + (".map" if pcr else ".tif"))
    if pcr:
        return out / generateNameT(name, step)
    return out / (step_name(name, step, last) + ".tif")


def _as_field(values: np.ndarray, like: Field) -> Field:
    return Field(np.ascontiguousarray(values, dtype=np.float64), like.grid, ValueScale.SCALAR)


def mcaveragevariance(names, sampleNumbers, timeSteps, out=None) -> None:
    """Per-cell mean, variance and relative error over samples (see the module doc).

    Parameters
    ----------
    names : sequence of str
        Variable names as reported in the samples (``"h"`` for ``OUT/<s>/h.tif``).
    sampleNumbers : iterable of int
    timeSteps : iterable of int
        Time steps of the stacks (``[0]`` for static maps).
    out : str or Path, optional
        The run's output folder (default: the current directory).

    Returns
    -------
    None
        Writes ``<name>-ave``, ``<name>-var`` and ``<name>-err`` maps (PCRaster's names),
        and for static maps ``-min`` and ``-max``.

    Raises
    ------
    ValueError
        No sample numbers.
    FileNotFoundError
        A sample's map is missing.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from maplang import Field, Grid, readmap, report
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> g = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
    >>> for s, v in ((1, 1.0), (2, 2.0), (3, 6.0)):  # samples' maps OUT/<s>/h.tif
    ...     (out / str(s)).mkdir()
    ...     _ = report(Field.full(v, g), out / str(s) / "h.tif")
    >>> mcaveragevariance(["h"], [1, 2, 3], [0], out=out)
    >>> sorted(p.name for p in out.glob("h-*"))
    ['h-ave.tif', 'h-err.tif', 'h-max.tif', 'h-min.tif', 'h-var.tif']
    >>> [float(readmap(out / f"h-{k}.tif").values[0, 0]) for k in ("ave", "var")]
    [3.0, 7.0]
    """
    out = Path.cwd() if out is None else Path(out)
    samples = list(sampleNumbers)
    if not samples:
        raise ValueError("mcaveragevariance: no sample numbers given")
    static = _static(timeSteps)
    steps = [None] if static else list(timeSteps)
    last = max((s for s in steps if s is not None), default=0)
    for name in names:
        for step in steps:
            stats = None
            pcr = False
            for s in samples:
                path, pcr = _find(out, s, name, step, last)
                f = readmap(path)
                if stats is None:
                    stats = FieldStats(StatsConfig(name), f.grid, f.scale)
                stats.add(f)
            mean, var = stats.mean(), stats.variance(ddof=1)
            m, v = mean.values, var.values
            with np.errstate(divide="ignore", invalid="ignore"):
                err = np.sqrt(v) / m
            err[~np.isfinite(err)] = np.nan
            results = {"-ave": mean, "-var": var, "-err": _as_field(err, mean)}
            if static:
                results["-min"] = stats.minimum()
                results["-max"] = stats.maximum()
            for suffix, field in results.items():
                report(field, _out_name(out, name + suffix, step, last, pcr))


def mcpercentiles(names, percentiles, sampleNumbers, timeSteps, out=None) -> None:
    """Per-cell percentiles (levels in [0, 1]) over samples (see the module doc).

    Parameters
    ----------
    names : sequence of str
        Variable names as reported in the samples.
    percentiles : sequence of float
        Levels in [0, 1].
    sampleNumbers : iterable of int
    timeSteps : iterable of int
        Time steps of the stacks (``[0]`` for static maps).
    out : str or Path, optional
        The run's output folder (default: the current directory).

    Returns
    -------
    None
        Writes one map per level (PCRaster's names, see the module doc).

    Raises
    ------
    ValueError
        A level outside [0, 1].
    FileNotFoundError
        A sample's map is missing.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from maplang import Field, Grid, readmap, report
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> g = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
    >>> for s, v in ((1, 1.0), (2, 2.0), (3, 6.0)):  # samples' maps OUT/<s>/h.tif
    ...     (out / str(s)).mkdir()
    ...     _ = report(Field.full(v, g), out / str(s) / "h.tif")
    >>> mcpercentiles(["h"], [0.5], [1, 2, 3], [0], out=out)
    >>> float(readmap(out / "h_0.5.tif").values[0, 0])  # the median of 1, 2, 6
    2.0
    """
    out = Path.cwd() if out is None else Path(out)
    samples = list(sampleNumbers)
    levels = [float(p) for p in percentiles]
    if any(not 0.0 <= p <= 1.0 for p in levels):
        raise ValueError(f"mcpercentiles: percentiles must be levels in [0, 1], got {levels}")
    static = _static(timeSteps)
    steps = [None] if static else list(timeSteps)
    last = max((s for s in steps if s is not None), default=0)
    for name in names:
        for step in steps:
            stack, like, pcr = [], None, False
            for s in samples:
                path, pcr = _find(out, s, name, step, last)
                f = readmap(path)
                like = f if like is None else like
                like.grid.check_same(f.grid, f"mcpercentiles: sample maps of '{name}'")
                stack.append(as_float_array(f))
            arr = np.stack(stack)
            with np.errstate(invalid="ignore"), _quiet_nanwarnings():
                q = np.nanpercentile(arr, [100.0 * p for p in levels], axis=0)
            for p, values in zip(levels, q, strict=True):
                tail = f"{name}_{p}" if static else f"{name}_{step}_{p}"
                path = out / (tail + (".map" if pcr else ".tif"))
                report(_as_field(values.reshape(like.grid.shape), like), path)


class _quiet_nanwarnings:
    """Silence NumPy's 'All-NaN slice' warning (such cells become MV)."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)
