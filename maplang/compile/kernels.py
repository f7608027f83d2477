"""The scalar kernels of :mod:`maplang.ops.local` as inlinable Numba functions.

Generated fused kernels call these, so eager and fused evaluation share one implementation
of every cellwise law (same operations in the same order: bit-identical results, same MV
rules). ``KERNELS`` maps each kernel's name (``_k_add``, ...) to its ``njit(inline='always')``
version; ``SOURCE_HASH`` hashes the source of every module the generated code depends on, so
an edited kernel invalidates the generated-source cache.
"""

from __future__ import annotations

import hashlib
import inspect

from numba import njit

from ..ops import _kernel, focal, local
from . import cells

KERNELS = {
    name: njit(inline="always")(obj._py)
    for name, obj in vars(local).items()
    if isinstance(obj, local._LazyUfunc)
}
globals().update(KERNELS)


def _source_hash() -> str:
    h = hashlib.sha256()
    for mod in (local, focal, _kernel, cells):
        h.update(inspect.getsource(mod).encode())
    return h.hexdigest()[:16]


SOURCE_HASH = _source_hash()
