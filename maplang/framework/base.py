"""What every model class shares: run context, input lookup (``readmap``), output naming
(``report``) and the pass over ``initial``/``dynamic`` that every framework runs.

Output layout (``OUT`` is the framework's ``out`` folder, ``self.out_dir``)::

    report(x, "h") in initial(), premcloop(), postmcloop()   OUT/h.tif
    report(x, "h") in dynamic() at step t                     OUT/h_0001.tif ... (4 digits, more
                                                              when the run has > 9999 steps)
    the same inside Monte Carlo sample s                      OUT/<s>/h.tif, OUT/<s>/h_0001.tif

With ``pcraster_names = True`` on the model class, stacks use PCRaster's 8.3 names instead
(``OUT/h0000000.001``) and static maps ``OUT/h.map`` (the files are GeoTIFFs whatever the name;
GDAL reads them by content).

Input lookup, ``self.readmap(name)``: a name with a suffix (``"data/dem.tif"``) is a path,
absolute or relative to the current directory. A bare name (``"dem"``, PCRaster style) is
looked up as, in order, (in ``dynamic()``) the step's stack file ``dem_0001.tif`` and PCRaster's
``dem0000.001``, then ``dem.tif``, ``dem.map``, ``dem.asc``. Inside a Monte Carlo sample the
sample folder ``OUT/<s>/`` is searched before the current directory (PCRaster reads sample
input from the sample folder); ``readDeterministic`` searches the current directory only.

Input checks: a map read for a Parameter named in the class's ``elevation_parameters``
(default ``dem``, ``pre``, ``post``) must be a DEM in metres: a projected CRS and every cell
within the run's ``elevation_range`` (default -500..9000 m; ``[run] elevation_range`` or
``--set elevation_range=LO,HI``). A raster without CRS gets the run's ``crs`` (``[run] crs``
or ``--set crs=EPSG:<code>``) or is read with a warning. An input error names the Parameter and
the file.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

from ..errors import FrameworkError, InputError
from ..field import Field
from ..io import ELEVATION_RANGE, check_elevation
from ..io import readmap as _readmap
from ..io import report as _report
from .parameters import check_run_parameters, parameters_of, resolved_values

__all__ = ["FrameworkError", "ModelBase", "generateNameT", "generateNameS", "generateNameST"]


def generateNameT(name: str, time: int) -> str:
    """PCRaster's 8.3 stack name of map ``name`` at time step ``time``.

    Parameters
    ----------
    name : str
        Base name without extension, at most 8 characters (a folder part is kept).
    time : int
        Time step, >= 0.

    Returns
    -------
    str
        The name padded with zeros to 8 + 3 characters.

    Raises
    ------
    FrameworkError
        An extension, an empty or too long name, a negative step, or a step that does not fit.

    Examples
    --------
    >>> generateNameT("h", 12)
    'h0000000.012'
    >>> generateNameT("out/flow", 1234)
    'out/flow0001.234'
    """
    head, tail = os.path.split(name)
    if "." in tail:
        raise FrameworkError(f"generateNameT: file extension given in {name!r} not allowed")
    if not tail:
        raise FrameworkError("generateNameT: no file name given")
    if len(tail) > 8:
        raise FrameworkError(f"generateNameT: {name!r} must be at most 8 characters")
    if time < 0:
        raise FrameworkError(f"generateNameT: time step {time} must be >= 0")
    nr = f"{time:d}"
    if len(tail) + len(nr) > 11:
        raise FrameworkError(f"generateNameT: {name!r} with step {time} does not fit 8.3")
    result = tail + "0" * (11 - len(tail) - len(nr)) + nr
    return os.path.join(head, f"{result[:8]}.{result[8:]}")


def generateNameS(name: str, sample: int) -> str:
    """PCRaster's name of file ``name`` in the folder of Monte Carlo sample ``sample``.

    Parameters
    ----------
    name : str
        File name.
    sample : int
        Sample number.

    Returns
    -------
    str

    Examples
    --------
    >>> generateNameS("h.map", 3)
    '3/h.map'
    """
    return os.path.join(f"{sample:d}", name)


def generateNameST(name: str, sample: int, time: int) -> str:
    """PCRaster's name of stack ``name`` at step ``time`` in sample ``sample``'s folder.

    ``generateNameS(generateNameT(name, time), sample)``.

    Parameters
    ----------
    name : str
        Base name without extension, at most 8 characters.
    sample : int
        Sample number.
    time : int
        Time step.

    Returns
    -------
    str

    Examples
    --------
    >>> generateNameST("h", 2, 5)
    '2/h0000000.005'
    """
    return generateNameS(generateNameT(name, time), sample)


def step_name(name: str, step: int, last_step: int) -> str:
    """maplang's stack name of ``name`` at ``step``: at least 4 digits, enough for ``last_step``.

    Parameters
    ----------
    name : str
        Base name.
    step : int
        Time step.
    last_step : int
        Last step of the run (fixes the width).

    Returns
    -------
    str

    Examples
    --------
    >>> step_name("h", 7, 100), step_name("h", 7, 12000)
    ('h_0007', 'h_00007')
    """
    width = max(4, len(str(int(last_step))))
    return f"{name}_{step:0{width}d}"


class RunContext:
    """Where a model is in its run; held by the model as ``_ml_ctx`` (framework internal).

    Examples
    --------
    See :func:`context`.
    """

    def __init__(self):
        self.out_dir = Path.cwd()
        self.phase = None  # "premc", "initial", "dynamic", "postmc" or None
        self.in_mc = False
        self.sample = None  # current sample number inside a Monte Carlo sample
        self.first_sample = 1
        self.nr_samples = 0
        self.first_step = 1
        self.last_step = 0
        self.step = 0
        self.stopped = False
        self.seed = 0
        self.sample_params = {}
        self.sample_reports = None  # None: every report() in samples is written
        self.collected = {}  # name -> (Field, StatsConfig), current sample
        self.scalars = {}  # name -> float, current sample
        self.timeseries = []  # TimeoutputTimeseries objects of the current pass
        self.stats = {}  # name -> FieldStats, in postmcloop
        self.rng = None
        self.batch = None  # sample numbers of the running batch (batch-capable models)
        self.batch_size = 1  # samples per job in this Monte Carlo run
        self.quiet = False
        self.progress = None  # tqdm bar of the time loop, when shown
        self.dry = False  # an evaluation pass (fosm): report() and time series write nothing
        self.crs = None  # CRS given to rasters without one ([run] crs / --set crs=)
        self.elevation_range = ELEVATION_RANGE  # plausible DEM values (m)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["progress"] = None
        return state


def context(model) -> RunContext:
    """The run context of ``model`` (framework internal), created on first use.

    Parameters
    ----------
    model : ModelBase
        Any model instance.

    Returns
    -------
    RunContext

    Examples
    --------
    >>> from maplang import StaticModel
    >>> class M(StaticModel):
    ...     def initial(self):
    ...         pass
    >>> m = M()
    >>> context(m) is context(m), context(m).phase is None
    (True, True)
    """
    ctx = model.__dict__.get("_ml_ctx")
    if ctx is None:
        ctx = RunContext()
        model.__dict__["_ml_ctx"] = ctx
    return ctx


_STEP_SUFFIX = re.compile(r"^\.\d{3}$")


class ModelBase:
    """Base of StaticModel, DynamicModel and MonteCarloModel (framework plumbing only).

    ``pcraster_names``: write stacks with PCRaster 8.3 names (see module doc).

    Examples
    --------
    See :class:`~maplang.framework.static.StaticModel`.
    """

    pcraster_names = False
    #: names of Parameters whose rasters are elevations (m): checked by check_elevation
    elevation_parameters = ("dem", "pre", "post")

    def __init__(self):
        context(self)

    # -- where we are --------------------------------------------------------------------------
    @property
    def out_dir(self) -> Path:
        """The output folder of this run (``--out``); sample folders sit below it.

        Returns
        -------
        pathlib.Path
            The current directory until a framework sets it.

        Examples
        --------
        >>> import pathlib
        >>> from maplang import StaticFramework, StaticModel
        >>> class M(StaticModel):
        ...     def initial(self):
        ...         pass
        >>> m = M()
        >>> _ = StaticFramework(m, out="some/where")
        >>> m.out_dir == pathlib.Path("some/where")
        True
        """
        return context(self).out_dir

    def _sample_dir(self) -> Path | None:
        ctx = context(self)
        if ctx.in_mc and ctx.sample is not None:
            return ctx.out_dir / str(ctx.sample)
        return None

    # -- input ---------------------------------------------------------------------------------
    def _candidates(self, name, deterministic: bool) -> list[Path]:
        ctx = context(self)
        p = Path(os.fspath(name))
        if p.suffix and not _STEP_SUFFIX.match(p.suffix):
            names = [p]
        else:
            names = []
            if ctx.phase == "dynamic" and not p.suffix:
                names.append(p.with_name(step_name(p.name, ctx.step, ctx.last_step) + ".tif"))
                if len(p.name) <= 8 and ctx.step < 10 ** (11 - len(p.name)):
                    names.append(Path(generateNameT(str(p), ctx.step)))
            if p.suffix:  # an explicit PCRaster stack name
                names.append(p)
            else:
                names += [p.with_suffix(s) for s in (".tif", ".map", ".asc")] + [p]
        if p.is_absolute():
            return names
        dirs = [Path.cwd()]
        sdir = None if deterministic else self._sample_dir()
        if sdir is not None:
            dirs.insert(0, sdir)
        return [d / n for d in dirs for n in names]

    def readmap(self, name) -> Field:
        """Read a map (see the module doc for how ``name`` is looked up).

        Parameters
        ----------
        name : str or Path
            A path with a suffix, or a bare PCRaster-style name (``"dem"``).

        Returns
        -------
        Field

        Raises
        ------
        FileNotFoundError
            No candidate file exists (the message lists those tried).
        InputError
            The file is not a readable raster, or an elevation input fails its checks; the
            message names the Parameter and the file.

        Examples
        --------
        >>> import pathlib, tempfile
        >>> from maplang import Field, Grid, StaticModel, report
        >>> class M(StaticModel):
        ...     def initial(self):
        ...         pass
        >>> dem = pathlib.Path(tempfile.mkdtemp()) / "dem.tif"
        >>> _ = report(Field.full(5.0, Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")), dem)
        >>> float(M().readmap(dem).values[0, 0])
        5.0
        """
        return self._read(name, deterministic=False, what="readmap")

    def readparameter(self, name: str, like):
        """The value of parameter ``name`` read onto the grid of ``like`` (a Field).

        For a :class:`~maplang.framework.parameters.MapOrNumber` a Field (the raster, or the
        number filling ``like``'s grid; None for ``""`` or a keyword), checked against the
        parameter's range and grid; for :class:`~maplang.framework.parameters.Points` the
        points, checked to lie on the grid. Raises ParameterError naming the parameter.

        Parameters
        ----------
        name : str
            A declared parameter of the model.
        like : Field
            Gives the grid.

        Returns
        -------
        Field, tuple or None

        Raises
        ------
        FrameworkError
            ``name`` is not a MapOrNumber or Points parameter.
        ParameterError
            The value fails its check (see the parameter kind's ``field``).

        Examples
        --------
        >>> from maplang import Field, Grid, MapOrNumber, StaticModel
        >>> class M(StaticModel):
        ...     depth = MapOrNumber(2.0, unit="m")
        >>> like = Field.full(0.0, Grid.from_origin(0, 10, 10, (1, 2)))
        >>> M().readparameter("depth", like).values
        array([[2., 2.]])
        """
        params = parameters_of(type(self))
        if name not in params or not hasattr(params[name], "field"):
            raise FrameworkError(f"readparameter({name!r}): not a MapOrNumber or Points parameter")
        return params[name].field(self, getattr(self, name), like)

    def _parameter_of(self, name) -> str | None:
        """The Parameter whose value is ``name`` (a file name), or None."""
        try:
            values = resolved_values(self)
        except Exception:  # pragma: no cover - a model without Parameters
            return None
        text = os.fspath(name)
        for pname, value in values.items():
            if isinstance(value, str) and value == text:
                return pname
        return None

    def _read(self, name, deterministic: bool, what: str) -> Field:
        ctx = context(self)
        pname = self._parameter_of(name)
        label = f"{pname}: " if pname else ""
        cands = self._candidates(name, deterministic)
        for c in cands:
            if c.is_file():
                try:
                    field = _readmap(c, crs=ctx.crs)
                    if pname in self.elevation_parameters:
                        check_elevation(field, pname, c, ctx.elevation_range)
                except InputError as exc:
                    if pname and not str(exc).startswith(pname):
                        exc.args = (f"{label}{exc}",)
                    raise
                return field
        tried = ", ".join(str(c) for c in cands)
        raise FileNotFoundError(f"{label}{what}({os.fspath(name)!r}): no such file; tried {tried}")

    # -- output --------------------------------------------------------------------------------
    def _output_path(self, name) -> Path:
        ctx = context(self)
        name = os.fspath(name)
        p = Path(name)
        if p.is_absolute():
            raise FrameworkError(
                f"report({name!r}): give a name relative to the output folder, not an "
                f"absolute path (use maplang.report(field, path) for that)"
            )
        base = name[: -len(".tif")] if name.endswith(".tif") else name
        if ctx.phase == "dynamic":
            if self.pcraster_names:
                fname = generateNameT(base, ctx.step)
            else:
                fname = step_name(base, ctx.step, ctx.last_step) + ".tif"
        else:
            fname = base + (".map" if self.pcraster_names else ".tif")
        sdir = self._sample_dir() if ctx.phase in ("initial", "dynamic") else None
        return (sdir if sdir is not None else ctx.out_dir) / fname

    def report(self, variable, name) -> Path | None:
        """Write ``variable`` under the output folder (layout in the module doc).

        Parameters
        ----------
        variable : Field
            The map.
        name : str
            Output name without suffix (``"h"`` -> ``OUT/h.tif``, ``OUT/h_0001.tif``, ...).

        Returns
        -------
        pathlib.Path or None
            The path written, or None when a Monte Carlo run was told not to keep this
            per-sample output (``sample_reports``).

        Raises
        ------
        FrameworkError
            Called outside a run, or inside a batch of samples.

        Examples
        --------
        >>> import tempfile
        >>> from maplang import Field, Grid, StaticFramework, StaticModel
        >>> class M(StaticModel):
        ...     def initial(self):
        ...         g = Grid.from_origin(0, 10, 10, (1, 1), crs="EPSG:32643")
        ...         self.path = self.report(Field.full(1.0, g), "h")
        >>> m = M()
        >>> StaticFramework(m, out=tempfile.mkdtemp(), quiet=True).run()
        0
        >>> m.path.name
        'h.tif'
        """
        ctx = context(self)
        if ctx.phase is None:
            raise FrameworkError(
                f"report({name!r}) called outside a run; run the model through a framework "
                f"(python -m maplang model.py, or DynamicFramework(model, ...).run())"
            )
        if ctx.batch is not None and ctx.phase in ("initial", "dynamic"):
            raise FrameworkError(
                f"report({name!r}) inside a batch of samples: a batch-capable model collects "
                f"its per-sample maps with collect(); run with --batch 1 for per-sample reports"
            )
        if ctx.dry or (
            ctx.in_mc
            and ctx.sample is not None
            and ctx.phase in ("initial", "dynamic")
            and ctx.sample_reports is not None
            and os.fspath(name) not in ctx.sample_reports
        ):
            return None
        if not isinstance(variable, Field):
            raise TypeError(f"report({name!r}): expected a Field, got {type(variable).__name__}")
        path = self._output_path(name)
        tags = {"model": type(self).__name__}
        try:
            tags["parameters"] = json.dumps(resolved_values(self), default=str)
        except TypeError:  # pragma: no cover - parameter values are JSON-able by construction
            pass
        if ctx.phase == "dynamic":
            tags["step"] = ctx.step
        if ctx.in_mc and ctx.sample is not None and ctx.phase in ("initial", "dynamic"):
            tags["sample"] = ctx.sample
        return _report(variable, path, tags=tags)

    # -- time (meaningful for dynamic models; a static pass is step 0) -------------------------
    def stop(self) -> None:
        """End the time loop after the current time step (a stopping rule).

        Returns
        -------
        None

        Examples
        --------
        >>> from maplang import DynamicFramework, DynamicModel
        >>> class M(DynamicModel):
        ...     def initial(self):
        ...         self.steps = 0
        ...     def dynamic(self):
        ...         self.steps += 1
        ...         if self.currentTimeStep() == 3:
        ...             self.stop()
        >>> m = M()
        >>> DynamicFramework(m, 10, quiet=True).run()
        0
        >>> m.steps
        3
        """
        context(self).stopped = True

    def _message(self, text: str) -> None:
        ctx = context(self)
        if ctx.progress is not None:
            ctx.progress.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)


def run_pass(model, spec: dict, progress: bool = False) -> None:
    """Run ``initial`` (and for a dynamic spec the time loop of ``dynamic``) once.

    Every framework (and each Monte Carlo sample, and each FOSM re-run) goes through it.

    Parameters
    ----------
    model : ModelBase
        The model.
    spec : dict
        ``{"kind": "static"}`` or ``{"kind": "dynamic", "first": f, "last": l}``.
    progress : bool
        Show a progress bar over the time steps (unless the run is quiet).

    Returns
    -------
    None

    Raises
    ------
    ParameterError
        A parameter's run-time check fails (e.g. a missing :class:`Path`).

    Examples
    --------
    >>> from maplang import DynamicModel
    >>> class Count(DynamicModel):
    ...     def initial(self):
    ...         self.n = 0
    ...     def dynamic(self):
    ...         self.n += 1
    >>> m = Count()
    >>> run_pass(m, {"kind": "dynamic", "first": 1, "last": 4})
    >>> m.n
    4
    """
    ctx = context(model)
    check_run_parameters(model)
    ctx.timeseries = []
    ctx.stopped = False
    ctx.step = 0
    if spec["kind"] == "dynamic":
        ctx.first_step, ctx.last_step = spec["first"], spec["last"]
    ctx.phase = "initial"
    try:
        model.initial()
        if spec["kind"] == "dynamic":
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(
                    total=ctx.last_step - ctx.first_step + 1,
                    desc="time steps",
                    unit="step",
                    file=sys.stderr,
                    disable=ctx.quiet,
                )
                ctx.progress = bar
            ctx.phase = "dynamic"
            try:
                for step in range(ctx.first_step, ctx.last_step + 1):
                    ctx.step = step
                    model.dynamic()
                    if bar is not None:
                        bar.update(1)
                    if ctx.stopped:
                        break
            finally:
                if bar is not None:
                    bar.close()
                ctx.progress = None
        ctx.phase = "end"
        for ts in ctx.timeseries:
            ts.write()
    finally:
        ctx.phase = None
