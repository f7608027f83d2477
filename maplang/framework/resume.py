"""Durable Monte Carlo run state: one record per finished sample, and atomic checkpoints.

Layout under ``OUT/.maplang/``::

    checkpoint.npz        aggregates of samples 1..k (all folded in sample order), the
                          per-sample table rows, and a JSON header (run fingerprint, k, ...)
    checkpoint.prev.npz   the checkpoint before it (kept in case the newest is damaged)
    fingerprint.json      the run's fingerprint (settings, design, content hashes of the
                          input files and of the model source, maplang version)
    samples/<s>.npz       the result of a finished sample s > k not yet in a checkpoint:
                          its collected Fields, recorded scalars and parameters (or its error)

Every file is written to a temporary name in the same folder, flushed to disk (fsync) and
renamed into place, so a run killed at any instant leaves either the old or the new file,
never half of one. A sample's record is written as soon as its result reaches the parent;
the parent folds records in sample order and now and then writes a checkpoint, after which
the records it covers are deleted. Resuming loads the checkpoint (aggregates of 1..k), folds
the surviving records k+1, k+2, ... and runs only the samples that have neither: no sample
is lost and none is counted twice.

Damaged state (a disk error, a file edited or truncated by hand): a checkpoint that cannot be
read is reported with its path and the run continues from the previous checkpoint or, failing
that, from the sample records alone; an unreadable record is reported and deleted, and its
sample runs again. Samples are deterministic, so what runs again gives the same numbers.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_bytes, atomic_write_text
from ..errors import ResumeError

__all__ = ["SampleResult", "RunState", "atomic_write_bytes", "atomic_write_text"]

STATE_DIR = ".maplang"


@dataclass
class SampleResult:
    """What one sample sends back to the parent.

    Parameters
    ----------
    sample : int
        Sample number.
    params : dict
        The sample's parameter values.
    status : {"ok", "failed"}
        Whether the sample ran.
    scalars : dict
        Numbers given to ``record``.
    fields : dict
        Name -> (float64 array with NaN as MV, value scale, grid meta, stats config dict).
    error, traceback : str
        The exception of a failed sample.
    seconds : float
        Run time of the sample.
    input_error : bool
        The sample raised an InputError (bad input, not a bug).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> r = SampleResult(3, {"xi": 250.0}, "ok", scalars={"volume": 12.5})
    >>> r.ok
    True
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "3.npz"
    >>> _ = path.write_bytes(r.to_npz_bytes())
    >>> SampleResult.from_npz(path) == r
    True
    """

    sample: int
    params: dict
    status: str  # "ok" or "failed"
    scalars: dict = field(default_factory=dict)
    fields: dict = field(default_factory=dict)
    error: str = ""
    traceback: str = ""
    seconds: float = 0.0
    input_error: bool = False  # the sample raised an InputError (bad input, not a bug)

    @property
    def ok(self) -> bool:
        """Whether the sample ran (``status == "ok"``).

        Returns
        -------
        bool

        Examples
        --------
        See :class:`SampleResult`.
        """
        return self.status == "ok"

    # -- (de)serialisation ----------------------------------------------------------------------
    def to_npz_bytes(self) -> bytes:
        """The result as the bytes of an ``.npz`` file (arrays plus a JSON header; no pickles).

        Returns
        -------
        bytes

        Examples
        --------
        See :class:`SampleResult`.
        """
        meta = {
            "sample": self.sample,
            "params": self.params,
            "status": self.status,
            "scalars": self.scalars,
            "error": self.error,
            "traceback": self.traceback,
            "seconds": self.seconds,
            "input_error": self.input_error,
            "fields": {
                name: {"scale": scale, "grid": grid, "config": cfg}
                for name, (_, scale, grid, cfg) in self.fields.items()
            },
            "order": list(self.fields),
        }
        arrays = {f"f{i}": a for i, (a, *_rest) in enumerate(self.fields.values())}
        import io

        buf = io.BytesIO()
        np.savez(buf, __meta__=np.array(json.dumps(meta)), **arrays)
        return buf.getvalue()

    @classmethod
    def from_npz(cls, path) -> SampleResult:
        """The result stored by :meth:`to_npz_bytes` in file ``path``.

        Parameters
        ----------
        path : str or Path
            An ``.npz`` record.

        Returns
        -------
        SampleResult

        Raises
        ------
        Exception
            BadZipFile, EOFError, JSONDecodeError, KeyError or OSError for a damaged file
            (:meth:`RunState.read_record` turns them into a ResumeError).

        Examples
        --------
        See :class:`SampleResult`.
        """
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            fields = {}
            for i, name in enumerate(meta["order"]):
                m = meta["fields"][name]
                fields[name] = (z[f"f{i}"], m["scale"], m["grid"], m["config"])
        return cls(
            sample=meta["sample"],
            params=meta["params"],
            status=meta["status"],
            scalars=meta["scalars"],
            fields=fields,
            error=meta["error"],
            traceback=meta["traceback"],
            seconds=meta["seconds"],
            input_error=bool(meta.get("input_error", False)),
        )


class RunState:
    """The ``OUT/.maplang`` folder of one Monte Carlo run (see the module doc).

    Parameters
    ----------
    out_dir : str or Path
        The run's output folder.

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> st = RunState(tempfile.mkdtemp())
    >>> st.exists()
    False
    >>> st.prepare()
    >>> _ = st.write_record(SampleResult(2, {"xi": 1.0}, "ok"))
    >>> st.exists(), st.recorded_samples(), st.read_record(2).params
    (True, {2}, {'xi': 1.0})
    >>> st.delete_records([2]); st.recorded_samples()
    set()
    >>> header = {"fingerprint": {}, "next_sample": 3, "complete": False, "stats": {},
    ...           "table": {}}
    >>> st.save_checkpoint(header, {"n": np.arange(3)})
    >>> h, arrays = st.load_checkpoint()
    >>> h["next_sample"], arrays["n"].tolist()
    (3, [0, 1, 2])
    >>> _ = (st.samples_dir / "5.npz").write_bytes(b"not a record")
    >>> [(p.name, "damaged" if reason else "") for p, reason in st.drop_damaged_records()]
    [('5.npz', 'damaged')]
    >>> st.read_fingerprint() is None
    True
    >>> st.reset(); st.exists()
    False
    """

    def __init__(self, out_dir):
        self.dir = Path(out_dir) / STATE_DIR
        self.samples_dir = self.dir / "samples"
        self.checkpoint_path = self.dir / "checkpoint.npz"
        self.previous_path = self.dir / "checkpoint.prev.npz"

    def exists(self) -> bool:
        """Whether a checkpoint or a sample record is there (a run to resume).

        Returns
        -------
        bool

        Examples
        --------
        See :class:`RunState`.
        """
        return self.checkpoint_path.exists() or (
            self.samples_dir.is_dir() and any(self.samples_dir.glob("*.npz"))
        )

    def reset(self) -> None:
        """Forget any earlier run's state (only this folder is touched).

        Returns
        -------
        None

        Examples
        --------
        See :class:`RunState`.
        """
        if self.dir.exists():
            shutil.rmtree(self.dir)
        self.samples_dir.mkdir(parents=True, exist_ok=True)

    def prepare(self) -> None:
        """Create the folders and delete temporary files a killed write left.

        Returns
        -------
        None

        Examples
        --------
        See :class:`RunState`.
        """
        self.samples_dir.mkdir(parents=True, exist_ok=True)
        for tmp in list(self.dir.glob(".*.tmp")) + list(self.samples_dir.glob(".*.tmp")):
            tmp.unlink(missing_ok=True)  # left by a killed write

    # -- per-sample records ----------------------------------------------------------------------
    def _record_path(self, sample: int) -> Path:
        return self.samples_dir / f"{sample}.npz"

    def write_record(self, result: SampleResult) -> Path:
        """Write ``result`` atomically as ``samples/<sample>.npz``.

        Parameters
        ----------
        result : SampleResult
            A finished sample.

        Returns
        -------
        pathlib.Path
            The record written.

        Examples
        --------
        See :class:`RunState`.
        """
        return atomic_write_bytes(self._record_path(result.sample), result.to_npz_bytes())

    def read_record(self, sample: int) -> SampleResult:
        """The record of ``sample``.

        Parameters
        ----------
        sample : int
            Sample number.

        Returns
        -------
        SampleResult

        Raises
        ------
        ResumeError
            The record cannot be read or holds another sample (the message names the file).

        Examples
        --------
        See :class:`RunState`.
        """
        path = self._record_path(sample)
        try:
            result = SampleResult.from_npz(path)
        except Exception as exc:  # BadZipFile, EOFError, JSONDecodeError, KeyError, OSError
            raise ResumeError(
                f"sample record {path} is damaged ({type(exc).__name__}: {exc}); delete it to "
                f"run that sample again, or run without --resume to start over"
            ) from exc
        if result.sample != sample:
            raise ResumeError(f"sample record {path} holds sample {result.sample}, not {sample}")
        return result

    def drop_damaged_records(self) -> list[tuple[Path, str]]:
        """Delete the records that cannot be read (their samples run again).

        Returns
        -------
        list of (pathlib.Path, str)
            Path and reason of each deleted record.

        Examples
        --------
        See :class:`RunState`.
        """
        dropped = []
        for s in sorted(self.recorded_samples()):
            try:
                self.read_record(s)
            except ResumeError as exc:
                reason = str(exc.__cause__ or exc)
                self._record_path(s).unlink(missing_ok=True)
                dropped.append((self._record_path(s), reason))
        return dropped

    def recorded_samples(self) -> set[int]:
        """The numbers of the samples that have a record.

        Returns
        -------
        set of int

        Examples
        --------
        See :class:`RunState`.
        """
        out = set()
        for p in self.samples_dir.glob("*.npz"):
            if p.stem.isdigit():
                out.add(int(p.stem))
        return out

    def delete_records(self, samples) -> None:
        """Delete the records of ``samples`` (those a checkpoint now covers).

        Parameters
        ----------
        samples : iterable of int
            Sample numbers; missing records are ignored.

        Returns
        -------
        None

        Examples
        --------
        See :class:`RunState`.
        """
        for s in samples:
            self._record_path(s).unlink(missing_ok=True)

    # -- checkpoints ---------------------------------------------------------------------------
    def save_checkpoint(self, header: dict, arrays: dict[str, np.ndarray]) -> None:
        """Write a checkpoint atomically; the one before becomes ``checkpoint.prev.npz``.

        Parameters
        ----------
        header : dict
            JSON-ready; must hold ``fingerprint``, ``next_sample``, ``complete``, ``stats``
            and ``table`` to be read back.
        arrays : dict of str to numpy.ndarray
            The aggregates' state.

        Returns
        -------
        None

        Examples
        --------
        See :class:`RunState`.
        """
        import io

        buf = io.BytesIO()
        np.savez(buf, __header__=np.array(json.dumps(header)), **arrays)
        if self.checkpoint_path.exists():  # keep one good generation behind the newest
            self.checkpoint_path.replace(self.previous_path)
        atomic_write_bytes(self.checkpoint_path, buf.getvalue())

    @staticmethod
    def _read_checkpoint(path) -> tuple[dict, dict[str, np.ndarray]]:
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(str(z["__header__"]))
                arrays = {k: z[k] for k in z.files if k != "__header__"}
            for key in ("fingerprint", "next_sample", "complete", "stats", "table"):
                header[key]  # noqa: B018 - a KeyError here means a damaged header
        except Exception as exc:  # BadZipFile, EOFError, JSONDecodeError, KeyError, OSError
            raise ResumeError(
                f"checkpoint {path} is damaged ({type(exc).__name__}: {exc})"
            ) from exc
        return header, arrays

    def load_checkpoint(self, on_damage=None) -> tuple[dict, dict[str, np.ndarray]] | None:
        """The newest readable checkpoint, or None when there is none.

        A damaged checkpoint is passed to ``on_damage(message)`` and the previous one is
        tried; with no readable checkpoint left, the run continues from the sample records
        alone (None).

        Parameters
        ----------
        on_damage : callable, optional
            Called with the message of a damaged checkpoint; None: raise its ResumeError.

        Returns
        -------
        tuple of (dict, dict) or None
            (header, arrays).

        Raises
        ------
        ResumeError
            A damaged checkpoint and no ``on_damage``.

        Examples
        --------
        See :class:`RunState`.
        """
        for path in (self.checkpoint_path, self.previous_path):
            if not path.exists():
                continue
            try:
                return self._read_checkpoint(path)
            except ResumeError as exc:
                if on_damage is None:
                    raise
                on_damage(str(exc))
        return None

    def read_fingerprint(self) -> dict | None:
        """The fingerprint stored with the records.

        Returns
        -------
        dict or None
            None when there is none.

        Raises
        ------
        ResumeError
            ``fingerprint.json`` cannot be read.

        Examples
        --------
        See :class:`RunState`.
        """
        path = self.dir / "fingerprint.json"
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ResumeError(
                f"run state {path} is damaged ({exc}); the sample records cannot be matched to "
                f"the settings: run without --resume to start over"
            ) from exc
