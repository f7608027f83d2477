"""Fused map algebra: ``@fused`` compiles a function of maplang operators into Numba kernels.

Modules: :mod:`.node` (symbolic values and nodes recorded while tracing), :mod:`.trace`
(running the user's function on symbolic Fields), :mod:`.plan` (stages, inlining and
scratch buffers), :mod:`.inline` (kernel source inlining), :mod:`.codegen` (Python/Numba
source for the CPU backend), :mod:`.cells` (3x3 focal cell functions), :mod:`.cache`
(the generated-source file cache), :mod:`.gencache` (generated source by traced graph),
:mod:`.runtime` (running a compiled plan), :mod:`.batch` (a leading sample axis),
:mod:`.cuda` (numba.cuda backend), :mod:`.finite` (the input check of the finite mode,
``@fused(finite=True)``) and :mod:`.api` (the decorator); :mod:`.llvm_options` the LLVM
settings its kernels need. See docs/fused.md.

The package imports its heavy modules lazily so that :mod:`maplang.field` and the operator
modules can import :mod:`.node` for their tracing hooks. Importing it sets the LLVM options
of :mod:`.llvm_options` (the vectoriser's overlap-check limit) for the process.
"""

from .llvm_options import apply as _apply_llvm_options
from .node import FusedTraceError

_apply_llvm_options()

__all__ = ["FieldBatch", "FusedTraceError", "current_device", "fused", "set_device"]


def __getattr__(name):
    if name in ("fused", "set_device", "current_device"):
        from . import api

        return getattr(api, name)
    if name == "FieldBatch":
        from .batch import FieldBatch

        return FieldBatch
    raise AttributeError(f"module 'maplang.compile' has no attribute {name!r}")
