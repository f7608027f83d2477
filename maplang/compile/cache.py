"""Generated-source cache: one importable .py file per distinct generated module.

Numba can cache only functions defined in a file, so the generated source is written to
``<cache dir>/mlf_<hash>.py`` and imported from there, with ``cache=True`` kernels: Numba
stores their machine code next to it (``__pycache__``), and a later process with the same
graph loads that instead of compiling. The hash covers the generated source, the source of
the kernels it calls (:data:`maplang.compile.inline.SOURCE_HASH`), the Numba version and the
LLVM options of :mod:`.llvm_options`, so an edited kernel, another Numba or other options give
a new file. Function names embed the hash.

Cache dir: ``$MAPLANG_CACHE_DIR`` if set, else ``~/.cache/maplang/fused``; if that is not
writable, a per-user directory under the system temp dir.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

import numba

from .codegen import HASH
from .inline import SOURCE_HASH
from .llvm_options import apply as llvm_options

__all__ = ["cache_dir", "load"]

_MODULES: dict[str, object] = {}


def cache_dir() -> Path:
    """The directory for generated modules (created if needed).

    Returns
    -------
    pathlib.Path
        ``$MAPLANG_CACHE_DIR/fused`` if that variable is set, else
        ``~/.cache/maplang/fused``, else ``<temp dir>/maplang-fused-<uid>``: the first that
        can be created and written.

    Raises
    ------
    OSError
        None of them is writable.

    Examples
    --------
    >>> cache_dir().name in ("fused", f"maplang-fused-{os.getuid()}")
    True
    """
    env = os.environ.get("MAPLANG_CACHE_DIR")
    candidates = [Path(env) / "fused"] if env else []
    candidates.append(Path.home() / ".cache" / "maplang" / "fused")
    candidates.append(Path(tempfile.gettempdir()) / f"maplang-fused-{os.getuid()}")
    for d in candidates:
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    raise OSError("fused: no writable cache directory (set MAPLANG_CACHE_DIR)")


def source_key(source: str) -> str:
    """20 hex digits of the SHA-256 of ``source``, the inlined kernels' source, Numba's
    version and the LLVM options (:mod:`.llvm_options`): the name of the cached module.

    Parameters
    ----------
    source : str
        Generated source (with ``HASH`` not yet replaced).

    Returns
    -------
    str
        The key.

    Examples
    --------
    >>> key = source_key("x = 1")
    >>> len(key), key == source_key("x = 1"), key == source_key("x = 2")
    (20, True, False)
    """
    h = hashlib.sha256()
    for part in (source, SOURCE_HASH, numba.__version__, llvm_options()):
        h.update(part.encode())
    return h.hexdigest()[:20]


def load(source: str):
    """Import the module of ``source``, writing it to the cache directory first if needed.

    ``HASH`` in ``source`` is replaced by :func:`source_key` (unique function names); the file
    is written atomically (concurrent writers of one key write the same text), and a module
    already imported in this process is returned as it is.

    Parameters
    ----------
    source : str
        Generated Python source (:func:`~maplang.compile.codegen.generate`).

    Returns
    -------
    module : module
        The imported module, registered in ``sys.modules`` as ``maplang_fused_<key>``.
    path : pathlib.Path
        Its file, ``<cache dir>/mlf_<key>.py``.

    Examples
    --------
    >>> mod, path = load(f"NAME = 'mlf_{HASH}'")
    >>> mod.NAME == path.stem, load(f"NAME = 'mlf_{HASH}'")[0] is mod
    (True, True)
    """
    key = source_key(source)
    text = source.replace(HASH, key)
    if key in _MODULES:
        mod = _MODULES[key]
        return mod, Path(mod.__file__)
    path = cache_dir() / f"mlf_{key}.py"
    if not path.exists() or path.read_text() != text:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".mlf_", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)  # atomic: concurrent writers of one key write the same text
    name = f"maplang_fused_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _MODULES[key] = mod
    return mod, path
