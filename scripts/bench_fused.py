"""Benchmark @fused on the MassMov2D-like step: fused maplang vs hand-fused vs eager vs NumPy.

Runs the step of ``shared/perf/massmov_reference.py`` (fully wet inclined plane with a pile)
four ways on n x n grids, on 1 and 2 threads:

* fused   - :func:`maplang.compile.massmov.massmov_step` under ``@fused`` (ping-pong
            ``out=`` buffers, ``region`` = interior, as the reference holds the ring at 0);
* finite  - the same under ``@fused(finite=True, check=False)`` (no MV tests; docs/fused.md);
* ref     - the reference's hand-fused ``njit(parallel=True, fastmath=True)`` kernel;
* eager   - the same maplang function without ``@fused`` (operator by operator);
* numpy   - the reference's NumPy whole-array version.

Reports Mcell-updates/s (best of ``--repeat`` rounds of ``steps`` steps, fused, finite and
reference alternating within each round; "(differs)" where the finite mode's first step is
not bit-identical to the default's), the ratios fused/ref, finite/ref and fused/eager,
and, in fresh subprocesses, the cold compile time (empty cache: trace, generate, Numba
compile) and the warm cache load time (second process, same cache).

    python scripts/bench_fused.py                 # 300, 1000, 4000 on 1 and 2 threads
    python scripts/bench_fused.py --sizes 1000 --threads 1

Above 1000 x 1000 the run is kept short: 2 timed repetitions of 2 steps (the eager and NumPy
versions: 1 step, once; they allocate ~25 temporary maps, ~3 GB at 4000 x 4000).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REF = ROOT.parent / "shared" / "perf" / "massmov_reference.py"


def load_reference(path: Path):
    os.environ["MM_CACHE"] = "0"  # its disk cache is keyed by whoever imported it first
    spec = importlib.util.spec_from_file_location("massmov_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def best_time(fn, repeat: int) -> float:
    return best_times([fn], repeat)[0]


def best_times(fns, repeat: int) -> list[float]:
    """Best wall time of each function over ``repeat`` rounds; the functions alternate
    within a round, so a change of background load hits all of them alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t)
    return best


def bench_size(ref, n: int, threads: int, steps: int, repeat: int, eager_steps: int):
    from maplang import Field, Grid, fused
    from maplang.compile.massmov import massmov_step

    numba.set_num_threads(threads)
    state = ref.init_state(n)
    p = ref.params()
    g = Grid.from_origin(0.0, n * ref.DX, ref.DX, (n, n))
    h, hu, hv, z = (Field.from_numpy(a, g) for a in state)
    step = fused(massmov_step)
    finite = fused(finite=True, check=False)(massmov_step)
    region = (1, n - 1, 1, n - 1)
    bufs = [Field.from_numpy(np.zeros((n, n)), g) for _ in range(3)]
    fbufs = [Field.from_numpy(np.zeros((n, n)), g) for _ in range(3)]
    step(h, hu, hv, z, *p, out=bufs, region=region)  # trace + compile (or cache load)
    finite(h, hu, hv, z, *p, out=fbufs, region=region)
    same = all(np.array_equal(a.values, b.values) for a, b in zip(bufs, fbufs, strict=True))

    def run_fused(step=step, bufs=bufs):
        cur, nxt = [h, hu, hv], bufs
        for _ in range(steps):
            step(*cur, z, *p, out=nxt, region=region)
            cur, nxt = nxt, cur

    def run_finite():
        run_fused(finite, fbufs)

    rbufs = [np.zeros((n, n)) for _ in range(3)]
    ref.step_fused(*state, *rbufs, p)

    def run_ref():
        ref.run_fused([a for a in state], steps, p, bufs=rbufs)

    def run_numpy():
        ref.run_numpy(list(state), steps, p)

    def run_eager():
        cur = (h, hu, hv)
        for _ in range(eager_steps):
            cur = massmov_step(*cur, z, *p)

    massmov_step(h, hu, hv, z, *p)  # warm the eager kernels
    cells = (n - 2) ** 2
    t_fused, t_finite, t_ref = best_times([run_fused, run_finite, run_ref], repeat)
    rate = {
        "fused": cells * steps / t_fused / 1e6,
        "finite": cells * steps / t_finite / 1e6,
        "finite_same": same,
        "ref": cells * steps / t_ref / 1e6,
        "numpy": cells * steps / best_time(run_numpy, 1) / 1e6,
        "eager": cells * eager_steps / best_time(run_eager, 1) / 1e6,
    }
    return rate


_COLD = """
import sys, time
t0 = time.perf_counter()
import numpy as np
from maplang import Field, Grid, fused
from maplang.compile.massmov import massmov_step
n = 64
g = Grid.from_origin(0.0, n * 5.0, 5.0, (n, n))
f = [Field.from_numpy(np.full((n, n), 0.5), g) for _ in range(4)]
step = fused(massmov_step)
t = time.perf_counter()
step(*f, 0.02, 5.0, 9.81, 1.0, 0.27, 500.0, 1e-4, region=(1, n - 1, 1, n - 1))
print(time.perf_counter() - t, t - t0)
"""


def compile_times():
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, MAPLANG_CACHE_DIR=d)
        out = []
        for _ in range(2):
            r = subprocess.run(
                [sys.executable, "-c", _COLD], env=env, capture_output=True, text=True, check=True
            )
            out.append(float(r.stdout.split()[0]))
    return {"cold_compile_s": out[0], "warm_load_s": out[1]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 1000, 4000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--reference", type=Path, default=DEFAULT_REF)
    ap.add_argument("--json", type=Path, help="also write the figures to this file")
    args = ap.parse_args(argv)
    if not args.reference.exists():
        ap.error(f"--reference {args.reference} not found")
    ref = load_reference(args.reference)
    ct = compile_times()
    print(
        f"cold compile (trace + codegen + Numba, empty cache): {ct['cold_compile_s']:.1f} s; "
        f"warm cache load (new process): {ct['warm_load_s']:.2f} s"
    )
    print(
        "\n| n | threads | fused | finite | ref | eager | numpy | fused/ref | finite/ref "
        "| fused/eager |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for n in args.sizes:
        steps = max(2, int(4e7 / n**2))
        eager_steps = 1 if n > 1000 else 3
        for t in args.threads:
            if t > numba.config.NUMBA_NUM_THREADS:
                continue
            repeat = args.repeat if n <= 1000 else min(args.repeat, 2)
            r = bench_size(ref, n, t, steps, repeat, eager_steps)
            rows.append({"n": n, "threads": t, **r})
            print(
                f"| {n} | {t} | {r['fused']:.1f} | {r['finite']:.1f}"
                f"{'' if r['finite_same'] else ' (differs)'} | {r['ref']:.1f} | "
                f"{r['eager']:.1f} | {r['numpy']:.1f} | {r['fused'] / r['ref']:.2f} | "
                f"{r['finite'] / r['ref']:.2f} | {r['fused'] / r['eager']:.1f} |",
                flush=True,
            )
    print("\nMcell-updates/s (interior cells x steps / best wall time).")
    if args.json:
        args.json.write_text(json.dumps({"compile": ct, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
