"""The one atomic writer: every output file goes through :func:`atomic_path`.

A file is written under a temporary name in the target's folder, flushed to disk (fsync),
then renamed over the target, so a crash never leaves a half-written file under the final
name and an existing file is replaced whole. On any failure the temporary file is removed.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from pathlib import Path

__all__ = [
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_write_csv",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_path(path, directory: bool = False) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path):
    """Context manager yielding a temporary path to write ``path`` through.

    Write the whole file to the yielded path (any library: rasterio, numpy, open()); on a
    clean exit it is fsynced and renamed to ``path``; on an exception it is removed and the
    exception propagates. The parent folder is created if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get normal file modes
    try:
        yield Path(tmp)
        _fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_path(path.parent, directory=True)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, obj, indent: int = 2) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically; returns the path."""
    return atomic_write_text(path, json.dumps(obj, indent=indent) + "\n")


def atomic_write_csv(path, rows, header=None) -> Path:
    """Write ``rows`` (sequences, or dicts when ``header`` names their keys) as CSV."""
    buf = io.StringIO(newline="")
    if header is not None and rows and isinstance(rows[0], dict):
        w = csv.DictWriter(buf, fieldnames=list(header))
        w.writeheader()
        w.writerows(rows)
    else:
        w = csv.writer(buf)
        if header is not None:
            w.writerow(header)
        w.writerows(rows)
    return atomic_write_text(path, buf.getvalue())
