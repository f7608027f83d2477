"""Table lookups: PCRaster's ``lookupscalar``/``lookupnominal`` on TOML tables.

A lookup table maps an integer class id (a zone, a soil unit, a land-use class) to a record of
named values; in a TOML file it is a table of tables, e.g. ::

    [zones.1]
    cohesion = 4000.0   # Pa
    phi = 30.0          # deg
    [zones.2]
    cohesion = 2000.0
    phi = 28.0

``read_table("soils.toml", "zones")`` gives ``{1: {"cohesion": 4000.0, "phi": 30.0}, 2: ...}``
and ``lookupscalar(table, "cohesion", zones)`` the per-cell cohesion. As in PCRaster, a cell
whose id is MV, or has no row in the table, gets MV (``missing="error"`` raises instead,
naming the ids that have no row).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..field import Field, ValueScale
from ._checks import field_arg

__all__ = ["read_table", "lookupscalar", "lookupnominal", "LookupError_"]

_ID_SCALES = (ValueScale.BOOLEAN, ValueScale.NOMINAL, ValueScale.ORDINAL)


class LookupError_(InputError):  # noqa: N801 - the builtin LookupError is a different thing
    """A lookup table is unreadable, or lacks an id or a key the map needs.

    Examples
    --------
    >>> read_table("no/such/soils.toml")
    Traceback (most recent call last):
    ...
    maplang.ops.lookup.LookupError_: lookup table: no such file: no/such/soils.toml
    """


def read_table(path, section: str | None = None) -> dict[int, dict]:
    """Read a lookup table from a TOML file.

    Parameters
    ----------
    path : str or Path
        TOML file.
    section : str, optional
        Name of the table of tables (``"zones"`` for ``[zones.<id>]``); None: the top level.

    Returns
    -------
    dict
        id (int) -> {key: value}.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "soils.toml"
    >>> _ = p.write_text("[zones.1]\\nphi = 30.0\\n[zones.2]\\nphi = 28.0\\n")
    >>> read_table(p, "zones")
    {1: {'phi': 30.0}, 2: {'phi': 28.0}}
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise LookupError_(f"lookup table: no such file: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise LookupError_(f"lookup table: {path} is not valid TOML: {exc}") from None
    rows = doc.get(section) if section else doc
    where = f"{path}" + (f" [{section}]" if section else "")
    if not isinstance(rows, dict) or not rows:
        raise LookupError_(f"lookup table: {where} has no [{section or ''}.<id>] tables")
    out = {}
    for key, rec in rows.items():
        try:
            zid = int(key)
        except ValueError:
            raise LookupError_(f"lookup table: {where}: id {key!r} is not an integer") from None
        if not isinstance(rec, dict):
            raise LookupError_(f"lookup table: {where}: id {zid} must be a table of values")
        out[zid] = dict(rec)
    return out


def _lookup(table: dict, key: str, ids: Field, op: str, missing: str, convert, label="ids"):
    field_arg(ids, op, "ids", _ID_SCALES)
    if missing not in ("mv", "error"):
        raise ValueError(f"{op}: missing must be 'mv' or 'error', got {missing!r}")
    valid = ~ids.mask
    present = np.unique(ids.values[valid]).astype(np.int64)
    have = {int(k) for k in table}
    absent = [int(v) for v in present if int(v) not in have]
    lacking = [int(v) for v in present if int(v) in have and key not in table[int(v)]]
    if missing == "error" and (absent or lacking):
        what = (f"{label} {absent} have no row" if absent else "") + (
            ("; " if absent else "") + f"{label} {lacking} have no {key!r}" if lacking else ""
        )
        raise LookupError_(f"{op}({key!r}): {what} in the table (rows: {sorted(have)})")
    known = [v for v in present if int(v) not in absent and int(v) not in lacking]
    values = np.array([convert(table[int(v)][key], int(v)) for v in known])
    out_index = np.searchsorted(np.asarray(known, dtype=np.int64), ids.values.astype(np.int64))
    out_index = np.clip(out_index, 0, max(len(known) - 1, 0))
    hit = (
        valid & (np.asarray(known, dtype=np.int64)[out_index] == ids.values)
        if known
        else (np.zeros(ids.shape, bool))
    )
    return values, out_index, hit


def lookupscalar(
    table: dict, key: str, ids: Field, *, missing: str = "mv", label: str = "ids"
) -> Field:
    """Scalar value of ``table[id][key]`` in every cell (PCRaster's ``lookupscalar``).

    Parameters
    ----------
    table : dict
        id -> record, as :func:`read_table` gives.
    key : str
        The record's key to look up.
    ids : Field
        Boolean, nominal or ordinal class ids.
    missing : {"mv", "error"}
        For an id without a row (or without ``key``): MV in those cells, or raise
        :class:`LookupError_` naming the ids.
    label : str
        What the ids are called in that error (e.g. ``"zones"``).

    Returns
    -------
    Field
        Scalar; MV where ``ids`` is MV (or the id is missing, with ``missing="mv"``).

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, nominal
    >>> g = Grid.from_origin(0.0, 2.0, 1.0, (1, 3))
    >>> zones = nominal(Field.from_numpy(np.array([[1, 2, 3]]), like=g))
    >>> table = {1: {"phi": 30.0}, 2: {"phi": 28.0}}
    >>> lookupscalar(table, "phi", zones).values
    array([[30., 28., nan]])
    >>> lookupscalar(table, "phi", zones, missing="error")
    Traceback (most recent call last):
    ...
    maplang.ops.lookup.LookupError_: lookupscalar('phi'): ids [3] have no row in the table \
(rows: [1, 2])
    """

    def num(v, zid):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise LookupError_(f"lookupscalar({key!r}): id {zid}: {v!r} is not a finite number")
        return float(v)

    values, idx, hit = _lookup(table, key, ids, "lookupscalar", missing, num, label)
    out = np.full(ids.shape, np.nan)
    if values.size:
        out[hit] = values[idx[hit]]
    return Field.from_numpy(out, like=ids)


def lookupnominal(
    table: dict, key: str, ids: Field, *, missing: str = "mv", label: str = "ids"
) -> Field:
    """Nominal value of ``table[id][key]`` in every cell (PCRaster's ``lookupnominal``).

    Parameters
    ----------
    table, key, ids, missing, label
        As for :func:`lookupscalar`; the values must be integers.

    Returns
    -------
    Field
        Nominal; MV where ``ids`` is MV or the id is missing.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid, nominal
    >>> g = Grid.from_origin(0.0, 2.0, 1.0, (1, 3))
    >>> soil = nominal(Field.from_numpy(np.array([[1, 2, 2]]), like=g))
    >>> lookupnominal({1: {"unit": 7}, 2: {"unit": 9}}, "unit", soil).values
    array([[7, 9, 9]], dtype=int32)
    """

    def integer(v, zid):
        if isinstance(v, bool) or not isinstance(v, int):
            raise LookupError_(f"lookupnominal({key!r}): id {zid}: {v!r} is not an integer")
        return v

    values, idx, hit = _lookup(table, key, ids, "lookupnominal", missing, integer, label)
    data = np.zeros(ids.shape, dtype=np.int32)
    if values.size:
        data[hit] = values[idx[hit]]
    return Field.from_numpy(data, like=ids, scale="nominal", mask=~hit)
