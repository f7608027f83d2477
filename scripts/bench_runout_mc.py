"""Throughput of the runout Monte Carlo (models/runout_mc.py): batched vs per-sample massmov2d.

One run of this script prints (timings on a shared machine are noisy: compare the ratios of
one run, not absolute times across runs):

1. **Monte Carlo, default case** -- ``data/peringalam_v1`` + ``models/cases/peringalam_v1.toml``
   (the frozen 960-cell case, the issue's baseline). Its case file uses ``fv``; both paths
   here run ``massmov2d`` (``--set scheme=massmov2d``), as the baseline did: the batched path
   (default ``--batch``) and the per-sample path (``--set batched=false``), each with 2 worker
   processes and a warm Numba cache, and checks that their aggregates and ``samples.csv`` are
   identical. ``--samples`` (default 2000) for the batched path; the per-sample path runs
   ``--samples-single`` samples (default 64) and its 2000-sample time is extrapolated
   linearly (said in the output).
2. **Batch size** -- sample-substeps/s of one worker (1 thread) at B = 1 (the one-sample
   sub-step, :func:`simulate`'s code) and B = 8, 64, 256 (:class:`BatchRunoutSolver`), on the
   default case (``--sim-time`` s simulated per sample; the kernels' region grows as the flow
   spreads, so a short time flatters every B alike) and on a 300 x 300 synthetic slope
   (``--steps`` sub-steps from the release); on the default case also as samples/s (with the
   sub-steps one full sample takes).
3. **msh2021_mc** (real data, ../shared) -- samples/s of today's case (``fv``, one sample at a
   time) and of ``massmov2d`` per sample and batched, each over ``--msh-samples`` samples,
   2 workers, extrapolated to 2000 samples.
4. **Peak RSS** -- of a child process running a batch: the default case at the default B (64)
   and a 500 x 500 slope at B = 64 (``VmHWM`` of the child).

Run: ``nice -n 19 .venv/bin/python scripts/bench_runout_mc.py [--samples 2000]
[--samples-single 64] [--msh-samples 16] [--parts 1234] [--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import filecmp
import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import numpy as np  # noqa: E402

from maplang.framework.runner import (  # noqa: E402
    RunOptions,
    load_case,
    load_model_class,
    run_model,
)

MODEL = ROOT / "models" / "runout_mc.py"
CASE = ROOT / "models" / "cases" / "peringalam_v1.toml"
MSH = ROOT / "models" / "cases" / "msh2021_mc.toml"
MAPS = ("p_reach", "p_depth_0_2", "p_depth_2_4", "h_max_mean", "h_max_sd", "v_max_mean")


def timed_run(case: Path, out: Path, samples: int, sets=(), **kw) -> float:
    opts = RunOptions(
        samples=samples,
        seed=1,
        out=str(out),
        config=str(case),
        quiet=True,
        set=["figures=false", *sets],
        **kw,
    )
    t0 = time.perf_counter()
    rc = run_model(MODEL, opts)
    if rc != 0:
        raise SystemExit(f"Monte Carlo failed (exit {rc})")
    return time.perf_counter() - t0


def same_outputs(a: Path, b: Path) -> bool:
    from maplang import readmap

    for m in MAPS:
        if not np.array_equal(
            readmap(a / f"{m}.tif").values, readmap(b / f"{m}.tif").values, equal_nan=True
        ):
            return False
    return filecmp.cmp(a / "samples.csv", b / "samples.csv", shallow=False)


def runout_script():
    return inspect.getmodule(load_model_class(ROOT / "models" / "runout.py"))


def default_case_inputs(t_end=None):
    """(dem, release, erodible, outlet, params) of the default case with scheme massmov2d."""
    model = load_model_class(MODEL)()
    for k, v in load_case(CASE).parameters.items():
        setattr(model, k, v)
    model.scheme, model.points = "massmov2d", ""
    if t_end is not None:
        model.t_end = float(t_end)
    model.premcloop()
    return model.dem_map, model.release_map, model.erodible_map, model.outlet_map, model


def slope_inputs(n: int):
    """A synthetic n x n slope (5 m cells, 30 deg falling east, a V across) with a 2 m
    release dome near the top and 1 m of erodible depth below it."""
    from maplang import Field, Grid

    dx = 5.0
    g = Grid.from_origin(0.0, n * dx, dx, (n, n), crs=None)
    x = np.arange(n) * dx
    y = np.arange(n) * dx
    dem = np.add.outer(0.2 * np.abs(y - y.mean()), (n * dx - x) * np.tan(np.radians(30.0)))
    rr, cc = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    d2 = ((rr - n / 2) ** 2 + (cc - n / 10) ** 2) / (max(n / 40, 2.0) ** 2)
    release = np.where(d2 < 1.0, 2.0 * (1.0 - d2), 0.0)
    erodible = np.where((cc > n / 10 + n / 40) & (np.abs(rr - n / 2) < n / 20), 1.0, 0.0)
    return Field.from_numpy(dem, like=g), release, erodible


def sample_params(model, B, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(B):
        p = model.solver_params()
        p["xi"] = float(np.clip(rng.normal(250.0, 15.0), 100.0, 600.0))
        p["delta"] = float(np.clip(rng.normal(34.0, 4.0), 0.0, 40.0))
        out.append(p)
    return out


def throughput(inputs, params, B, steps=None):
    """Sample-substeps per second of one worker at batch size B (B = 1: the one-sample
    solver). ``steps``: that many sub-steps (a slope); None: every sample to its stop."""
    from maplang.runout import RunoutSolver
    from maplang.runout.batch_solver import BatchRunoutSolver

    R = runout_script()
    dem, rel, ero, outlet = inputs
    ps = params[:B]
    # warm outside the timing: trace (per grid and path), load the compiled kernels, and
    # touch the scratch buffers of this batch size once (a worker reuses them batch after
    # batch; their first page faults cost more than the steps on a large grid)
    if B == 1:
        RunoutSolver(dem, rel, ero, outlet, schemes=R.SCHEMES, **ps[0]).substep(1.0)
    else:
        BatchRunoutSolver(dem, rel, ero, outlet, ps, R.SCHEMES, R.BATCH_SCHEMES).step()
    t0 = time.perf_counter()
    if B == 1:
        s = RunoutSolver(dem, rel, ero, outlet, schemes=R.SCHEMES, **ps[0])
        if steps is None:
            s.record()
            while not s.stopped:
                s.master_step()
        else:
            for _ in range(steps):
                s.substep(1.0)
        n = s.n_sub
    else:
        b = BatchRunoutSolver(dem, rel, ero, outlet, ps, R.SCHEMES, R.BATCH_SCHEMES)
        if steps is None:
            b.run()
        else:
            for s in b.solvers:
                s.record()
            for _ in range(steps):
                b.step()
        n = sum(s.n_sub for s in b.solvers)
    return n / (time.perf_counter() - t0), n


def child_rss(kind: str, B: int) -> None:
    """(child process) run B samples of ``kind`` for a few sub-steps; print peak RSS (MiB)."""
    from maplang.runout.batch_solver import BatchRunoutSolver

    R = runout_script()
    if kind == "default":
        dem, rel, ero, outlet, model = default_case_inputs(t_end=3.0)
        params = sample_params(model, B)
    else:
        dem, rel, ero = slope_inputs(int(kind))
        outlet = None
        params = [dict(scheme="massmov2d", xi=250.0 + i, delta=30.0) for i in range(B)]
    b = BatchRunoutSolver(dem, rel, ero, outlet, params, R.SCHEMES, R.BATCH_SCHEMES)
    for s in b.solvers:
        s.record()
    for _ in range(3):
        b.step()
    results = [s.result() for s in b.solvers]  # the maps a batch hands to the framework
    # VmHWM: this process image's peak (ru_maxrss would include the forking parent's)
    with open("/proc/self/status") as f:
        hwm = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    print(json.dumps({"rss_mib": hwm / 1024, "samples": len(results), "cells": dem.shape}))


def peak_rss(kind: str, B: int) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    cmd = [sys.executable, __file__, "--child-rss", kind, str(B)]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


MM = ["scheme=massmov2d"]


def part1(args, tmp: Path) -> float:
    """The Monte Carlo on the default case, batched and per sample; returns the mean number
    of sub-steps of a sample."""
    mm = MM
    # warm the caches (both paths, workers too)
    timed_run(CASE, tmp / "warm", 4, mm, executor="processes", workers=2)
    timed_run(CASE, tmp / "warm1", 2, [*mm, "batched=false"], executor="serial")
    print("1. Monte Carlo, peringalam_v1 (960 cells), massmov2d, 2 worker processes, warm")
    n, n1 = args.samples, args.samples_single
    tb = timed_run(CASE, tmp / "batched", n, mm, executor="processes", workers=2)
    ts = timed_run(
        CASE, tmp / "single", n1, [*mm, "batched=false"], executor="processes", workers=2
    )
    tbn = timed_run(CASE, tmp / "batched_n1", n1, mm, executor="processes", workers=2)
    same = same_outputs(tmp / "single", tmp / "batched_n1")
    print(f"   batched (default --batch): {n} samples {tb:7.1f} s  {n / tb:7.2f} samples/s")
    print(
        f"   per sample:                {n1} samples {ts:7.1f} s  {n1 / ts:7.2f} samples/s"
        f"  -> 2000 samples ~{2000 * ts / n1:.0f} s (extrapolated)"
    )
    print(f"   batched, same {n1} samples: {tbn:7.1f} s  {n1 / tbn:7.2f} samples/s")
    print(f"   samples/s batched / per sample: {(n / tb) / (n1 / ts):.1f}x")
    print(f"   aggregates and samples.csv identical ({n1} samples): {same}")
    with open(tmp / "batched" / "samples.csv") as f:  # sub-steps of a full sample
        return float(np.mean([float(r["substeps"]) for r in csv.DictReader(f)]))


def part2(args, per_sample, slope: bool) -> None:
    """Sample-substeps/s at B = 1, 8, 64, 256 (default case; the 300 x 300 slope)."""
    print("2. batch size, one worker, 1 thread (sample-substeps/s)")
    dem, rel, ero, outlet, model = default_case_inputs(t_end=args.sim_time)
    params = sample_params(model, 256)
    rows = []
    for B in (1, 8, 64, 256):
        rate, _ = throughput((dem, rel, ero, outlet), params, B)
        rows.append((B, rate))
    base = rows[0][1]
    full = f"; a full sample: {per_sample:.0f} sub-steps on average" if per_sample else ""
    print(f"   default case ({args.sim_time:g} s simulated{full})")
    for B, rate in rows:
        extra = f"  {rate / per_sample:7.2f} samples/s" if per_sample else ""
        print(f"     B={B:4d}  {rate:9.0f} sample-substeps/s{extra}  x{rate / base:5.1f}")
    if not slope:
        return
    from maplang.framework.montecarlo import _available_memory

    sdem, srel, sero = slope_inputs(300)
    sp = [dict(scheme="massmov2d", xi=250.0 + i, delta=30.0) for i in range(256)]
    print(f"   300 x 300 slope ({args.steps} sub-steps from the release)")
    per_cell = inspect.getmodule(load_model_class(MODEL)).BATCH_BYTES_PER_CELL
    base = None
    for B in (1, 8, 64, 256):
        need = B * 300 * 300 * per_cell
        if need > 0.25 * _available_memory():  # a shared machine: stay well below
            print(f"     B={B:4d}  skipped: needs ~{need / 2**30:.1f} GiB")
            continue
        rate, _ = throughput((sdem, srel, sero, None), sp, B, steps=args.steps)
        base = base or rate
        print(f"     B={B:4d}  {rate:9.1f} sample-substeps/s  x{rate / base:5.1f}")


def part3(args, tmp: Path) -> None:
    """msh2021_mc: fv per sample (the case as it is), massmov2d per sample and batched."""
    m = args.msh_samples
    print(f"3. msh2021_mc ({m} samples, 2 workers, extrapolated to 2000)")
    for label, sets, batch in (
        ("fv, per sample (the case as it is)", [], None),
        ("massmov2d, per sample", [*MM, "batched=false"], None),
        ("massmov2d, batched", MM, max(1, m // 2)),  # one batch per worker
    ):
        timed_run(MSH, tmp / "mshwarm", 2, sets, executor="processes", workers=2)
        t = timed_run(MSH, tmp / "msh", m, sets, executor="processes", workers=2, batch=batch)
        print(f"   {label:36s} {m / t:6.2f} samples/s  2000 samples ~{2000 * t / m:.0f} s")


def part4() -> None:
    print("4. peak RSS of a batch (child process, a few sub-steps, results made)")
    for kind, B in (("default", 64), ("500", 64)):
        r = peak_rss(kind, B)
        print(f"   {kind} case {r['cells']}, B={B}: {r['rss_mib']:.0f} MiB")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000, help="batched Monte Carlo samples")
    ap.add_argument("--samples-single", type=int, default=64, help="per-sample path samples")
    ap.add_argument("--sim-time", type=float, default=40.0, help="s simulated in part 2")
    ap.add_argument("--steps", type=int, default=5, help="sub-steps on the 300 x 300 slope")
    ap.add_argument("--msh-samples", type=int, default=16)
    ap.add_argument("--quick", action="store_true", help="parts 1 and 2 on the default case only")
    ap.add_argument("--parts", default="1234", help="which parts to run (e.g. 34)")
    ap.add_argument("--child-rss", nargs=2, metavar=("KIND", "B"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child_rss:
        child_rss(args.child_rss[0], int(args.child_rss[1]))
        return 0
    import numba

    numba.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="bench_runout_mc_"))
    parts = set("12" if args.quick else args.parts)
    try:
        per_sample = part1(args, tmp) if "1" in parts else None
        if "2" in parts:
            part2(args, per_sample, slope="3" in parts or not args.quick)
        if "3" in parts:
            part3(args, tmp)
        if "4" in parts:
            part4()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
