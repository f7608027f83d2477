"""The command line, ``python -m maplang model.py ...``: help, validation, layout, exit codes,
and the README's Monte Carlo example (models/examples/mc_example.py)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maplang import readmap, slope
from maplang.__main__ import main

REPO = Path(__file__).resolve().parents[1]

DYNAMIC = '''
import numpy as np
from maplang import *


class Heat(DynamicModel):
    """Explicit cooling of a hot spot."""

    default_steps = 3
    k = Parameter(0.2, unit="1/step", range=(0.0, 1.0), help="cooling rate")
    mode = Parameter("linear", choices=("linear", "square"), help="cooling law")
    label = Parameter("run", help="a tag")

    def initial(self):
        g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), "EPSG:32633")
        self.t = Field.from_numpy(np.full((4, 4), 10.0), like=g)
        self.report(self.t, "t")
        self.ts = TimeoutputTimeseries("t_mean", self)

    def dynamic(self):
        rate = self.k if self.mode == "linear" else self.k ** 2
        self.t = self.t * (1.0 - rate)
        self.ts.sample(self.t)
        self.report(self.t, "t")
'''

MC = '''
from maplang import *


class Boxes(StaticModel, MonteCarloModel):
    """Static Monte Carlo that fails for large a."""

    a = Parameter(1.0, range=(0.0, 10.0), dist=Uniform(0.0, 2.0), help="size")

    def initial(self):
        if self.a > 1.5:
            raise ValueError("a too large")
        g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2), None)
        self.collect(Field.full(self.a, g), "a_map")
        self.report(Field.full(self.a, g), "a_map")
        self.report(Field.full(2 * self.a, g), "b_map")
'''


@pytest.fixture
def files(tmp_path):
    (tmp_path / "heat.py").write_text(DYNAMIC)
    (tmp_path / "boxes.py").write_text(MC)
    return tmp_path


def test_help_lists_parameters(files, capsys):
    assert main([str(files / "heat.py"), "--help"]) == 0
    out = capsys.readouterr().out
    assert "--samples" in out and "--resume" in out and "--set NAME=VALUE" in out
    assert "model Heat: Explicit cooling of a hot spot." in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("k "))
    assert "0.2" in line and "1/step" in line and "[0, 1]" in line and "cooling rate" in line
    assert "linear|square" in out and "default --steps 3" in out
    assert main([str(files / "boxes.py"), "-h"]) == 0
    assert "[uncertain: Uniform(min=0.0, max=2.0)]" in capsys.readouterr().out


def test_help_without_model(capsys):
    assert main(["--help"]) == 0
    assert "python -m maplang MODEL.py" in capsys.readouterr().out


def test_dynamic_run_layout_and_run_json(files):
    out = files / "o"
    code = main([str(files / "heat.py"), "--out", str(out), "--set", "k=0.5", "--quiet"])
    assert code == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["run.json", "t.tif", "t_0001.tif", "t_0002.tif", "t_0003.tif", "t_mean.csv"]
    np.testing.assert_allclose(readmap(out / "t_0003.tif").values, 10.0 * 0.5**3)
    info = json.loads((out / "run.json").read_text())
    assert info["model"] == "Heat" and info["steps"] == 3 and info["kind"] == "dynamic"
    assert info["parameters"] == {"k": 0.5, "mode": "linear", "label": "run"}
    assert info["monte_carlo"] is None and info["seconds"] >= 0
    rows = list(csv.reader((out / "t_mean.csv").open()))
    assert rows[0] == ["timestep", "1"] and [float(r[1]) for r in rows[1:]] == [5.0, 2.5, 1.25]


def test_steps_and_config(files):
    (files / "case.toml").write_text('mode = "square"\n[run]\nsteps = 2\n')
    out = files / "o2"
    assert (
        main(
            [
                str(files / "heat.py"),
                "--config",
                str(files / "case.toml"),
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert (out / "t_0002.tif").exists() and not (out / "t_0003.tif").exists()
    np.testing.assert_allclose(readmap(out / "t_0002.tif").values, 10.0 * (1 - 0.04) ** 2)
    assert main([str(files / "heat.py"), "--steps", "5", "--out", str(out), "--quiet"]) == 0
    assert (out / "t_0005.tif").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "k=2"], "parameter 'k' (--set): 2.0 is outside the allowed range [0, 1]"),
        (["--set", "mode=cubic"], "'cubic' is not one of 'linear', 'square'"),
        (["--set", "kk=1"], "unknown parameter 'kk' in --set (did you mean 'k'?)"),
        (["--set", "k"], "--set 'k': expected NAME=VALUE"),
        (["--samples", "3"], "--samples apply to Monte Carlo runs; Heat is not a MonteCarloModel"),
        (["--steps", "0"], "--steps must be >= 1"),
        (["--config", "nope.toml"], "--config: no such file"),
    ],
)
def test_bad_options_exit_2_with_a_clear_message(files, capsys, args, message):
    assert main([str(files / "heat.py"), "--out", str(files / "x"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("maplang: error:")


def test_model_file_errors(tmp_path, capsys):
    (tmp_path / "two.py").write_text(
        "from maplang import *\n"
        "class A(StaticModel):\n    def initial(self): pass\n"
        "class B(StaticModel):\n    def initial(self): pass\n"
    )
    assert main([str(tmp_path / "two.py"), "--out", str(tmp_path / "o")]) == 2
    assert "several model classes (A, B); name the one to run with MODEL" in capsys.readouterr().err
    with open(tmp_path / "two.py", "a") as f:
        f.write("MODEL = 'B'\n")
    assert main([str(tmp_path / "two.py"), "--out", str(tmp_path / "o")]) == 0
    assert main([str(tmp_path / "missing.py")]) == 2
    assert "model file not found" in capsys.readouterr().err
    (tmp_path / "static.py").write_text(
        "from maplang import *\nclass S(StaticModel):\n    def initial(self): pass\n"
    )
    assert main([str(tmp_path / "static.py"), "--steps", "3", "--out", str(tmp_path / "o")]) == 2
    assert "StaticModel; --steps needs a DynamicModel" in capsys.readouterr().err


def test_mc_exit_codes_sample_reports_and_failure_message(files, capsys):
    out = files / "mc"
    args = [str(files / "boxes.py"), "--samples", "8", "--seed", "2", "--out", str(out), "--quiet"]
    assert main(args) == 1  # stops at the first sample with a > 1.5
    err = capsys.readouterr().err
    assert "sample " in err and "failed (a=" in err and "ValueError: a too large" in err
    assert main([*args, "--on-error", "continue", "--sample-reports", "b_map"]) == 3
    rows = list(csv.DictReader((out / "samples.csv").open()))
    assert len(rows) == 8
    failed = [r for r in rows if r["status"] == "failed"]
    assert failed and all(float(r["a"]) > 1.5 for r in failed)
    assert all(float(r["a"]) <= 1.5 for r in rows if r["status"] == "ok")
    ok = [r for r in rows if r["status"] == "ok"]
    sample = ok[0]["sample"]
    assert sorted(p.name for p in (out / sample).iterdir()) == ["b_map.tif"]
    mean = np.mean([float(r["a"]) for r in ok])
    np.testing.assert_allclose(readmap(out / "a_map_mean.tif").values, mean, rtol=1e-12)
    info = json.loads((out / "run.json").read_text())
    assert info["monte_carlo"]["result"]["failed"] == [int(r["sample"]) for r in failed]


def test_mc_example_from_the_readme(tmp_path):
    """models/examples/mc_example.py on its bundled DEM, checked against NumPy."""
    out = tmp_path / "mc"
    code = main(
        [
            str(REPO / "models/examples/mc_example.py"),
            "--samples",
            "16",
            "--out",
            str(out),
            "--quiet",
            "--set",
            f"dem={REPO / 'models/examples/data/hillside.tif'}",
        ]
    )
    assert code == 0
    rows = list(csv.DictReader((out / "samples.csv").open()))
    beta = np.arctan(slope(readmap(REPO / "models/examples/data/hillside.tif")).values)
    w = 19.0 * 1.5 * np.cos(beta)
    fs = np.stack(
        [
            (float(r["c"]) + w * np.cos(beta) * np.tan(np.radians(float(r["phi"]))))
            / (w * np.sin(beta))
            for r in rows
        ]
    )
    np.testing.assert_allclose([float(r["fs_mean"]) for r in rows], fs.mean(axis=(1, 2)), rtol=1e-9)
    np.testing.assert_allclose(readmap(out / "fs_mean.tif").values, fs.mean(0), rtol=1e-9)
    np.testing.assert_allclose(readmap(out / "failure_prob.tif").values, (fs < 1).mean(0))
    np.testing.assert_allclose(readmap(out / "fs_p_gt_1.5.tif").values, (fs > 1.5).mean(0))
    np.testing.assert_allclose(
        [float(r["failed_m2"]) for r in rows], (fs < 1).sum(axis=(1, 2)) * 100.0, rtol=1e-12
    )
    phi = np.array([float(r["phi"]) for r in rows])
    assert phi.min() >= 22.0 and phi.max() <= 42.0


def test_python_dash_m_entry_point(tmp_path):
    """The real ``python -m maplang`` process: help output and exit status."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-m", "maplang", "models/examples/mc_example.py", "--help"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "friction angle" in proc.stdout and "TruncNormal(mean=32.0" in proc.stdout


def test_main_module_doctests():
    """pytest's --doctest-modules skips __main__.py; run its examples here."""
    import doctest

    import maplang.__main__ as cli

    result = doctest.testmod(cli, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 5 and result.failed == 0
