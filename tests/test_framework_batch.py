"""Monte Carlo batches (--batch): a batch-capable model advances several samples in one pass.

Aggregates and the sample table must be bit-identical for every batch size and executor; a
failing sample inside a batch fails alone; a batch that would not fit in memory is refused
naming --batch; a killed batched run resumes without losing or double-counting a sample.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_grid

from maplang import (
    Field,
    FrameworkError,
    MonteCarloFramework,
    MonteCarloModel,
    Parameter,
    StaticFramework,
    StaticModel,
    Uniform,
    readmap,
)
from maplang.framework.montecarlo import choose_batch

FAIL_RATE_ABOVE = None  # the batch model raises for a sample whose rate exceeds this
PASSES = []  # (batch sizes seen by initial()) of the current process


class Decay(StaticModel, MonteCarloModel):
    """Exponential decay x0 * exp(-rate * t) with uncertain rate and t, per sample."""

    batch_capable = True
    rate = Parameter(0.3, range=(0.0, 2.0), dist=Uniform(0.1, 0.9), help="decay rate, 1/s")
    t = Parameter(2.0, unit="s", range=(0.0, 10.0), dist=Uniform(1.0, 3.0), help="time")

    def premcloop(self):
        a = np.linspace(0.5, 4.0, 30).reshape(5, 6)
        a[0, 0] = np.nan
        self.x0 = Field.from_numpy(a, like=make_grid((5, 6)))

    def batch_bytes_per_sample(self):
        return 8 * self.x0.grid.nrows * self.x0.grid.ncols * 4

    def initial(self):
        rates, ts = np.atleast_1d(self.rate), np.atleast_1d(self.t)
        PASSES.append(len(rates))
        if FAIL_RATE_ABOVE is not None and (rates > FAIL_RATE_ABOVE).any():
            raise RuntimeError("synthetic failure for a high rate")
        xs = [self.x0 * float(np.exp(-r * t)) for r, t in zip(rates, ts, strict=True)]
        self.collect(xs, "x", thresholds=[1.0], percentiles=[50], range=(0.0, 4.0), nbins=16)
        self.collect([x > 1.0 for x in xs], "above")
        self.record(decay=np.exp(-rates * ts), n_in_batch=len(rates))


def run(out, n=13, **kw):
    fw = MonteCarloFramework(StaticFramework(Decay(), out=out), n, out=out, quiet=True, **kw)
    fw.run()
    return fw


def results(out):
    maps = {p.name: readmap(p).values.copy() for p in sorted(out.glob("*.tif"))}
    rows = (out / "samples.csv").read_text().splitlines()
    # n_in_batch differs by design; everything else must match
    header = rows[0].split(",")
    drop = header.index("n_in_batch")
    table = [",".join(c for i, c in enumerate(r.split(",")) if i != drop) for r in rows]
    return maps, table


@pytest.mark.parametrize("batch", [2, 5, 13, 64])
def test_aggregates_identical_for_any_batch(tmp_path, batch):
    PASSES.clear()
    run(tmp_path / "b1", batch=1)
    assert set(PASSES) == {1}
    PASSES.clear()
    run(tmp_path / "bn", batch=batch)
    assert max(PASSES) == min(batch, 13)  # the samples really went through together
    m1, t1 = results(tmp_path / "b1")
    mn, tn = results(tmp_path / "bn")
    assert m1.keys() == mn.keys() and "x_mean.tif" in m1
    for k in m1:
        np.testing.assert_array_equal(m1[k], mn[k], err_msg=k)
    assert t1 == tn


def test_batches_identical_across_executors(tmp_path):
    run(tmp_path / "serial", batch=4)
    run(tmp_path / "proc", batch=4, executor="processes", workers=2)
    ms, ts = results(tmp_path / "serial")
    mp, tp = results(tmp_path / "proc")
    for k in ms:
        np.testing.assert_array_equal(ms[k], mp[k], err_msg=k)
    assert ts == tp


def test_failing_sample_in_a_batch_fails_alone(tmp_path):
    global FAIL_RATE_ABOVE
    FAIL_RATE_ABOVE = 0.8
    try:
        fw = run(tmp_path / "c", n=13, batch=6, on_error="continue")
    finally:
        FAIL_RATE_ABOVE = None
    table = (tmp_path / "c" / "samples.csv").read_text().splitlines()
    header = table[0].split(",")
    rate_col, status_col = header.index("rate"), header.index("status")
    for row in table[1:]:
        cells = row.split(",")
        failed = cells[status_col] == "failed"
        assert failed == (float(cells[rate_col]) > 0.8), row
    assert fw.summary["failed"] and fw.summary["ok"] == 13 - len(fw.summary["failed"])


def test_choose_batch_default_and_refusal():
    assert choose_batch(2000, 2, None) == 1  # not batch-capable
    assert choose_batch(2000, 2, 1000) == 64
    assert choose_batch(20, 2, 1000) == 5  # every worker gets two jobs
    assert choose_batch(2000, 2, 3 << 20) == 21  # within 64 MiB a batch (the caches)
    assert choose_batch(10, 1, 1000, requested=3) == 3
    assert choose_batch(4, 2, 2**20, requested=10**8) == 4  # capped at the samples to run
    with pytest.raises(FrameworkError, match=r"--batch 100000 needs .* x 10 samples x 1024 GiB"):
        choose_batch(10, 2, 2**40, requested=100_000)


def test_cli_refuses_a_batch_that_does_not_fit(tmp_path):
    import subprocess
    import sys

    model = tmp_path / "big.py"
    model.write_text(
        "from maplang import *\n"
        "import numpy as np\n"
        "class Big(StaticModel, MonteCarloModel):\n"
        "    batch_capable = True\n"
        "    a = Parameter(1.0, dist=Uniform(0.0, 1.0))\n"
        "    def batch_bytes_per_sample(self):\n"
        "        return 2**40\n"
        "    def initial(self):\n"
        "        pass\n"
    )
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "maplang",
            str(model),
            "--samples",
            "4",
            "--batch",
            "4",
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "--batch 4 needs" in proc.stderr and "Traceback" not in proc.stderr


def test_report_inside_a_batch_is_refused(tmp_path):
    class Reporter(Decay):
        def initial(self):
            self.report(self.x0, "x0")

    fw = MonteCarloFramework(
        StaticFramework(Reporter(), out=tmp_path),
        3,
        out=tmp_path,
        quiet=True,
        batch=3,
        on_error="continue",
    )
    fw.run()
    text = (tmp_path / "samples.csv").read_text()
    assert text.count("failed") == 3 and "collect()" in text


class BatchPile(StaticModel, MonteCarloModel):
    """A noisy cone per sample, computed for a whole batch; each sample draws its own noise."""

    batch_capable = True
    height = Parameter(2.0, range=(0.0, 10.0), dist=Uniform(1.0, 3.0), help="cone height")

    def batch_bytes_per_sample(self):
        return 1000

    def initial(self):
        g = make_grid((5, 6))
        yy, xx = np.mgrid[0:5, 0:6]
        cone = np.exp(-((yy - 2) ** 2 + (xx - 3) ** 2) / 4.0)
        hs = [
            Field.from_numpy(float(hgt) * cone + rng.normal(0, 0.1, (5, 6)), like=g)
            for hgt, rng in zip(np.atleast_1d(self.height), self.batchRngs(), strict=True)
        ]
        self.collect(hs, "h", thresholds=[1.0], percentiles=[50], range=(0.0, 4.0), nbins=16)
        self.record(total=[float(h.values.sum()) for h in hs])


def pile_batches(out, batch, resume=False):
    MonteCarloFramework(
        StaticFramework(BatchPile()),
        17,
        out=out,
        seed=11,
        resume=resume,
        batch=batch,
        checkpoint_every=0.0,
        quiet=True,
    ).run()


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
@pytest.mark.parametrize("point, when", [("after_record", 5), ("after_checkpoint", 2)])
def test_killed_batched_run_resumes_with_another_batch_size(tmp_path, point, when):
    import os

    from test_resume import _crash_on

    pile_batches(tmp_path / "ref", batch=1)
    run_dir = tmp_path / "run"
    pid = os.fork()
    if pid == 0:
        try:
            _crash_on(point, when)
            pile_batches(run_dir, batch=3)
        finally:
            os._exit(3)
    _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0, "the child should have died at the crash point"
    pile_batches(run_dir, batch=4, resume=True)
    ref_maps, ref_table = (
        {p.name: readmap(p).values.copy() for p in sorted((tmp_path / "ref").glob("*.tif"))},
        (tmp_path / "ref" / "samples.csv").read_text(),
    )
    maps = {p.name: readmap(p).values.copy() for p in sorted(run_dir.glob("*.tif"))}
    assert maps.keys() == ref_maps.keys()
    for k in maps:
        np.testing.assert_array_equal(maps[k], ref_maps[k], err_msg=k)
    assert (run_dir / "samples.csv").read_text() == ref_table
