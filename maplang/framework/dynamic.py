"""Dynamic models: ``initial()`` then ``dynamic()`` once per time step (PCRaster's
DynamicModel/DynamicFramework)."""

from __future__ import annotations

from pathlib import Path

from .base import FrameworkError, ModelBase, context, run_pass

__all__ = ["DynamicModel", "DynamicFramework"]


class DynamicModel(ModelBase):
    """A time-stepping model: override ``initial()`` and ``dynamic()``.

    ``default_steps``: number of time steps when ``--steps`` is not given on the command line.
    ``currentTimeStep()`` is 1-based (``firstTimeStep()`` .. ``nrTimeSteps()``); ``stop()``
    ends the loop after the current step.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from maplang import DynamicFramework, DynamicModel, Field, Grid
    >>> class Decay(DynamicModel):
    ...     def initial(self):
    ...         self.h = Field.full(8.0, Grid.from_origin(0, 10, 10, (1, 1)))
    ...     def dynamic(self):
    ...         self.h = self.h * 0.5
    ...         self.report(self.h, "h")
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> DynamicFramework(Decay(), lastTimeStep=3, out=out, quiet=True).run()
    0
    >>> sorted(p.name for p in out.iterdir())
    ['h_0001.tif', 'h_0002.tif', 'h_0003.tif']
    """

    default_steps: int | None = None

    def initial(self):
        """Set up the state (override)."""

    def dynamic(self):
        """Advance one time step (override)."""

    def currentTimeStep(self) -> int:
        """The current time step, firstTimeStep() .. nrTimeSteps() (0 in initial())."""
        return context(self).step

    def nrTimeSteps(self) -> int:
        """The last time step of the run (PCRaster's name; it is not a count when
        firstTimeStep() > 1)."""
        return context(self).last_step

    def firstTimeStep(self) -> int:
        return context(self).first_step

    def timeSteps(self) -> range:
        """``range(firstTimeStep(), nrTimeSteps() + 1)``."""
        ctx = context(self)
        return range(ctx.first_step, ctx.last_step + 1)


class DynamicFramework:
    """Runs a :class:`DynamicModel`: ``DynamicFramework(model, lastTimeStep, firstTimestep).run()``.

    Parameters
    ----------
    userModel : DynamicModel
    lastTimeStep : int
        The last time step.
    firstTimestep : int
        The first time step (>= 1).
    out : str or Path, optional
        Output folder (default: the current directory, as PCRaster writes there).
    quiet : bool
        No progress bar (tqdm on stderr otherwise).
    """

    kind = "dynamic"

    def __init__(self, userModel, lastTimeStep=0, firstTimestep=1, *, out=None, quiet=False):
        if not isinstance(userModel, DynamicModel):
            raise FrameworkError(
                f"DynamicFramework needs a model derived from DynamicModel, got "
                f"{type(userModel).__name__}"
            )
        if type(userModel).dynamic is DynamicModel.dynamic:
            raise FrameworkError(
                f"Cannot run dynamic framework: {type(userModel).__name__} does not implement "
                f"dynamic()"
            )
        for what, v in (("lastTimeStep", lastTimeStep), ("firstTimestep", firstTimestep)):
            if not isinstance(v, int) or isinstance(v, bool):
                raise FrameworkError(f"DynamicFramework: {what} must be an int, got {v!r}")
        if firstTimestep < 1:
            raise FrameworkError(
                f"DynamicFramework: firstTimestep must be >= 1, got {firstTimestep}"
            )
        if lastTimeStep < firstTimestep:
            raise FrameworkError(
                f"DynamicFramework: lastTimeStep ({lastTimeStep}) must be >= firstTimestep "
                f"({firstTimestep})"
            )
        self._model = userModel
        self._first, self._last = firstTimestep, lastTimeStep
        ctx = context(userModel)
        ctx.out_dir = Path(out) if out is not None else Path.cwd()
        ctx.quiet = quiet
        ctx.first_step, ctx.last_step = firstTimestep, lastTimeStep

    def _userModel(self):
        return self._model

    def spec(self) -> dict:
        return {"kind": "dynamic", "first": self._first, "last": self._last}

    def setQuiet(self, quiet=True):
        """No progress bar."""
        context(self._model).quiet = quiet

    def run(self):
        """Run ``initial()`` and the time loop; returns 0 like PCRaster."""
        ctx = context(self._model)
        ctx.out_dir.mkdir(parents=True, exist_ok=True)
        run_pass(self._model, self.spec(), progress=True)
        return 0
