"""Benchmark the finite mode of ``@fused`` on the massmov2d sub-step of ``models/runout.py``.

The sub-step (``ADVANCE["voellmy"]`` and ``courant_speed``) is compiled three ways in one
process, and each drives its own :class:`maplang.runout.RunoutSolver` on the fully wet
undulating plane of ``scripts/bench_runout.py`` (2 m of flow, Voellmy, 1 m erodible):

* default - ``@fused`` (every value tested for MV, eager semantics);
* finite  - ``@fused(finite=True)`` (no MV tests; each call checks its inputs);
* nocheck - ``@fused(finite=True, check=False)``: the same kernels, no input check (what
            ``models/runout.py`` uses; the difference is the check's cost).

Reports Mcell-updates/s (cells x sub-steps / s; best of ``--repeat`` rounds of ``--steps``
sub-steps, the three alternating within each round; wall time, or the process's CPU time
with ``--clock cpu``, which on a shared machine keeps descheduling out of 1-thread
figures) on 1 and 2 threads, with the hand-fused
reference kernel of ``../shared/perf/massmov_reference.py`` in the same run, and the largest
difference between the default and finite states after the same sub-steps.

With ``--mc``, also the Monte Carlo throughput of one worker (1 thread) on the default case
``peringalam_v1`` (``scripts/bench_runout_mc.py``'s part 2: every sample to its stop over
``--sim-time`` s, sample-substeps/s) at B = 1 and B = 64, default and finite mode alternating.

    NUMBA_THREADING_LAYER=omp python scripts/bench_finite.py [--sizes 300 1000] [--threads 1 2]
        [--mc] [--sim-time 40]
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import sys
import time
from pathlib import Path

import numba
import numpy as np

from maplang import fused
from maplang.framework.runner import load_model_class

ROOT = Path(__file__).resolve().parents[1]


def _bench_runout():
    path = ROOT / "scripts" / "bench_runout.py"
    spec = importlib.util.spec_from_file_location("bench_runout", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def variants(model):
    """name -> (ADVANCE["voellmy"], courant_speed)."""
    out = {}
    for name, finite, check in (("default", 0, 1), ("finite", 1, 1), ("nocheck", 1, 0)):
        opts = dict(finite=bool(finite), check=bool(check))
        out[name] = (fused(model.make_advance("voellmy"), **opts), fused(model.wave_speed, **opts))
    return out


def use(model, variant):
    model.ADVANCE["voellmy"], model.courant_speed = variant


def bench(br, model, vs, n, threads, steps, repeat, clock=time.perf_counter):
    numba.set_num_threads(threads)
    solvers = {}
    for name, v in vs.items():
        use(model, v)
        s = br.wet_solver("massmov2d", n, model.SCHEMES)
        s.substep(1e9)  # compile or load outside the timing
        solvers[name] = s
    best = dict.fromkeys(vs, float("inf"))
    for _ in range(repeat):
        for name, v in vs.items():
            use(model, v)
            s = solvers[name]
            t0 = clock()
            for _ in range(steps):
                s.substep(1e9)
            best[name] = min(best[name], clock() - t0)
    a, b = solvers["default"], solvers["finite"]
    diff = max(
        float(np.max(np.abs(getattr(a, f).values - getattr(b, f).values)))
        for f in ("h", "mx", "my", "z", "k")
    )
    rates = {name: n * n * steps / t / 1e6 for name, t in best.items()}
    return rates, diff, a.n_sub == b.n_sub


def bench_mc(model, vs, sim_time, repeat):
    """Sample-substeps/s (and sub-steps) per variant at B = 1 and 64 on the default case."""
    spec = importlib.util.spec_from_file_location(
        "bench_runout_mc", ROOT / "scripts" / "bench_runout_mc.py"
    )
    mc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mc)
    mc.runout_script = lambda: model  # (it reloads the file): the module the variants go in
    numba.set_num_threads(1)
    dem, rel, ero, outlet, m = mc.default_case_inputs(t_end=sim_time)
    params = mc.sample_params(m, 64)
    best = {}
    for _ in range(repeat):
        for B in (1, 64):
            for name in vs:
                use(model, vs[name])
                rate, n = mc.throughput((dem, rel, ero, outlet), params, B)
                key = (B, name)
                best[key] = (max(best.get(key, (0.0, n))[0], rate), n)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 1000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=4)
    ap.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="cpu: process CPU time (1 thread on a shared machine: descheduling does not count)",
    )
    ap.add_argument("--mc", action="store_true", help="also the Monte Carlo throughput")
    ap.add_argument("--sim-time", type=float, default=40.0, help="s simulated per MC sample")
    args = ap.parse_args(argv)
    br = _bench_runout()
    model = inspect.getmodule(load_model_class(ROOT / "models" / "runout.py"))
    vs = variants(model)
    kept = (model.ADVANCE["voellmy"], model.courant_speed)
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    print(f"massmov2d sub-step, fully wet, Mcell-updates/s (best of rounds, {args.clock} time)")
    print(
        "| n | threads | reference | default | finite | finite, no check | no check/default "
        "| finite/default | check cost | default/reference | no check/reference | state diff |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        for t in args.threads:
            ref = br.reference_rate(n, max(args.steps, 5), t, clock, args.repeat)
            r, diff, same = bench(br, model, vs, n, t, args.steps, args.repeat, clock)
            d, f, u = r["default"], r["finite"], r["nocheck"]
            print(
                f"| {n} | {t} | {ref:.1f} | {d:.2f} | {f:.2f} | {u:.2f} | {u / d:.2f} | "
                f"{f / d:.2f} | {100 * (u / f - 1):.1f} % | {d / ref:.3f} | {u / ref:.3f} | "
                f"{diff:.2g}{'' if same else ' (sub-step counts differ)'} |",
                flush=True,
            )
    if args.mc:
        best = bench_mc(model, vs, args.sim_time, max(2, args.repeat // 2))
        print(f"Monte Carlo, peringalam_v1, one worker, 1 thread, {args.sim_time:g} s simulated")
        for B in (1, 64):
            d, f, u = (best[(B, name)] for name in ("default", "finite", "nocheck"))
            print(
                f"  B={B:3d}: default {d[0]:.0f}, finite {f[0]:.0f}, finite no check {u[0]:.0f} "
                f"sample-substeps/s (x{f[0] / d[0]:.2f}, x{u[0] / d[0]:.2f}; sub-steps "
                f"{d[1]} / {f[1]} / {u[1]})",
                flush=True,
            )
    use(model, kept)
    return 0


if __name__ == "__main__":
    sys.exit(main())
