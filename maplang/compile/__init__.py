"""Fused map algebra: ``@fused`` compiles a function of maplang operators into Numba kernels.

Modules: :mod:`.node` (symbolic values and nodes recorded while tracing), :mod:`.trace`
(running the user's function on symbolic Fields), :mod:`.plan` (stages, inlining and
scratch buffers), :mod:`.codegen` (Python/Numba source for the CPU backend), :mod:`.cache`
(the generated-source file cache), :mod:`.runtime` (running a compiled plan) and
:mod:`.api` (the decorator). See docs/fused.md.

The package imports its heavy modules lazily so that :mod:`maplang.field` and the operator
modules can import :mod:`.node` for their tracing hooks.
"""

from .node import FusedTraceError

__all__ = ["FusedTraceError", "fused"]


def __getattr__(name):
    if name == "fused":
        from .api import fused

        return fused
    raise AttributeError(f"module 'maplang.compile' has no attribute {name!r}")
