"""Benchmark the finite mode of ``@fused`` on the massmov2d sub-step of ``models/runout.py``.

The sub-step (``ADVANCE["voellmy"]`` and ``courant_speed``) is compiled three ways in one
process, and each drives its own :class:`maplang.runout.RunoutSolver` on the fully wet
undulating plane of ``scripts/bench_runout.py`` (2 m of flow, Voellmy, 1 m erodible):

* default - ``@fused`` (every value tested for MV, eager semantics);
* finite  - ``@fused(finite=True)`` (no MV tests; each call checks its inputs);
* nocheck - the finite kernels with the per-call input check switched off (its cost).

Reports Mcell-updates/s (cells x sub-steps / s; best of ``--repeat`` rounds of ``--steps``
sub-steps, the three alternating within each round) on 1 and 2 threads, with the hand-fused
reference kernel of ``../shared/perf/massmov_reference.py`` in the same run, and the largest
difference between the default and finite states after the same sub-steps.

    NUMBA_THREADING_LAYER=omp python scripts/bench_finite.py [--sizes 300 1000] [--threads 1 2]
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

from maplang import Field, Grid, fused
from maplang.compile import api
from maplang.framework.runner import load_model_class
from maplang.runout import RunoutSolver

ROOT = Path(__file__).resolve().parents[1]


def _bench_runout():
    path = ROOT / "scripts" / "bench_runout.py"
    spec = importlib.util.spec_from_file_location("bench_runout", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def variants(model):
    """name -> (ADVANCE["voellmy"], courant_speed, check inputs?)."""
    out = {}
    for name, finite in (("default", False), ("finite", True)):
        adv = fused(model.make_advance("voellmy"), finite=finite)
        out[name] = (adv, fused(model.wave_speed, finite=finite), True)
    out["nocheck"] = (*out["finite"][:2], False)
    return out


def solver(br, model, n):
    z, h, dx = br.synthetic(n)
    dem = Field.from_numpy(z, like=Grid.from_origin(0.0, 0.0, dx, (n, n), crs="EPSG:32633"))
    return RunoutSolver(
        dem,
        h,
        erodible=1.0,
        scheme="massmov2d",
        delta=25.0,
        xi=500.0,
        phi_int=0.0,
        stop_speed=0.0,
        t_end=1e9,
        schemes=model.SCHEMES,
    )


def use(model, variant):
    adv, speed, check = variant
    model.ADVANCE["voellmy"], model.courant_speed = adv, speed
    api.check_inputs = _check if check else (lambda *a, **k: None)


_check = api.check_inputs


def bench(br, model, vs, n, threads, steps, repeat):
    numba.set_num_threads(threads)
    solvers = {}
    for name, v in vs.items():
        use(model, v)
        s = solver(br, model, n)
        s.substep(1e9)  # compile or load outside the timing
        solvers[name] = s
    best = dict.fromkeys(vs, float("inf"))
    for _ in range(repeat):
        for name, v in vs.items():
            use(model, v)
            s = solvers[name]
            t0 = time.perf_counter()
            for _ in range(steps):
                s.substep(1e9)
            best[name] = min(best[name], time.perf_counter() - t0)
    a, b = solvers["default"], solvers["finite"]
    diff = max(
        float(np.max(np.abs(getattr(a, f).values - getattr(b, f).values)))
        for f in ("h", "mx", "my", "z", "k")
    )
    rates = {name: n * n * steps / t / 1e6 for name, t in best.items()}
    return rates, diff, a.n_sub == b.n_sub


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 1000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=4)
    args = ap.parse_args(argv)
    br = _bench_runout()
    model = inspect.getmodule(load_model_class(ROOT / "models" / "runout.py"))
    vs = variants(model)
    kept = (model.ADVANCE["voellmy"], model.courant_speed, True)
    print("massmov2d sub-step, fully wet, Mcell-updates/s (best of rounds, one run)")
    print("| n | threads | reference | default | finite | finite, no check | finite/default "
          "| check cost | finite/reference | max state diff |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        for t in args.threads:
            ref = br.reference_rate(n, max(args.steps, 5), t)
            r, diff, same = bench(br, model, vs, n, t, args.steps, args.repeat)
            print(
                f"| {n} | {t} | {ref:.1f} | {r['default']:.2f} | {r['finite']:.2f} | "
                f"{r['nocheck']:.2f} | {r['finite'] / r['default']:.2f} | "
                f"{100 * (r['nocheck'] / r['finite'] - 1):.1f} % | {r['finite'] / ref:.3f} | "
                f"{diff:.2g}{'' if same else ' (sub-step counts differ)'} |",
                flush=True,
            )
    use(model, kept)
    return 0


if __name__ == "__main__":
    sys.exit(main())
