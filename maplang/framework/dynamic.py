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
        """Set up the state, before the first time step (override).

        Returns
        -------
        None

        Examples
        --------
        See :class:`DynamicModel`.
        """

    def dynamic(self):
        """Advance one time step (override); called for every step of the run.

        Returns
        -------
        None

        Examples
        --------
        See :class:`DynamicModel`.
        """

    def currentTimeStep(self) -> int:
        """The current time step, ``firstTimeStep() .. nrTimeSteps()``.

        Returns
        -------
        int
            0 in ``initial()``.

        Examples
        --------
        >>> from maplang import DynamicFramework, DynamicModel
        >>> class M(DynamicModel):
        ...     def initial(self):
        ...         self.seen = []
        ...     def dynamic(self):
        ...         self.seen.append((self.currentTimeStep(), self.firstTimeStep(),
        ...                           self.nrTimeSteps(), list(self.timeSteps())))
        >>> m = M()
        >>> DynamicFramework(m, lastTimeStep=3, firstTimestep=2, quiet=True).run()
        0
        >>> m.seen
        [(2, 2, 3, [2, 3]), (3, 2, 3, [2, 3])]
        """
        return context(self).step

    def nrTimeSteps(self) -> int:
        """The last time step of the run (PCRaster's name: not a count when firstTimeStep() > 1).

        Returns
        -------
        int

        Examples
        --------
        >>> from maplang import DynamicFramework, DynamicModel
        >>> class M(DynamicModel):
        ...     def initial(self):
        ...         self.seen = []
        ...     def dynamic(self):
        ...         self.seen.append((self.currentTimeStep(), self.firstTimeStep(),
        ...                           self.nrTimeSteps(), list(self.timeSteps())))
        >>> m = M()
        >>> DynamicFramework(m, lastTimeStep=3, firstTimestep=2, quiet=True).run()
        0
        >>> m.seen
        [(2, 2, 3, [2, 3]), (3, 2, 3, [2, 3])]
        """
        return context(self).last_step

    def firstTimeStep(self) -> int:
        """The first time step of the run (1 unless the framework was given another).

        Returns
        -------
        int

        Examples
        --------
        >>> from maplang import DynamicFramework, DynamicModel
        >>> class M(DynamicModel):
        ...     def initial(self):
        ...         self.seen = []
        ...     def dynamic(self):
        ...         self.seen.append((self.currentTimeStep(), self.firstTimeStep(),
        ...                           self.nrTimeSteps(), list(self.timeSteps())))
        >>> m = M()
        >>> DynamicFramework(m, lastTimeStep=3, firstTimestep=2, quiet=True).run()
        0
        >>> m.seen
        [(2, 2, 3, [2, 3]), (3, 2, 3, [2, 3])]
        """
        return context(self).first_step

    def timeSteps(self) -> range:
        """The run's time steps, ``range(firstTimeStep(), nrTimeSteps() + 1)``.

        Returns
        -------
        range

        Examples
        --------
        >>> from maplang import DynamicFramework, DynamicModel
        >>> class M(DynamicModel):
        ...     def initial(self):
        ...         self.seen = []
        ...     def dynamic(self):
        ...         self.seen.append((self.currentTimeStep(), self.firstTimeStep(),
        ...                           self.nrTimeSteps(), list(self.timeSteps())))
        >>> m = M()
        >>> DynamicFramework(m, lastTimeStep=3, firstTimestep=2, quiet=True).run()
        0
        >>> m.seen
        [(2, 2, 3, [2, 3]), (3, 2, 3, [2, 3])]
        """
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

    Raises
    ------
    FrameworkError
        Not a DynamicModel, no ``dynamic()``, or steps that are not ints with
        ``1 <= firstTimestep <= lastTimeStep``.

    Examples
    --------
    See :class:`DynamicModel`.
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
        """What a run pass needs to know about this framework (sent to Monte Carlo workers).

        Returns
        -------
        dict
            ``{"kind": "dynamic", "first": f, "last": l}``.

        Examples
        --------
        >>> class M(DynamicModel):
        ...     def dynamic(self):
        ...         pass
        >>> DynamicFramework(M(), 5).spec()
        {'kind': 'dynamic', 'first': 1, 'last': 5}
        """
        return {"kind": "dynamic", "first": self._first, "last": self._last}

    def setQuiet(self, quiet=True):
        """Switch the progress bar off (PCRaster's ``setQuiet``).

        Parameters
        ----------
        quiet : bool
            True: no progress bar.

        Returns
        -------
        None

        Examples
        --------
        See :class:`DynamicModel`.
        """
        context(self._model).quiet = quiet

    def run(self):
        """Run ``initial()`` and the time loop (until the last step or ``stop()``).

        Returns
        -------
        int
            0, like PCRaster.

        Raises
        ------
        InputError
            Bad input met by the model (a parameter, a file).

        Examples
        --------
        See :class:`DynamicModel`.
        """
        ctx = context(self._model)
        ctx.out_dir.mkdir(parents=True, exist_ok=True)
        run_pass(self._model, self.spec(), progress=True)
        return 0
