"""Static models: one pass through ``initial()`` (PCRaster's StaticModel/StaticFramework)."""

from __future__ import annotations

from pathlib import Path

from .base import FrameworkError, ModelBase, context, run_pass

__all__ = ["StaticModel", "StaticFramework"]


class StaticModel(ModelBase):
    """A one-shot model: override ``initial()``; ``report()`` writes ``OUT/name.tif``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from maplang import Field, Grid, StaticFramework, StaticModel
    >>> class Flat(StaticModel):
    ...     def initial(self):
    ...         self.report(Field.full(1.0, Grid.from_origin(0, 10, 10, (1, 1))), "one")
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> StaticFramework(Flat(), out=out).run()
    0
    >>> (out / "one.tif").is_file()
    True
    """

    def initial(self):
        """The model (override); run once.

        Returns
        -------
        None

        Examples
        --------
        See :class:`StaticModel`.
        """


class StaticFramework:
    """Runs a :class:`StaticModel` once: ``StaticFramework(model).run()``.

    Parameters
    ----------
    userModel : StaticModel
    out : str or Path, optional
        Output folder (default: the current directory, as PCRaster writes there).
    quiet : bool
        No progress output.

    Raises
    ------
    FrameworkError
        Not a model, or no ``initial()``.

    Examples
    --------
    See :class:`StaticModel`.
    """

    kind = "static"

    def __init__(self, userModel, *, out=None, quiet=False):
        if not isinstance(userModel, ModelBase):
            raise FrameworkError(
                f"StaticFramework needs a model derived from StaticModel, got "
                f"{type(userModel).__name__}"
            )
        if type(userModel).initial is StaticModel.initial:
            raise FrameworkError(
                f"Cannot run static framework: {type(userModel).__name__} does not implement "
                f"initial()"
            )
        self._model = userModel
        ctx = context(userModel)
        ctx.out_dir = Path(out) if out is not None else Path.cwd()
        ctx.quiet = quiet

    def _userModel(self):
        return self._model

    def spec(self) -> dict:
        """What a run pass needs to know about this framework (sent to Monte Carlo workers).

        Returns
        -------
        dict
            ``{"kind": "static"}``.

        Examples
        --------
        >>> class M(StaticModel):
        ...     def initial(self):
        ...         pass
        >>> StaticFramework(M()).spec()
        {'kind': 'static'}
        """
        return {"kind": "static"}

    def setQuiet(self, quiet=True):
        """Switch the progress output off (PCRaster's ``setQuiet``).

        Parameters
        ----------
        quiet : bool
            True: no progress output.

        Returns
        -------
        None

        Examples
        --------
        See :class:`StaticModel`.
        """
        context(self._model).quiet = quiet

    def run(self):
        """Run ``initial()`` once.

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
        See :class:`StaticModel`.
        """
        ctx = context(self._model)
        ctx.out_dir.mkdir(parents=True, exist_ok=True)
        run_pass(self._model, self.spec())
        return 0
