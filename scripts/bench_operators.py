"""Operator throughput: maplang (Numba) vs a NumPy/SciPy implementation measured in the same run.

Usage: python scripts/bench_operators.py [--sizes 1000 4000] [--repeat 5] [--skip-compile]

For each operator family (local, focal, zonal/global, flow) and grid size it prints the median
time, the cell throughput (Mcell/s) and the ratio NumPy-time / maplang-time (> 1: maplang is
faster). Then it measures Numba compile time cold (empty cache directory) vs cached, in fresh
subprocesses. Machines are noisy: compare the ratios, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.ndimage as ndi
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import maplang as ml


def timeit(fn, repeat: int) -> float:
    fn()  # warm-up (compilation / cache load, page faults)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


# ---- NumPy / SciPy references ---------------------------------------------------------------
def np_local(a, b, c):
    with np.errstate(all="ignore"):
        r = np.sqrt(a * b + c)
        return np.where(r > 1.0, r, c)


def np_slope_horn(z, cs):
    p = np.pad(z, 1, mode="edge")
    east = p[:-2, 2:] + 2 * p[1:-1, 2:] + p[2:, 2:]
    west = p[:-2, :-2] + 2 * p[1:-1, :-2] + p[2:, :-2]
    south = p[2:, :-2] + 2 * p[2:, 1:-1] + p[2:, 2:]
    north = p[:-2, :-2] + 2 * p[:-2, 1:-1] + p[:-2, 2:]
    dzdx, dzdy = east - west, south - north
    return np.hypot(dzdx, dzdy) / (8 * cs)


def np_windowaverage(a, cells):
    return ndi.uniform_filter(a, size=cells, mode="constant")


def np_areatotal(a, zones):
    sums = np.bincount(zones.ravel(), weights=a.ravel())
    return sums[zones]


_OFFS = {
    1: (1, -1),
    2: (1, 0),
    3: (1, 1),
    4: (0, -1),
    6: (0, 1),
    7: (-1, -1),
    8: (-1, 0),
    9: (-1, 1),
}


def scipy_accuflux(ldd_codes, material):
    """Accumulation by solving (I - A) x = m with A the downstream adjacency (SciPy sparse)."""
    nr, nc = ldd_codes.shape
    idx = np.arange(nr * nc).reshape(nr, nc)
    src, dst = [], []
    for code, (dr, dc) in _OFFS.items():
        rr, cc = np.nonzero(ldd_codes == code)
        src.append(idx[rr, cc])
        dst.append(idx[rr + dr, cc + dc])
    src, dst = np.concatenate(src), np.concatenate(dst)
    a = sp.csr_matrix((np.ones(src.size), (dst, src)), shape=(nr * nc, nr * nc))
    m = sp.identity(nr * nc, format="csr") - a
    return spla.spsolve(m.tocsc(), material.ravel()).reshape(nr, nc)


# ---- benchmark ------------------------------------------------------------------------------
def terrain(n, rng):
    y, x = np.mgrid[0:n, 0:n] / n
    z = 500 + 300 * x + 200 * (y - 0.5) ** 2 + ndi.gaussian_filter(rng.normal(0, 5, (n, n)), 4)
    return z


def run_families(n: int, repeat: int, with_flow: bool):
    rng = np.random.default_rng(0)
    grid = ml.Grid.from_origin(0.0, n * 10.0, 10.0, (n, n), crs="EPSG:32633")
    a_np, b_np, c_np = (rng.uniform(0.1, 2.0, (n, n)) for _ in range(3))
    a, b, c = (ml.Field.from_numpy(x, like=grid) for x in (a_np, b_np, c_np))
    z_np = terrain(n, rng)
    z = ml.Field.from_numpy(z_np, like=grid)
    zones_np = (rng.integers(0, 50, (n, n))).astype(np.int32)
    zones = ml.Field.from_numpy(zones_np, like=grid, scale="nominal")
    cells = n * n
    rows = []

    def add(family, name, ml_fn, np_fn):
        t_ml = timeit(ml_fn, repeat)
        t_np = timeit(np_fn, repeat) if np_fn else float("nan")
        rows.append((family, name, n, t_ml, cells / t_ml / 1e6, t_np, t_np / t_ml))

    def ml_local():
        r = ml.sqrt(a * b + c)
        return ml.ifthenelse(r > 1.0, r, c)

    add("local", "sqrt(a*b+c) > 1 ? : (5 ops)", ml_local, lambda: np_local(a_np, b_np, c_np))
    add("local", "a + b", lambda: a + b, lambda: a_np + b_np)
    add("focal", "slope (Horn)", lambda: ml.slope(z), lambda: np_slope_horn(z_np, 10.0))
    add(
        "focal",
        "windowaverage 50 m",
        lambda: ml.windowaverage(a, 50.0),
        lambda: np_windowaverage(a_np, 5),
    )
    add(
        "zonal",
        "areatotal (50 zones)",
        lambda: ml.areatotal(a, zones),
        lambda: np_areatotal(a_np, zones_np),
    )
    add("global", "maptotal", lambda: ml.maptotal(a), lambda: np.nansum(a_np))
    if with_flow:
        drain = ml.lddcreate(z, 1e31, 1e31, 1e31, 1e31)
        codes = drain.values.astype(np.int64)
        add("flow", "lddcreate", lambda: ml.lddcreate(z, 1e31, 1e31, 1e31, 1e31), None)
        add("flow", "accuflux", lambda: ml.accuflux(drain, a), lambda: scipy_accuflux(codes, a_np))
    return rows


COMPILE_SNIPPET = """
import time, numpy as np
t0 = time.perf_counter()
import maplang as ml
g = ml.Grid.from_origin(0, 100, 10, (10, 10))
z = ml.Field.from_numpy(np.random.default_rng(0).random((10, 10)), like=g)
ml.slope(z); ml.windowaverage(z, 30.0); ml.sqrt(z * z + 1.0) > 1.0
ml.areatotal(z, ml.nominal(z * 3.0)); ml.accuflux(ml.lddcreate(z, 1e31, 1e31, 1e31, 1e31), z)
print(time.perf_counter() - t0)
"""


def compile_times():
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            r = subprocess.run(
                [sys.executable, "-c", COMPILE_SNIPPET],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            )
            out.append(float(r.stdout.strip().splitlines()[-1]))
        return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-compile", action="store_true")
    ap.add_argument(
        "--flow-max",
        type=int,
        default=1000,
        help="largest grid for the flow family (SciPy's sparse solve is slow above)",
    )
    args = ap.parse_args(argv)
    print(
        f"{'family':7} {'operator':30} {'grid':>6} {'maplang s':>10} {'Mcell/s':>9} "
        f"{'numpy s':>9} {'ratio':>7}"
    )
    for n in args.sizes:
        for fam, name, size, t_ml, mcs, t_np, ratio in run_families(
            n, args.repeat, n <= args.flow_max
        ):
            print(f"{fam:7} {name:30} {size:>6} {t_ml:10.4f} {mcs:9.1f} {t_np:9.4f} {ratio:7.2f}")
    if not args.skip_compile:
        cold, warm = compile_times()
        print(
            f"\nimport + first call of the operators: cold cache {cold:.1f} s, "
            f"cached {warm:.1f} s (ratio {cold / warm:.1f}x)"
        )


if __name__ == "__main__":
    main()
