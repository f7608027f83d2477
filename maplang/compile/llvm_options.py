"""LLVM options that let the loop vectoriser take maplang's many-array kernels.

A fused stage reads 20-40 arrays and writes up to a dozen. Numba cannot tell LLVM that
they do not overlap, so LLVM's loop vectoriser guards the vector loop with run-time
overlap checks, one per pair of a written and another array. Above
``-vectorize-memory-check-threshold`` checks (LLVM's default 128) it gives up and leaves
the whole column loop scalar ("loop not vectorized: too many memory checks needed"). The
checks run once per row, so a higher limit costs nothing measurable and lets the heavy
runout stages run 3-4x faster on AVX2/AVX-512 machines.

The checks are exact: where arrays do overlap, the scalar loop runs, and vectorising
element-wise IEEE arithmetic without fast-math changes no bits (in-order reductions stay
scalar). An output written over one of its own inputs would always overlap, so
:class:`~maplang.compile.runtime.Executable` writes such outputs into a reused buffer.

The options are process-wide LLVM settings: they also apply to any other Numba code the
process compiles, with the same exactness. They are part of the fused cache key, so a
kernel compiled under other options is not reused.
"""

from __future__ import annotations

import llvmlite.binding as llvm

__all__ = ["OPTIONS", "apply"]

#: LLVM command-line options set before maplang compiles anything
OPTIONS = ("-vectorize-memory-check-threshold=4096",)

_applied = False


def apply() -> str:
    """Set :data:`OPTIONS` in this process's LLVM (once).

    Returns
    -------
    str
        The options, space separated (a part of the fused cache key).

    Examples
    --------
    >>> apply() == apply() == " ".join(OPTIONS)
    True
    """
    global _applied
    if not _applied:
        for option in OPTIONS:
            llvm.set_option("maplang", option)
        _applied = True
    return " ".join(OPTIONS)
