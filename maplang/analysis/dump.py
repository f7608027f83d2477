"""Reader for LIGGGHTS / LAMMPS text dump files (``dump custom`` / ``dump atom`` format).

A dump file holds one or more snapshots, each::

    ITEM: TIMESTEP
    1000
    ITEM: NUMBER OF ATOMS
    383
    ITEM: BOX BOUNDS ff pp ff          (or "xy xz yz ff pp ff" + a third number per line)
    0 0.123
    0 0.015
    0 0.0619
    ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz radius c_cn
    206 1 0.0025 2.7e-05 0.0039 ...

Columns are taken by name from the ``ITEM: ATOMS`` header, so any column order works.
Positions may be given as ``x y z`` (wrapped), ``xu yu zu`` (unwrapped) or ``xs ys zs``
(scaled to the box; orthogonal boxes only); :meth:`Snapshot.positions` returns metres in any
case. Rows are sorted by ``id`` when the column exists, so snapshots of one run line up.

Bad input raises :class:`DumpFormatError` naming the file and the line (1-based): a missing or
misspelt ITEM line, a non-integer timestep or atom count, too few box lines, a truncated atom
block, a row with the wrong number of fields or a non-numeric field, duplicate column names,
and (unless ``allow_empty=True``) a snapshot with zero atoms. Asking for a column the dump
lacks raises :class:`MissingColumnError` naming the file, the timestep and the columns it has.
"""

from __future__ import annotations

import glob
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = [
    "DumpFormatError",
    "MissingColumnError",
    "Snapshot",
    "read_dump",
    "read_dumps",
    "expand_dump_paths",
]

_INT_COLUMNS = {"id", "type", "mol", "proc", "procp1"}


class DumpFormatError(InputError):
    """A dump file is malformed; the message names the file and line.

    Parameters
    ----------
    path : str or Path
        The dump file.
    line : int or None
        1-based line number, None for the whole file.
    message : str
        What is wrong.

    Examples
    --------
    >>> print(DumpFormatError("dump_0.txt", 4, "number of atoms must be an integer"))
    dump_0.txt, line 4: number of atoms must be an integer
    """

    def __init__(self, path, line: int | None, message: str):
        self.path = Path(path)
        self.line = line
        where = f"{path}, line {line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")


class MissingColumnError(InputError, KeyError):
    """A required per-atom column is absent from a dump.

    Examples
    --------
    >>> print(MissingColumnError("dump_0.txt: no per-atom column 'vx'"))  # not quoted
    dump_0.txt: no per-atom column 'vx'
    """

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


@dataclass
class Snapshot:
    """One timestep of a dump: box, boundary flags and per-atom columns (NumPy arrays).

    ``columns`` maps the header names to arrays of length ``natoms`` (int64 for id/type/mol,
    float64 otherwise). ``boundary`` is the three LAMMPS flag pairs, e.g. ``("ff", "pp", "ff")``;
    a dimension is periodic when its flag is ``pp``. ``tilt`` is ``(xy, xz, yz)`` for a
    triclinic box, else ``None``; for triclinic boxes ``box_lo``/``box_hi`` are the bounding
    box as LAMMPS writes it. ``line`` is the line of the ``ITEM: TIMESTEP`` header.

    Parameters
    ----------
    path : Path
        The dump file.
    line : int
        Line of the snapshot's ``ITEM: TIMESTEP`` header.
    timestep : int
        The DEM step number.
    box_lo, box_hi : numpy.ndarray
        (3,) box bounds, box units.
    boundary : tuple of str
        The three LAMMPS boundary flag pairs.
    columns : dict of str to numpy.ndarray
        Per-atom columns, rows sorted by ``id``.
    tilt : tuple of float, optional
        (xy, xz, yz) of a triclinic box.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> dump = pathlib.Path(tempfile.mkdtemp()) / "dump_0.txt"
    >>> _ = dump.write_text("\\n".join([
    ...     "ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "2",
    ...     "ITEM: BOX BOUNDS ff pp ff", "0 1", "0 0.1", "0 1",
    ...     "ITEM: ATOMS id type x y z vx vy vz radius",
    ...     "2 2 0.3 0.05 0.2 0 0 0 0.01", "1 1 0.1 0.05 0.2 1.5 0 0 0.01"]) + "\\n")
    >>> snap = read_dump(dump)[0]
    >>> snap.natoms, snap.names[:3], snap.periodic, snap.box_length.tolist()
    (2, ['id', 'type', 'x'], (False, True, False), [1.0, 0.1, 1.0])
    >>> snap["id"].tolist(), snap.has("vx", "vy"), snap.radius().tolist()
    ([1, 2], True, [0.01, 0.01])
    >>> snap.positions()[:, 0].tolist(), snap.velocities()[:, 0].tolist()
    ([0.1, 0.3], [1.5, 0.0])
    >>> snap.angular_velocities()  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.analysis.dump.MissingColumnError: ...: no angular velocity columns (omegax/omegay/...
    >>> snap.require("c_cn")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.analysis.dump.MissingColumnError: ...: missing column(s) c_cn; the dump has id, ...
    """

    path: Path
    line: int
    timestep: int
    box_lo: np.ndarray
    box_hi: np.ndarray
    boundary: tuple[str, str, str]
    columns: dict[str, np.ndarray] = field(repr=False)
    tilt: tuple[float, float, float] | None = None

    @property
    def natoms(self) -> int:
        """Number of atoms in the snapshot.

        Returns
        -------
        int

        Examples
        --------
        See :class:`Snapshot`.
        """
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def names(self) -> list[str]:
        """The per-atom column names, in the header's order.

        Returns
        -------
        list of str

        Examples
        --------
        See :class:`Snapshot`.
        """
        return list(self.columns)

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        """Whether x, y, z are periodic (flag ``pp``).

        Returns
        -------
        tuple of bool

        Examples
        --------
        See :class:`Snapshot`.
        """
        return tuple(b == "pp" for b in self.boundary)

    @property
    def box_length(self) -> np.ndarray:
        """Box edge lengths ``box_hi - box_lo``, box units.

        Returns
        -------
        numpy.ndarray
            Shape (3,).

        Examples
        --------
        See :class:`Snapshot`.
        """
        return self.box_hi - self.box_lo

    def has(self, *names: str) -> bool:
        """Whether every column in ``names`` is present.

        Parameters
        ----------
        *names : str
            Column names.

        Returns
        -------
        bool

        Examples
        --------
        See :class:`Snapshot`.
        """
        return all(n in self.columns for n in names)

    def _where(self) -> str:
        return f"{self.path} (timestep {self.timestep}, line {self.line})"

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise MissingColumnError(
                f"{self._where()}: no per-atom column {name!r}; the dump has "
                f"{', '.join(self.columns) or 'no columns'}"
            ) from None

    def require(self, *names: str) -> None:
        """Raise :class:`MissingColumnError` unless every column in ``names`` is present.

        Parameters
        ----------
        *names : str
            Column names.

        Returns
        -------
        None

        Raises
        ------
        MissingColumnError
            Naming the missing columns and those the dump has.

        Examples
        --------
        See :class:`Snapshot`.
        """
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise MissingColumnError(
                f"{self._where()}: missing column(s) {', '.join(missing)}; the dump has "
                f"{', '.join(self.columns) or 'no columns'}"
            )

    def _vector(self, options: Sequence[Sequence[str]], what: str) -> tuple[np.ndarray, str]:
        for names in options:
            if self.has(*names):
                return np.column_stack([self.columns[n] for n in names]), names[0]
        alts = " or ".join("/".join(o) for o in options)
        raise MissingColumnError(
            f"{self._where()}: no {what} columns ({alts}); the dump has "
            f"{', '.join(self.columns) or 'no columns'}"
        )

    def positions(self) -> np.ndarray:
        """Positions in box units: from x y z, xu yu zu, or scaled xs ys zs / xsu ysu zsu.

        Returns
        -------
        numpy.ndarray
            Shape (N, 3).

        Raises
        ------
        MissingColumnError
            No position columns.
        DumpFormatError
            Scaled coordinates in a triclinic box.

        Examples
        --------
        See :class:`Snapshot`.
        """
        pos, first = self._vector(
            (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs"), ("xsu", "ysu", "zsu")),
            "position",
        )
        if first.startswith("xs"):
            if self.tilt is not None and any(self.tilt):
                raise DumpFormatError(
                    self.path, self.line, "scaled coordinates in a triclinic box are not supported"
                )
            pos = self.box_lo + pos * self.box_length
        return pos

    def velocities(self) -> np.ndarray:
        """Translational velocities from vx vy vz (box units per time unit).

        Returns
        -------
        numpy.ndarray
            Shape (N, 3).

        Raises
        ------
        MissingColumnError
            No velocity columns.

        Examples
        --------
        See :class:`Snapshot`.
        """
        return self._vector((("vx", "vy", "vz"),), "velocity")[0]

    def angular_velocities(self) -> np.ndarray:
        """Angular velocities (rad per time unit) from omegax omegay omegaz (or wx wy wz).

        Returns
        -------
        numpy.ndarray
            Shape (N, 3).

        Raises
        ------
        MissingColumnError
            No angular velocity columns.

        Examples
        --------
        See :class:`Snapshot`.
        """
        opts = (("omegax", "omegay", "omegaz"), ("wx", "wy", "wz"))
        return self._vector(opts, "angular velocity")[0]

    def radius(self) -> np.ndarray:
        """Grain radii from ``radius`` (or ``diameter`` / 2), box units.

        Returns
        -------
        numpy.ndarray
            Shape (N,).

        Raises
        ------
        MissingColumnError
            Neither column.

        Examples
        --------
        See :class:`Snapshot`.
        """
        if "radius" in self.columns:
            return self.columns["radius"]
        if "diameter" in self.columns:
            return self.columns["diameter"] / 2.0
        raise MissingColumnError(
            f"{self._where()}: no radius or diameter column; the dump has {', '.join(self.columns)}"
        )


def _expect_item(lines, i, path, prefix) -> str:
    if i >= len(lines):
        raise DumpFormatError(path, i + 1, f"file ends where '{prefix}' was expected (truncated)")
    s = lines[i].strip()
    if not s.startswith(prefix):
        raise DumpFormatError(path, i + 1, f"expected '{prefix}', found {s[:60]!r}")
    return s


def _int_line(lines, i, path, what) -> int:
    if i >= len(lines):
        raise DumpFormatError(path, i + 1, f"file ends where the {what} was expected (truncated)")
    s = lines[i].strip()
    try:
        return int(s)
    except ValueError:
        raise DumpFormatError(path, i + 1, f"{what} must be an integer, found {s[:60]!r}") from None


def _parse_atoms(lines, start, n, ncol, path) -> np.ndarray:
    """Parse n rows of ncol numbers starting at line index ``start``."""
    block = lines[start : start + n]
    if len(block) < n:
        raise DumpFormatError(
            path,
            start + len(block),
            f"truncated atom block: {n} atom lines expected after line {start}, "
            f"file ends after {len(block)}",
        )
    tokens = " ".join(block).split()
    if len(tokens) == n * ncol:
        try:
            return np.array(tokens, dtype=np.float64).reshape(n, ncol)
        except ValueError:
            pass  # find the offending line below
    for k, row in enumerate(block):
        parts = row.split()
        if len(parts) != ncol:
            raise DumpFormatError(
                path, start + k + 1, f"atom line has {len(parts)} fields, the header names {ncol}"
            )
        try:
            [float(p) for p in parts]
        except ValueError:
            raise DumpFormatError(
                path, start + k + 1, f"non-numeric value in atom line {row.strip()[:80]!r}"
            ) from None
    raise DumpFormatError(path, start + 1, "could not parse the atom block")  # pragma: no cover


def read_dump(path, allow_empty: bool = False) -> list[Snapshot]:
    """All snapshots in one dump file, in file order. See the module doc for the errors.

    Parameters
    ----------
    path : str or Path
        LIGGGHTS/LAMMPS text dump.
    allow_empty : bool
        Accept a file without snapshots.

    Returns
    -------
    list of Snapshot

    Raises
    ------
    DumpFormatError
        An unreadable or malformed file (naming the file and line).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> dump = pathlib.Path(tempfile.mkdtemp()) / "dump_0.txt"
    >>> _ = dump.write_text("\\n".join([
    ...     "ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "2",
    ...     "ITEM: BOX BOUNDS ff pp ff", "0 1", "0 0.1", "0 1",
    ...     "ITEM: ATOMS id type x y z vx vy vz radius",
    ...     "2 2 0.3 0.05 0.2 0 0 0 0.01", "1 1 0.1 0.05 0.2 1.5 0 0 0.01"]) + "\\n")
    >>> [(s.timestep, s.natoms) for s in read_dump(dump)]
    [(0, 2)]
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DumpFormatError(path, None, f"cannot read dump file: {exc.strerror or exc}") from exc
    lines = text.splitlines()
    snaps: list[Snapshot] = []
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise DumpFormatError(path, None, "empty file (no 'ITEM: TIMESTEP')")
    while i < len(lines):
        if not lines[i].strip():  # blank lines between snapshots
            i += 1
            continue
        head = i + 1
        _expect_item(lines, i, path, "ITEM: TIMESTEP")
        step = _int_line(lines, i + 1, path, "timestep")
        _expect_item(lines, i + 2, path, "ITEM: NUMBER OF ATOMS")
        n = _int_line(lines, i + 3, path, "number of atoms")
        if n < 0:
            raise DumpFormatError(path, i + 4, f"number of atoms must be >= 0, found {n}")
        box = _expect_item(lines, i + 4, path, "ITEM: BOX BOUNDS").split()[3:]
        triclinic = len(box) >= 3 and box[:3] == ["xy", "xz", "yz"]
        flags = box[3:] if triclinic else box
        if len(flags) == 0:
            flags = ["pp", "pp", "pp"]  # old LAMMPS dumps without flags
        if len(flags) != 3:
            raise DumpFormatError(
                path, i + 5, f"BOX BOUNDS needs three boundary flags, found {' '.join(flags)!r}"
            )
        lo, hi, tilt = np.zeros(3), np.zeros(3), [0.0, 0.0, 0.0]
        for k in range(3):
            j = i + 5 + k
            if j >= len(lines):
                raise DumpFormatError(path, j + 1, "file ends inside BOX BOUNDS (truncated)")
            parts = lines[j].split()
            want = 3 if triclinic else 2
            if len(parts) != want:
                raise DumpFormatError(
                    path, j + 1, f"box bounds line needs {want} numbers, found {lines[j].strip()!r}"
                )
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise DumpFormatError(
                    path, j + 1, f"non-numeric box bound {lines[j].strip()!r}"
                ) from None
            lo[k], hi[k] = vals[0], vals[1]
            if triclinic:
                tilt[k] = vals[2]
            if hi[k] < lo[k]:
                raise DumpFormatError(path, j + 1, f"box upper bound {hi[k]} below lower {lo[k]}")
        names = _expect_item(lines, i + 8, path, "ITEM: ATOMS").split()[2:]
        if not names:
            raise DumpFormatError(path, i + 9, "ITEM: ATOMS line names no columns")
        dup = sorted({c for c in names if names.count(c) > 1})
        if dup:
            raise DumpFormatError(path, i + 9, f"duplicate column name(s) {', '.join(dup)}")
        if n == 0 and not allow_empty:
            raise DumpFormatError(path, head, f"empty timestep {step} (0 atoms)")
        data = _parse_atoms(lines, i + 9, n, len(names), path)
        cols = {}
        for k, c in enumerate(names):
            col = data[:, k]
            if c in _INT_COLUMNS:
                if not np.all(col == np.round(col)):
                    raise DumpFormatError(path, i + 9, f"column {c!r} holds non-integer values")
                col = col.astype(np.int64)
            cols[c] = col
        if "id" in cols and n:
            order = np.argsort(cols["id"], kind="stable")
            if np.any(np.diff(cols["id"][order]) == 0):
                raise DumpFormatError(path, head, f"timestep {step}: duplicate atom ids")
            cols = {k: v[order] for k, v in cols.items()}
        snaps.append(
            Snapshot(
                path=path,
                line=head,
                timestep=step,
                box_lo=lo,
                box_hi=hi,
                boundary=tuple(flags),
                columns=cols,
                tilt=tuple(tilt) if triclinic else None,
            )
        )
        i = i + 9 + n
    return snaps


def expand_dump_paths(spec) -> list[Path]:
    """Paths from a glob pattern (``'RUN/dump_*.txt'``), a path, or a list of either.

    Raises FileNotFoundError naming the pattern when nothing matches.

    Parameters
    ----------
    spec : str, Path or list
        Glob pattern(s) or path(s).

    Returns
    -------
    list of Path
        Each pattern's matches sorted by name, in the order given.

    Raises
    ------
    FileNotFoundError
        A pattern matches nothing or a path does not exist.

    Examples
    --------
    >>> expand_dump_paths("no/such/dump_*.txt")
    Traceback (most recent call last):
    ...
    FileNotFoundError: dumps: no file matches the pattern 'no/such/dump_*.txt'
    """
    items: Iterable = [spec] if isinstance(spec, (str, Path)) else spec
    out: list[Path] = []
    for item in items:
        s = str(item)
        if any(ch in s for ch in "*?["):
            hits = sorted(glob.glob(s))
            if not hits:
                raise FileNotFoundError(f"dumps: no file matches the pattern {s!r}")
            out.extend(Path(h) for h in hits)
        else:
            p = Path(s)
            if not p.exists():
                raise FileNotFoundError(f"dumps: no such file {s!r}")
            out.append(p)
    if not out:
        raise FileNotFoundError("dumps: no dump files given")
    return out


def read_dumps(spec, allow_empty: bool = False) -> list[Snapshot]:
    """Snapshots from every file ``spec`` names (see :func:`expand_dump_paths`), by timestep.

    Two snapshots with the same timestep raise :class:`DumpFormatError` naming both files.

    Parameters
    ----------
    spec : str, Path or list
        As for :func:`expand_dump_paths`.
    allow_empty : bool
        Accept files without snapshots.

    Returns
    -------
    list of Snapshot
        Sorted by timestep.

    Raises
    ------
    DumpFormatError
        A malformed file or a repeated timestep.
    FileNotFoundError
        As :func:`expand_dump_paths`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> dump = pathlib.Path(tempfile.mkdtemp()) / "dump_0.txt"
    >>> _ = dump.write_text("\\n".join([
    ...     "ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "2",
    ...     "ITEM: BOX BOUNDS ff pp ff", "0 1", "0 0.1", "0 1",
    ...     "ITEM: ATOMS id type x y z vx vy vz radius",
    ...     "2 2 0.3 0.05 0.2 0 0 0 0.01", "1 1 0.1 0.05 0.2 1.5 0 0 0.01"]) + "\\n")
    >>> later = dump.read_text().replace("\\n0\\n", "\\n5\\n", 1)  # the same atoms at step 5
    >>> _ = dump.with_name("dump_5.txt").write_text(later)
    >>> [s.timestep for s in read_dumps(str(dump.parent / "dump_*.txt"))]
    [0, 5]
    """
    snaps = [s for p in expand_dump_paths(spec) for s in read_dump(p, allow_empty=allow_empty)]
    snaps.sort(key=lambda s: s.timestep)
    for a, b in zip(snaps, snaps[1:], strict=False):
        if a.timestep == b.timestep:
            raise DumpFormatError(
                b.path, b.line, f"timestep {b.timestep} also appears in {a.path} line {a.line}"
            )
    return snaps
