"""Generated source remembered by traced graph, so a new process skips code generation.

Tracing and planning a function take tens of milliseconds; generating its source (inlining
the kernels, the branch-free AST passes) takes seconds for the runout sub-step. The source
is a deterministic function of the traced graph, its outputs, the backend and the code of
the generator, so :func:`graph_key` hashes exactly those, and :func:`generated` keeps
``(source, meta)`` of each key in ``<cache dir>/gen_<key>.pkl``.

What the key covers: every node's kind, dtype, operands and attributes (constants by their
exact ``repr``; scalar kernels and focal cell functions by module and name, their source being
in :data:`maplang.compile.inline.SOURCE_HASH`), the outputs, the backend's class and settings,
the source of every module of :mod:`maplang.compile` and the focal cell laws, Numba's version
and the LLVM options. Functions run in Python between kernels (``pyfn`` and eager nodes) are
not part of the generated source and are left out. A graph holding anything else the key
cannot spell out is generated as before, without the cache.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["generated", "graph_key"]

_CODE_HASH = None


class _Unkeyable(Exception):
    pass


def _code_hash() -> str:
    """SHA-256 of the generator's own source files (this package and the focal cell laws)."""
    global _CODE_HASH
    if _CODE_HASH is None:
        from .inline import SOURCE_HASH
        from .llvm_options import apply

        here = Path(__file__).parent
        h = hashlib.sha256()
        for path in sorted(here.glob("*.py")) + [here.parent / "ops" / "focal.py"]:
            h.update(path.name.encode())
            h.update(path.read_bytes())
        import numba

        for part in (SOURCE_HASH, numba.__version__, apply()):
            h.update(part.encode())
        _CODE_HASH = h.hexdigest()
    return _CODE_HASH


def _spell(v):
    """A deterministic text for an attribute value, or raise _Unkeyable."""
    if v is None or isinstance(v, (bool, int, str)):
        return repr(v)
    if isinstance(v, float):
        return "f" + repr(v)
    if isinstance(v, (np.generic,)):
        return f"{v.dtype}:{v.item()!r}"
    if isinstance(v, np.dtype):
        return f"dtype:{v}"
    if isinstance(v, (tuple, list)):
        return "(" + ",".join(_spell(x) for x in v) + ")"
    if isinstance(v, (set, frozenset)):
        return "{" + ",".join(sorted(_spell(x) for x in v)) + "}"
    if isinstance(v, dict):
        return "{" + ",".join(f"{k!r}:{_spell(v[k])}" for k in sorted(v)) + "}"
    if getattr(v, "_maplang_node", False):
        return f"#{v.id}"
    if hasattr(v, "__module__") and hasattr(v, "__qualname__") and callable(v):
        if "<lambda>" in v.__qualname__ or "<locals>" in v.__qualname__:
            raise _Unkeyable(v)
        return f"fn:{v.__module__}.{v.__qualname__}"
    if type(v).__name__ == "ValueScale":
        return f"vs:{v.value}"
    raise _Unkeyable(v)


def graph_key(nodes, outputs, backend, extra=()) -> str | None:
    """Key of the source :func:`~maplang.compile.codegen.generate` makes of a traced graph.

    Parameters
    ----------
    nodes : list of Node
        The traced graph's nodes.
    outputs : list of Output
        What the function returns.
    backend : Backend
        The code generator's target.
    extra : tuple, optional
        Further plain values the source depends on (the argument counts).

    Returns
    -------
    str or None
        40 hex digits, or None where the graph holds something the key cannot spell.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> from maplang.compile.codegen import Backend
    >>> from maplang.compile.trace import trace
    >>> x = Field.full(1.0, Grid.from_origin(0.0, 30.0, 10.0, (3, 3)))
    >>> def key(fn):
    ...     g, out, _ = trace(fn, [x], [2.0], {"a": ("F", 0), "b": ("N", 0)})
    ...     return graph_key(g.nodes, out, Backend())
    >>> key(lambda a, b: a * b + 1.0) == key(lambda a, b: a * b + 1.0)
    True
    >>> key(lambda a, b: a * b + 1.0) == key(lambda a, b: a * b + 2.0)
    False
    """
    h = hashlib.sha256(_code_hash().encode())
    try:
        for n in nodes:
            attrs = dict(n.attrs)
            if n.kind in ("pyfn", "eager"):  # run in Python: not in the source
                attrs = {k: v for k, v in attrs.items() if k not in ("fn", "call_args")}
            h.update(
                f"{n.id}|{n.kind}|{n.dtype}|{n.is_field}|{_spell([a.id for a in n.args])}|"
                f"{_spell(attrs)}\n".encode()
            )
        for o in outputs:
            h.update(
                f"out|{o.kind}|{None if o.node is None else o.node.id}|{_spell(o.scale)}|"
                f"{_spell(o.value)}\n".encode()
            )
        h.update(f"{type(backend).__module__}.{type(backend).__qualname__}".encode())
        h.update(_spell(sorted(vars(backend).items())).encode())
        h.update(_spell(tuple(extra)).encode())
    except _Unkeyable:
        return None
    return h.hexdigest()[:40]


def generated(key, make):
    """``(source, meta)`` of ``key`` from the cache directory, else ``make()``, stored.

    Parameters
    ----------
    key : str or None
        :func:`graph_key`; None calls ``make`` and stores nothing.
    make : callable
        Returns ``(source, meta)`` (:func:`~maplang.compile.codegen.generate`).

    Returns
    -------
    tuple
        ``(source, meta)``.

    Examples
    --------
    >>> calls = []
    >>> make = lambda: calls.append(1) or ("x = 1", {0: ("a",)})
    >>> generated(None, make), len(calls)
    (('x = 1', {0: ('a',)}), 1)
    """
    if key is None:
        return make()
    from .cache import cache_dir

    path = cache_dir() / f"gen_{key}.pkl"
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except (OSError, EOFError, pickle.UnpicklingError, ValueError, TypeError):
        pass
    got = make()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".gen_", suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        pickle.dump(got, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)  # atomic: concurrent writers of one key write the same content
    return got
