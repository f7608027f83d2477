"""Resume: a Monte Carlo killed at any point and restarted with --resume finishes with every
sample folded exactly once, bit-identical to an uninterrupted run."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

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
from maplang.__main__ import main
from maplang.framework import resume as resume_mod

REPO = Path(__file__).resolve().parents[1]


class Pile(StaticModel, MonteCarloModel):
    """A static Monte Carlo: a noisy cone whose height is uncertain."""

    height = Parameter(2.0, range=(0.0, 10.0), dist=Uniform(1.0, 3.0), help="cone height")

    def initial(self):
        g = make_grid((5, 6))
        yy, xx = np.mgrid[0:5, 0:6]
        cone = self.height * np.exp(-((yy - 2) ** 2 + (xx - 3) ** 2) / 4.0)
        h = Field.from_numpy(cone + self.rng.normal(0, 0.1, (5, 6)), like=g)
        self.collect(h, "h", thresholds=[1.0], percentiles=[50], range=(0.0, 4.0), nbins=16)
        self.record(total=float(h.values.sum()))


def pile_run(out, resume=False, n=10):
    fw = MonteCarloFramework(
        StaticFramework(Pile()),
        n,
        out=out,
        seed=11,
        resume=resume,
        checkpoint_every=0.0,
        quiet=True,
    )
    fw.run()


def outputs(out):
    maps = {p.name: readmap(p).values.copy() for p in sorted(out.glob("*.tif"))}
    return maps, (out / "samples.csv").read_text()


def assert_same(a, b):
    assert sorted(a[0]) == sorted(b[0])
    for name in a[0]:
        np.testing.assert_array_equal(a[0][name], b[0][name], err_msg=name)
    assert a[1] == b[1]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    pile_run(out)
    return outputs(out)


def _crash_on(point: str, when: int):
    """Patch the run-state bookkeeping so this (child) process dies at ``point``."""
    calls = {"n": 0}

    def hit():
        calls["n"] += 1
        return calls["n"] == when

    if point == "after_record":
        orig = resume_mod.RunState.write_record

        def write_record(self, result):
            path = orig(self, result)
            if hit():
                os._exit(0)
            return path

        resume_mod.RunState.write_record = write_record
    elif point == "mid_checkpoint":
        orig_cp = resume_mod.RunState.save_checkpoint

        def save_checkpoint(self, header, arrays):
            if hit():  # half a temp file, then death before the rename
                (self.dir / ".checkpoint.npz.x.tmp").write_bytes(b"PK\x03\x04 partial")
                os._exit(0)
            return orig_cp(self, header, arrays)

        resume_mod.RunState.save_checkpoint = save_checkpoint
    elif point == "after_checkpoint":
        orig_del = resume_mod.RunState.delete_records

        def delete_records(self, samples):
            if hit():  # checkpoint written, its records not yet deleted
                os._exit(0)
            return orig_del(self, samples)

        resume_mod.RunState.delete_records = delete_records
    elif point == "mid_table":
        orig_w = resume_mod.atomic_write_text

        def atomic_write_text(path, text):
            if Path(path).name == "samples.csv" and hit():
                os._exit(0)
            return orig_w(path, text)

        import maplang.framework.table as table_mod

        table_mod.atomic_write_text = atomic_write_text


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork to simulate a crash")
@pytest.mark.parametrize(
    "point, when",
    [("after_record", 4), ("mid_checkpoint", 3), ("after_checkpoint", 6), ("mid_table", 5)],
)
def test_crash_at_any_bookkeeping_point_then_resume(tmp_path, reference, point, when):
    pid = os.fork()
    if pid == 0:  # child: run until the injected crash
        try:
            _crash_on(point, when)
            pile_run(tmp_path)
        finally:
            os._exit(3)  # reached only if the crash point was never hit
    _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0, "the child should have died at the crash point"
    state = resume_mod.RunState(tmp_path)
    done = state.load_checkpoint()
    assert done is None or not done[0]["complete"]
    pile_run(tmp_path, resume=True)
    assert_same(outputs(tmp_path), reference)
    assert not list(tmp_path.glob(".maplang/**/*.tmp"))


def test_resume_refuses_other_settings_and_finished_run_only_reruns_postmcloop(
    tmp_path, reference, capsys
):
    pile_run(tmp_path)
    with pytest.raises(FrameworkError, match="cannot resume.*samples: was 10, now 12"):
        pile_run(tmp_path, resume=True, n=12)
    capsys.readouterr()
    fw = MonteCarloFramework(StaticFramework(Pile()), 10, out=tmp_path, seed=11, resume=True)
    fw.run()
    assert "all 10 samples already done" in capsys.readouterr().err
    assert_same(outputs(tmp_path), reference)


MODEL = '''
import time
import numpy as np
from maplang import *


class Slow(StaticModel, MonteCarloModel):
    """Each sample takes a while, so the run can be killed in the middle."""

    default_samples = 24
    k = Parameter(1.0, range=(0.0, 5.0), dist=Uniform(0.5, 2.0), help="scale")

    def initial(self):
        time.sleep(0.3)
        g = Grid.from_origin(0.0, 50.0, 10.0, (4, 5), "EPSG:32633")
        x = Field.from_numpy(self.k * self.rng.random((4, 5)), like=g)
        self.collect(x, "x", thresholds=[0.5])
        self.record(xsum=float(x.values.sum()))
'''


def test_kill_subprocess_mid_run_then_resume(tmp_path):
    model = tmp_path / "slow.py"
    model.write_text(MODEL)
    out = tmp_path / "killed"
    args = [str(model), "--out", str(out), "--quiet", "--checkpoint-every", "0.4"]
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-m", "maplang", *args],
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            # the parent deletes per-sample records once a checkpoint covers them, so wait for
            # the first checkpoint (samples done and folded) rather than for records, and for
            # samples.csv, which it writes just after the checkpoint
            if (out / ".maplang" / "checkpoint.npz").exists() and (out / "samples.csv").exists():
                break
            time.sleep(0.05)
        assert proc.poll() is None, f"the run ended before it was killed: {proc.stderr.read()}"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    with open(out / "samples.csv") as f:
        assert 0 < len(list(csv.DictReader(f))) < 24  # it really died in the middle

    assert main([*args, "--resume"]) == 0
    clean = tmp_path / "clean"
    assert main([str(model), "--out", str(clean), "--quiet"]) == 0
    assert_same(outputs(out), outputs(clean))
    with open(out / "samples.csv") as f:
        assert [int(r["sample"]) for r in csv.DictReader(f)] == list(range(1, 25))
