"""Durable Monte Carlo run state: one record per finished sample, and atomic checkpoints.

Layout under ``OUT/.maplang/``::

    checkpoint.npz        aggregates of samples 1..k (all folded in sample order), the
                          per-sample table rows, and a JSON header (run fingerprint, k, ...)
    samples/<s>.npz       the result of a finished sample s > k not yet in a checkpoint:
                          its collected Fields, recorded scalars and parameters (or its error)

Every file is written to a temporary name in the same folder, flushed to disk (fsync) and
renamed into place, so a run killed at any instant leaves either the old or the new file,
never half of one. A sample's record is written as soon as its result reaches the parent;
the parent folds records in sample order and now and then writes a checkpoint, after which
the records it covers are deleted. Resuming loads the checkpoint (aggregates of 1..k), folds
the surviving records k+1, k+2, ... and runs only the samples that have neither: no sample
is lost and none is counted twice.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_bytes, atomic_write_text

__all__ = ["SampleResult", "RunState", "atomic_write_bytes", "atomic_write_text"]

STATE_DIR = ".maplang"


@dataclass
class SampleResult:
    """What one sample sends back to the parent.

    fields: name -> (float64 array with NaN as MV, value scale, grid meta, stats config dict).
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
        return self.status == "ok"

    # -- (de)serialisation ----------------------------------------------------------------------
    def to_npz_bytes(self) -> bytes:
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
    """The ``OUT/.maplang`` folder of one Monte Carlo run (see the module doc)."""

    def __init__(self, out_dir):
        self.dir = Path(out_dir) / STATE_DIR
        self.samples_dir = self.dir / "samples"
        self.checkpoint_path = self.dir / "checkpoint.npz"

    def exists(self) -> bool:
        return self.checkpoint_path.exists() or (
            self.samples_dir.is_dir() and any(self.samples_dir.glob("*.npz"))
        )

    def reset(self) -> None:
        """Forget any earlier run's state (only this folder is touched)."""
        if self.dir.exists():
            shutil.rmtree(self.dir)
        self.samples_dir.mkdir(parents=True, exist_ok=True)

    def prepare(self) -> None:
        self.samples_dir.mkdir(parents=True, exist_ok=True)
        for tmp in list(self.dir.glob(".*.tmp")) + list(self.samples_dir.glob(".*.tmp")):
            tmp.unlink(missing_ok=True)  # left by a killed write

    # -- per-sample records ----------------------------------------------------------------------
    def _record_path(self, sample: int) -> Path:
        return self.samples_dir / f"{sample}.npz"

    def write_record(self, result: SampleResult) -> Path:
        return atomic_write_bytes(self._record_path(result.sample), result.to_npz_bytes())

    def read_record(self, sample: int) -> SampleResult:
        return SampleResult.from_npz(self._record_path(sample))

    def recorded_samples(self) -> set[int]:
        out = set()
        for p in self.samples_dir.glob("*.npz"):
            if p.stem.isdigit():
                out.add(int(p.stem))
        return out

    def delete_records(self, samples) -> None:
        for s in samples:
            self._record_path(s).unlink(missing_ok=True)

    # -- checkpoints ---------------------------------------------------------------------------
    def save_checkpoint(self, header: dict, arrays: dict[str, np.ndarray]) -> None:
        import io

        buf = io.BytesIO()
        np.savez(buf, __header__=np.array(json.dumps(header)), **arrays)
        atomic_write_bytes(self.checkpoint_path, buf.getvalue())

    def load_checkpoint(self) -> tuple[dict, dict[str, np.ndarray]] | None:
        if not self.checkpoint_path.exists():
            return None
        with np.load(self.checkpoint_path, allow_pickle=False) as z:
            header = json.loads(str(z["__header__"]))
            arrays = {k: z[k] for k in z.files if k != "__header__"}
        return header, arrays
