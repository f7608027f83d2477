"""The per-sample table of a Monte Carlo run, ``OUT/samples.csv``.

One row per sample in sample order: ``sample``, ``status`` (``ok`` or ``failed``), the value of
every uncertain parameter, every scalar the model recorded with ``self.record(...)`` (columns
in the order they first appear), and ``error`` (the exception of a failed sample). Floats are
written with ``repr`` so they read back exactly. The rows are small and live in the parent;
the file is rewritten atomically at each checkpoint and at the end of the run.
"""

from __future__ import annotations

import csv
import io
import math

from .resume import atomic_write_text

__all__ = ["SampleTable"]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


class SampleTable:
    """Rows of per-sample results (see the module doc for the columns).

    Parameters
    ----------
    param_names : sequence of str
        The uncertain parameters (their columns, in this order).
    rows : list of dict, optional
        Rows of an earlier :meth:`state`.
    scalar_names : list of str, optional
        Recorded-scalar columns of an earlier :meth:`state`.

    Examples
    --------
    >>> t = SampleTable(["xi"])
    >>> t.add(1, "ok", {"xi": 250.5}, {"volume": 10.0})
    >>> t.add(2, "failed", {"xi": 300.0}, {}, error="ValueError: bad")
    >>> t.columns
    ['sample', 'status', 'xi', 'volume', 'error']
    >>> print(t.to_csv(), end="")
    sample,status,xi,volume,error
    1,ok,250.5,10.0,
    2,failed,300.0,,ValueError: bad
    >>> SampleTable.from_state(t.state()).to_csv() == t.to_csv()
    True
    """

    def __init__(self, param_names, rows=None, scalar_names=None):
        self.param_names = list(param_names)
        self.rows: list[dict] = list(rows or [])
        self.scalar_names: list[str] = list(scalar_names or [])

    def add(self, sample: int, status: str, params: dict, scalars: dict, error: str = "") -> None:
        """Append the row of one sample (a new scalar name adds a column).

        Parameters
        ----------
        sample : int
            Sample number.
        status : {"ok", "failed"}
            Whether it ran.
        params : dict
            Its parameter values.
        scalars : dict
            Its recorded numbers.
        error : str
            The exception of a failed sample.

        Returns
        -------
        None

        Examples
        --------
        See :class:`SampleTable`.
        """
        for name in scalars:
            if name not in self.scalar_names and name not in self.param_names:
                self.scalar_names.append(name)
        self.rows.append(
            {
                "sample": sample,
                "status": status,
                "params": dict(params),
                "scalars": dict(scalars),
                "error": error,
            }
        )

    @property
    def columns(self) -> list[str]:
        """The CSV header: sample, status, parameters, recorded scalars, error.

        Returns
        -------
        list of str

        Examples
        --------
        See :class:`SampleTable`.
        """
        return ["sample", "status", *self.param_names, *self.scalar_names, "error"]

    def to_csv(self) -> str:
        """The table as CSV text (floats with ``repr``, so they read back exactly).

        Returns
        -------
        str

        Examples
        --------
        See :class:`SampleTable`.
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow(
                [r["sample"], r["status"]]
                + [_cell(r["params"].get(p)) for p in self.param_names]
                + [_cell(r["scalars"].get(s)) for s in self.scalar_names]
                + [r["error"]]
            )
        return buf.getvalue()

    def write(self, path) -> None:
        """Write the CSV to ``path`` atomically.

        Parameters
        ----------
        path : str or Path
            Usually ``OUT/samples.csv``.

        Returns
        -------
        None

        Examples
        --------
        See :class:`SampleTable`.
        """
        atomic_write_text(path, self.to_csv())

    def state(self) -> dict:
        """The table as JSON-ready values, for a checkpoint.

        Returns
        -------
        dict
            ``params``, ``scalars``, ``rows``.

        Examples
        --------
        See :class:`SampleTable`.
        """
        return {"params": self.param_names, "scalars": self.scalar_names, "rows": self.rows}

    @classmethod
    def from_state(cls, d: dict) -> SampleTable:
        """The table :meth:`state` described.

        Parameters
        ----------
        d : dict
            As :meth:`state` gave it.

        Returns
        -------
        SampleTable

        Examples
        --------
        See :class:`SampleTable`.
        """
        return cls(d["params"], d["rows"], d["scalars"])
