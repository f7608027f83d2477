"""A stand-in internal module for tests/test_docstrings.py: what its rule accepts and flags."""

__all__ = ["Exported", "exported_full", "exported_summary_only"]


def exported_full(x):
    """Twice ``x``.

    Parameters
    ----------
    x : float
        A number.

    Returns
    -------
    float
        ``2 x``.

    Examples
    --------
    >>> exported_full(2.0)
    4.0
    """
    return 2.0 * x


def exported_summary_only(x):
    """Twice ``x``, with no sections (flagged: it is in ``__all__``)."""
    return 2.0 * x


class Exported:
    """A class in ``__all__``, fully documented.

    Examples
    --------
    >>> Exported().method(1.0)
    2.0
    """

    def method(self, x):
        """Twice ``x``, with no sections (flagged: its class is in ``__all__``)."""
        return 2.0 * x


def helper_with_summary(x):
    """Twice ``x`` (accepted: not in ``__all__``, a docstring suffices)."""
    return 2.0 * x


def helper_bare(x):
    return 2.0 * x


class Helper:
    """Not in ``__all__``: its methods need a docstring only."""

    def run(self, x):
        """Twice ``x``."""
        return 2.0 * x
