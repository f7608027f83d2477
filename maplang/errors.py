"""The error classes a user of maplang sees.

Every error caused by a bad input or a bad environment (a file, a parameter, a grid, a
disk) derives from :class:`InputError`. The CLI turns any ``InputError`` into a one- or
two-line message naming the input and exit status 2, without a traceback (``--debug``
shows it).
"""

from __future__ import annotations


class InputError(ValueError):
    """A bad input (file, parameter, grid, CRS, polygon, ...) or environment (disk, path).

    The message names the input and says what was expected.
    """
