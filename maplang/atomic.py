"""The one atomic writer: every output file goes through :func:`atomic_path`.

A file is written under a temporary name in the target's folder, checked, flushed to disk
(fsync), then renamed over the target, so a crash, a full disk or a failed write never leaves
a half-written file under the final name and an existing file is replaced whole.

Checks before the rename: the temporary file exists and is not empty, and the caller's
``check(tmp)`` passes (:func:`maplang.io.report` re-opens the GeoTIFF and reads it back,
because libtiff may report "no space" without rasterio raising). On any failure the
temporary file is removed, and an ``OSError`` (disk full, permission, read-only disk) becomes
:class:`~maplang.errors.OutputWriteError` naming the target, never the temporary name.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from pathlib import Path

from .errors import OutputWriteError, gdal_message

__all__ = [
    "atomic_path",
    "recording_writes",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_write_csv",
]


_RECORDERS: list[set] = []


@contextlib.contextmanager
def recording_writes():
    """Record the files :func:`atomic_path` installs within the block.

    The model framework uses it to remove the outputs of a failed run. Blocks may nest; each
    records every file installed while it is open.

    Yields
    ------
    set of pathlib.Path
        A set that fills with the resolved path of each file installed in the block.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with recording_writes() as written:
    ...         _ = atomic_write_text(Path(d) / "a.txt", "x")
    ...     sorted(p.name for p in written)
    ['a.txt']
    """
    written: set = set()
    _RECORDERS.append(written)
    try:
        yield written
    finally:
        _RECORDERS.remove(written)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_path(path, directory: bool = False) -> None:
    """fsync a file (errors propagate: a failed fsync means the data may not be on disk) or a
    folder (best effort: not every platform opens folders)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        if directory:  # pragma: no cover - platforms without directory fds
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


_HINTS = {
    28: "the disk is full: free space or write to another --out",
    122: "disk quota exceeded: free space or write to another --out",
    13: "permission denied: write to a folder you own (--out)",
    30: "read-only file system: write to another --out",
}


def _write_error(target: Path, exc: BaseException) -> OutputWriteError:
    err = getattr(exc, "errno", None)
    what = getattr(exc, "strerror", None) or gdal_message(exc)
    hint = _HINTS.get(err) or f"check the free space and permissions of {target.parent}"
    return OutputWriteError(f"cannot write {target}: {what}" + (f" ({hint})" if hint else ""))


@contextlib.contextmanager
def atomic_path(path, check=None):
    """Context manager yielding a temporary path to write ``path`` through.

    Write the whole file to the yielded path (any library: rasterio, numpy, open()); on a
    clean exit it is checked (not empty; ``check(tmp)`` when given, which raises on a bad
    file), fsynced and renamed to ``path``; on an exception it is removed and the exception
    propagates, an ``OSError`` as :class:`OutputWriteError` naming ``path``. The parent
    folder is created if missing.

    Parameters
    ----------
    path : str or os.PathLike
        The final file name.
    check : callable, optional
        ``check(tmp)`` is called on the written temporary file before the rename and raises
        when the file is bad (the target is then left as it was).

    Yields
    ------
    pathlib.Path
        The temporary path (in ``path``'s folder) to write.

    Raises
    ------
    OutputWriteError
        The file cannot be written (disk full, permissions, a folder in the way) or the
        writer left no file or an empty one.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     target = Path(d) / "sub" / "out.txt"
    ...     with atomic_path(target) as tmp:
    ...         _ = tmp.write_text("hello")
    ...     print(target.read_text(), sorted(p.name for p in target.parent.iterdir()))
    hello ['out.txt']
    >>> with tempfile.TemporaryDirectory() as d:
    ...     target = Path(d) / "empty.txt"
    ...     try:
    ...         with atomic_path(target) as tmp:
    ...             pass  # writes nothing: the empty temporary file is refused
    ...     except OutputWriteError as exc:
    ...         print(type(exc).__name__, target.exists(), list(Path(d).iterdir()))
    OutputWriteError False []
    """
    path = Path(path)
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputWriteError(f"cannot write {path}: {parent} is a file, not a folder")
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_dir():
            raise OutputWriteError(f"cannot write {path}: it is a folder")
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OutputWriteError:
        raise
    except OSError as exc:
        raise _write_error(path, exc) from exc
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get normal file modes
        yield Path(tmp)
        if not os.path.exists(tmp):
            raise OutputWriteError(f"cannot write {path}: the writer left no file")
        if os.path.getsize(tmp) == 0:
            raise OutputWriteError(
                f"cannot write {path}: the written file is empty (disk full? check the free "
                f"space of {path.parent})"
            )
        if check is not None:
            check(Path(tmp))
        _fsync_path(tmp)
        os.replace(tmp, path)
        for rec in _RECORDERS:
            rec.add(path.resolve())
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OutputWriteError):
            raise _write_error(path, exc) from exc
        raise
    _fsync_path(path.parent, directory=True)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`).

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder is created if missing.
    data : bytes
        The whole file content (not empty).

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     atomic_write_bytes(Path(d) / "b.bin", bytes([0, 255])).read_bytes() == bytes([0, 255])
    True
    """
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder is created if missing.
    text : str
        The whole file content (not empty).

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     atomic_write_text(Path(d) / "t.txt", "Höhe").read_bytes().decode("utf-8")
    'Höhe'
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, obj, indent: int = 2) -> Path:
    """Write ``obj`` as JSON (with a final newline) to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder is created if missing.
    obj : object
        Anything :func:`json.dumps` accepts.
    indent : int, optional
        JSON indentation (default 2).

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     atomic_write_json(Path(d) / "o.json", {"a": 1}, indent=None).read_text().splitlines()
    ['{"a": 1}']
    """
    return atomic_write_text(path, json.dumps(obj, indent=indent) + "\n")


def atomic_write_csv(path, rows, header=None) -> Path:
    """Write ``rows`` (sequences, or dicts when ``header`` names their keys) as CSV, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder is created if missing.
    rows : sequence of sequence or sequence of dict
        The data rows; dicts are written in ``header``'s key order.
    header : sequence of str, optional
        Column names, written as the first row.

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = atomic_write_csv(Path(d) / "r.csv", [{"x": 1, "y": 2.5}], header=["x", "y"])
    ...     p.read_text().splitlines()
    ['x,y', '1,2.5']
    """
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
