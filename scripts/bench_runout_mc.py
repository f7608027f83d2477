"""Throughput of the runout Monte Carlo (models/runout_mc.py) and where a sample's time goes.

Prints samples per second of the same Monte Carlo (same case, seed and samples) with
1 local worker (serial), 2 local worker processes and a Dask LocalCluster of 2 single-thread
workers, all measured in one run, plus a cProfile of one sample split into

* kernel time: the Numba kernels of ``maplang.ops.shallow_flow`` (compiled code),
* per-operator overhead: the Python around them (operator wrappers, Field wrapping, argument
  checks, the solver's sub-step loop, the stopping-rule callback),
* the rest of a sample (reading nothing: inputs are read once in premcloop; the per-sample
  record file, the fold into the aggregates) is what the executor timings add on top.

Run: ``nice -n 19 .venv/bin/python scripts/bench_runout_mc.py [--case peringalam]
[--samples 40] [--no-dask]``. Timings on a shared machine are noisy: compare the ratios of
one run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import os
import pstats
import shutil
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

from maplang.framework.runner import RunOptions, run_model  # noqa: E402 (after the env)

MODEL = ROOT / "models" / "runout_mc.py"


def timed_run(case: Path, out: Path, samples: int, **kw) -> float:
    opts = RunOptions(
        samples=samples,
        seed=1,
        out=str(out),
        config=str(case),
        quiet=True,
        set=["figures=false"],
        **kw,
    )
    t0 = time.perf_counter()
    rc = run_model(MODEL, opts)
    if rc != 0:
        raise SystemExit(f"Monte Carlo failed (exit {rc})")
    return time.perf_counter() - t0


def profile_sample(case: Path, n: int = 3) -> dict:
    """cProfile of ``n`` samples' simulations; kernel vs Python time."""
    from maplang.framework.runner import load_case, load_model_class

    model = load_model_class(MODEL)()
    for k, v in load_case(case).parameters.items():
        setattr(model, k, v)
    model.premcloop()
    model.run_once()  # compile / load the cache
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    subs = 0
    for _ in range(n):
        subs += model.run_once().n_substeps
    pr.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(pr)
    kernel = 0.0
    for (fname, _, func), (_, _, tt, _, _) in st.stats.items():
        # Numba dispatchers show up as calls of their Python function's name with the
        # compiled time as their own time (no Python frames inside)
        if "shallow_flow" in fname and func.startswith("_k"):
            kernel += tt
    total = sum(v[2] for v in st.stats.values())
    return {
        "samples": n,
        "wall_s": wall,
        "profiled_s": total,
        "kernel_s": kernel,
        "python_s": total - kernel,
        "substeps": subs,
        "us_per_substep": 1e6 * wall / max(subs, 1),
        "stats": st,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="peringalam")
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args(argv)
    case = ROOT / "models" / "cases" / f"{args.case}.toml"
    tmp = Path(tempfile.mkdtemp(prefix="bench_runout_mc_"))
    try:
        timed_run(case, tmp / "warm", 2)  # compile / load the caches once
        rows = []
        t = timed_run(case, tmp / "serial", args.samples, executor="serial")
        rows.append(("1 worker (serial)", t))
        t = timed_run(case, tmp / "procs", args.samples, executor="processes", workers=2)
        rows.append(("2 local processes", t))
        if not args.no_dask and importlib.util.find_spec("distributed") is not None:
            from distributed import LocalCluster

            with LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                t = timed_run(
                    case,
                    tmp / "dask",
                    args.samples,
                    executor="dask",
                    scheduler=cluster.scheduler_address,
                )
            rows.append(("Dask LocalCluster, 2 workers", t))
        print(f"case {args.case}, {args.samples} samples, seed 1 (one run of this script)")
        base = rows[0][1]
        for name, t in rows:
            print(
                f"  {name:30s} {t:7.2f} s  {args.samples / t:6.2f} samples/s  "
                f"speed-up {base / t:4.2f}"
            )
        best = min(t for _, t in rows) / args.samples
        print(f"  -> 2000 samples at the best rate: {2000 * best / 60:.1f} min")
        prof = profile_sample(case)
        print(
            f"profile of {prof['samples']} samples (serial, cProfile on): "
            f"{prof['wall_s']:.2f} s wall, {prof['substeps']} sub-steps, "
            f"{prof['us_per_substep']:.0f} us per sub-step"
        )
        print(
            f"  Numba kernels (shallow_flow _k*): {prof['kernel_s']:.2f} s "
            f"({100 * prof['kernel_s'] / prof['profiled_s']:.0f} %)"
        )
        print(
            f"  Python around them (per-operator overhead): {prof['python_s']:.2f} s "
            f"({100 * prof['python_s'] / prof['profiled_s']:.0f} %)"
        )
        prof["stats"].sort_stats("tottime").print_stats(12)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
