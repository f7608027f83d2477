"""Benchmark of the runout model: both schemes against the hand-fused reference kernel.

All figures come from one run, on the machine it runs on:

* **fully wet grid** (``--size``, default 1000^2): an inclined, undulating plane under 2 m of
  flow, Voellmy, k = 1, 1 m erodible; Mcell-updates/s (cells x sub-steps / s) of a few
  sub-steps of ``massmov2d`` and ``fv`` through :class:`maplang.runout.RunoutSolver` on 1 and 2
  threads, and through the CLI (``python -m maplang models/runout.py``, wall time of the whole
  command, start-up included), against the hand-fused ``@njit(parallel)`` MassMov2D-like
  kernel of ``../shared/perf/massmov_reference.py`` (imported from there at run time) on the
  same grid size;
* **avaKot** (``../shared/data/avaframe/avaKot``, release ``REL/relKot.shp`` 1 m measured
  normal to the slope as AvaFrame does (``release_normal``), mu = 0.4, xi = 9810 m/s^2, k = 1,
  h_min = 0.01 m, at most 200 s) with both schemes, against AvaFrame's ``com9MoTVoellmy``
  (null simulation, its own virtualenv ``.venv-avaframe``) in the same run: wall time, and the
  peak flow depth footprint (F1 at 0.1 m and the peak) of ``h_max`` against com9's slope-normal
  ``pfd``, with ``h_max`` both vertical and slope-normal (``h_max cos(theta)``);
* **start-up**: ``import`` of the model plus its first sub-step in a fresh process with warm
  caches.

Every solver and reference rate is the best of ``--repeat`` rounds (1 and 2 threads
interleaved, so both see the same background load). Run:
``NUMBA_THREADING_LAYER=omp nice -n 19 .venv/bin/python scripts/bench_runout.py
[--size 1000] [--steps 3] [--repeat 3] [--no-avaframe] [--no-cli]``
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from maplang import Field, Grid, readmap, report
from maplang.framework.runner import load_model_class
from maplang.ops.shallow_flow import bed_slope
from maplang.runout import RunoutSolver
from maplang.vector import rasterize_polygons

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
AVAKOT = SHARED / "data" / "avaframe" / "avaKot"
MODEL = ROOT / "models" / "runout.py"


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def synthetic(n, dx=5.0):
    """Inclined, undulating plane fully covered by 2 m of flow."""
    yy, xx = np.mgrid[0:n, 0:n] * dx
    z = 0.6 * (n * dx - xx) + 3.0 * np.sin(yy / 40.0) * np.cos(xx / 55.0)
    return z, np.full((n, n), 2.0), dx


def wet_solver(scheme, n, schemes):
    """A RunoutSolver on the fully wet grid of :func:`synthetic` (Voellmy, k = 1, 1 m
    erodible, no stopping)."""
    z, h, dx = synthetic(n)
    dem = Field.from_numpy(z, like=Grid.from_origin(0.0, 0.0, dx, (n, n), crs="EPSG:32633"))
    return RunoutSolver(
        dem,
        h,
        erodible=1.0,
        scheme=scheme,
        delta=25.0,
        xi=500.0,
        phi_int=0.0,
        stop_speed=0.0,
        t_end=1e9,
        schemes=schemes,
    )


def solver_rate(scheme, n, steps, schemes) -> float:
    """Mcell-updates/s of ``steps`` sub-steps (after one untimed sub-step)."""
    s = wet_solver(scheme, n, schemes)
    s.substep(1e9)
    t0 = time.perf_counter()
    for _ in range(steps):
        s.substep(1e9)
    return n * n * steps / (time.perf_counter() - t0) / 1e6


def reference_rate(n, steps, threads, clock=time.perf_counter, repeat=1) -> float:
    """Mcell-updates/s of the hand-fused reference step (best of ``repeat`` timings of
    ``steps`` steps on ``clock``, after one untimed step)."""
    os.environ["MM_CACHE"] = "0"  # its disk cache cannot be loaded under a module by path
    ref = _module(SHARED / "perf" / "massmov_reference.py", "massmov_reference")
    numba.set_num_threads(threads)
    state = ref.init_state(n)
    p = ref.params()
    state, bufs = ref.run_fused(state, 1, p)  # compile / load outside the timing
    best = float("inf")
    for _ in range(max(1, repeat)):
        t0 = clock()
        ref.run_fused(state, steps, p, bufs)
        best = min(best, clock() - t0)
    return n * n * steps / best / 1e6


def cli_rate(scheme, n, steps, tmp: Path) -> float:
    """Mcell-updates/s of the whole CLI command (start-up, reading, writing included)."""
    z, h, dx = synthetic(n)
    grid = Grid.from_origin(500000.0, 4000000.0, dx, (n, n), crs="EPSG:32633")
    report(Field.from_numpy(z, like=grid), tmp / "dem.tif")
    report(Field.from_numpy(h, like=grid), tmp / "rel.tif")
    t_end = steps * 0.45 * dx / (2.0 * math.sqrt(9.81 * 2.0))  # about `steps` sub-steps
    cmd = [
        sys.executable,
        "-m",
        "maplang",
        str(MODEL),
        "--quiet",
        "--set",
        f"dem={tmp / 'dem.tif'}",
        "--set",
        f"release={tmp / 'rel.tif'}",
        "--set",
        "erodible=1",
        "--set",
        f"scheme={scheme}",
        "--set",
        "delta=25",
        "--set",
        "xi=500",
        "--set",
        "phi_int=0",
        "--set",
        "stop_speed=0",
        "--set",
        f"t_end={t_end}",
        "--set",
        f"dt_report={t_end}",
        "--out",
        str(tmp / f"out_{scheme}"),
    ]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    sec = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"CLI run failed: {proc.stderr[-2000:]}")
    rows = (tmp / f"out_{scheme}" / "mass_balance.csv").read_text().splitlines()
    substeps = int(rows[-1].split(",")[1])
    return n * n * substeps / sec / 1e6


def avakot(scheme, schemes, t_end=200.0):
    inp = AVAKOT / "Inputs"
    dem = readmap(inp / "avaKot.asc")
    rel = rasterize_polygons(inp / "REL" / "relKot.shp", dem, 1.0)
    t0 = time.perf_counter()
    s = RunoutSolver(
        dem,
        rel,
        release_normal=True,
        scheme=scheme,
        rheology="voellmy",
        delta=math.degrees(math.atan(0.4)),
        xi=9810.0,
        phi_int=0.0,
        t_end=t_end,
        stop_speed=0.01,
        dt_report=1.0,
        h_min=0.01,
        schemes=schemes,
    )
    s.record()
    while not s.stopped:
        s.master_step()
    return time.perf_counter() - t0, s


def time_avaframe():
    py = ROOT / ".venv-avaframe" / "bin" / "python"
    if not py.exists():
        return (
            None,
            "no .venv-avaframe (python -m venv .venv-avaframe && "
            ".venv-avaframe/bin/pip install avaframe)",
            None,
        )
    work = Path(tempfile.mkdtemp(prefix="avakot_"))
    shutil.copytree(AVAKOT, work / "avaKot")
    for p in (work / "avaKot").rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [
            str(py),
            "-m",
            "avaframe.com9MoTVoellmy.runCom9MoTVoellmy",
            str(work / "avaKot"),
            "-st",
            "null",
        ],
        capture_output=True,
        text=True,
        cwd=work,
    )
    sec = time.perf_counter() - t0
    pfd = None
    if proc.returncode == 0:
        found = sorted((work / "avaKot" / "Outputs").rglob("*_pfd.asc"))
        if found:
            pfd = np.nan_to_num(readmap(found[0]).to_numpy(mv=np.nan))
    shutil.rmtree(work, ignore_errors=True)
    if proc.returncode != 0:
        return None, proc.stderr[-2000:], None
    return sec, "", pfd


def f1(a, b, level=0.1) -> float:
    """F1 score of the footprints ``a > level`` and ``b > level``."""
    a, b = a > level, b > level
    return 2.0 * (a & b).sum() / max(a.sum() + b.sum(), 1)


def footprint(s, pfd) -> str:
    """Peak and F1 at 0.1 m of the solver's h_max, vertical and slope-normal, against pfd."""
    h = np.nan_to_num(s.hmax.values)
    zx, zy = bed_slope(Field.from_numpy(s.z0, like=s.grid), domain=s.dom)
    hn = h / np.sqrt(1.0 + zx.values**2 + zy.values**2)  # h cos(theta)
    return (
        f"h_max vertical: peak {h.max():.2f} m, F1 {f1(h, pfd):.3f}; slope-normal: peak "
        f"{hn.max():.2f} m, F1 {f1(hn, pfd):.3f} (com9 pfd peak {pfd.max():.2f} m, "
        f"{int((pfd > 0.1).sum())} cells > 0.1 m)"
    )


STARTUP = """
import time; t0 = time.perf_counter()
import numpy as np
from maplang import Field, Grid
from maplang.framework.runner import load_model_class
import inspect
m = inspect.getmodule(load_model_class({model!r}))
from maplang.ops.shallow_flow import bed_slope
from maplang.runout import RunoutSolver
z = np.zeros((8, 8)); h = np.zeros((8, 8)); h[3:5, 3:5] = 1.0
dem = Field.from_numpy(z, like=Grid.from_origin(0, 0, 1.0, (8, 8), crs="EPSG:32633"))
s = RunoutSolver(dem, h, scheme={scheme!r}, schemes=m.SCHEMES, phi_int=30.0)
s.substep(1.0); s.record()
print(time.perf_counter() - t0)
"""


def startup(scheme) -> float:
    code = STARTUP.format(model=str(MODEL), scheme=scheme)
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)  # warm
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--no-avaframe", action="store_true")
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument(
        "--repeat", type=int, default=3, help="rounds per rate; the best is kept (default 3)"
    )
    args = ap.parse_args(argv)
    schemes = inspect.getmodule(load_model_class(MODEL)).SCHEMES
    n, k, rounds = args.size, args.steps, max(1, args.repeat)
    ref1 = max(reference_rate(n, max(k, 5), 1) for _ in range(rounds))
    print(
        f"fully wet {n}x{n}, Mcell-updates/s; hand-fused reference kernel (1 thread) {ref1:.1f}",
        flush=True,
    )
    for scheme in ("massmov2d", "fv"):
        rates = {1: 0.0, 2: 0.0}
        for _ in range(rounds):  # 1 and 2 threads interleaved: they share the background load
            for t in (1, 2):
                numba.set_num_threads(t)
                rates[t] = max(rates[t], solver_rate(scheme, n, k, schemes))
        line = (
            f"  {scheme:9s} solver 1 thread {rates[1]:.2f} ({rates[1] / ref1:.3f}x the "
            f"reference), 2 threads {rates[2]:.2f} ({rates[2] / rates[1]:.2f}x of 1)"
        )
        if not args.no_cli:
            numba.set_num_threads(1)
            with tempfile.TemporaryDirectory() as tmp:
                cr = cli_rate(scheme, n, k, Path(tmp))
            line += f"; CLI {cr:.2f} ({cr / ref1:.3f}x the reference)"
        print(line, flush=True)
    for scheme in ("massmov2d", "fv"):
        print(
            f"import + first sub-step, warm caches, {scheme}: {startup(scheme):.2f} s", flush=True
        )
    if args.no_avaframe or not AVAKOT.exists():
        return 0
    numba.set_num_threads(1)
    asec, err, pfd = time_avaframe()
    for scheme in ("massmov2d", "fv"):
        avakot(scheme, schemes, t_end=2.0)  # compile / load outside the timing
        sec, s = avakot(scheme, schemes)
        line = (
            f"avaKot {scheme} (mu 0.4, xi 9810, 1 thread): {sec:.1f} s wall for {s.t:.0f} "
            f"s simulated (stopped by {s.stop_reason}), {s.n_sub} sub-steps, peak h_max "
            f"{s.hmax.values.max():.2f} m"
        )
        if asec is not None:
            line += f"; {asec / sec:.1f}x AvaFrame com9MoTVoellmy ({asec:.1f} s)"
        print(line, flush=True)
        if pfd is not None and pfd.shape == s.hmax.shape:
            print(f"  {footprint(s, pfd)}", flush=True)
    if asec is None:
        print(f"AvaFrame com9MoTVoellmy: not run ({err})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
