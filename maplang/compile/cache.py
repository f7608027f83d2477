"""Generated-source cache: one importable .py file per distinct generated module.

Numba can cache only functions defined in a file, so the generated source is written to
``<cache dir>/mlf_<hash>.py`` and imported from there, with ``cache=True`` kernels: Numba
stores their machine code next to it (``__pycache__``), and a later process with the same
graph loads that instead of compiling. The hash covers the generated source, the source of
the kernels it calls (:data:`maplang.compile.kernels.SOURCE_HASH`) and the Numba version, so
an edited kernel or another Numba gives a new file. Function names embed the hash.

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
from .kernels import SOURCE_HASH

_MODULES: dict[str, object] = {}


def cache_dir() -> Path:
    """The directory for generated modules (created if needed)."""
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
    h = hashlib.sha256()
    for part in (source, SOURCE_HASH, numba.__version__):
        h.update(part.encode())
    return h.hexdigest()[:20]


def load(source: str):
    """Import (writing it first if needed) the module of ``source``; returns (module, path)."""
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
