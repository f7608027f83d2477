"""@fused(device="cuda") under Numba's CUDA simulator matches the CPU path (tiny grids), in the
default and the finite mode."""

from __future__ import annotations

import os
import subprocess
import sys

CODE = r"""
import numpy as np
from maplang import Field, Grid, fused, ifthenelse, mapmaximum, maptotal, shift, shift0, sqrt
from maplang.compile.massmov import massmov_step

g = Grid.from_origin(0, 30, 5.0, (6, 8))
rng = np.random.default_rng(0)
a = rng.random(g.shape)
a[1, 2] = np.nan
A, B = Field.from_numpy(a, g), Field.from_numpy(rng.random(g.shape) - 0.3, g)

def f(a, b, k):
    u = sqrt(b) * k + shift(a, 1, -1)
    return ifthenelse(u > 0.5, u, shift0(b, 0, 1)), maptotal(u), mapmaximum(a * k)

cpu, gpu = fused(f)(A, B, 2.0), fused(device="cuda")(f)(A, B, 2.0)
assert np.array_equal(cpu[0].values, gpu[0].values, equal_nan=True)
assert abs(cpu[1] - gpu[1]) <= 1e-12 * abs(cpu[1]) and cpu[2] == gpu[2]

out = [Field.full(-1.0, g) for _ in range(3)]
fused(device="cuda")(f)(A, B, 2.0, out=(out[0], None, None), region=(1, 5, 2, 7))
assert np.array_equal(out[0].values[1:5, 2:7], cpu[0].values[1:5, 2:7], equal_nan=True)
assert (out[0].values[0] == -1.0).all()

# the finite mode: the same kernels with no MV tests, on data without MV; sqrt of a
# negative b is NaN there, which reductions then include (as on the CPU)
F = Field.from_numpy(np.where(np.isnan(a), 0.25, a), g)
cpu, gpu = fused(finite=True)(f)(F, B, 2.0), fused(device="cuda", finite=True)(f)(F, B, 2.0)
assert np.array_equal(cpu[0].values, gpu[0].values, equal_nan=True)
assert np.isnan(cpu[1]) and np.isnan(gpu[1]) and cpu[2] == gpu[2]
pos = Field.from_numpy(rng.random(g.shape), g)  # (shift's off-map MV is a NaN there too)
cpu, gpu = fused(finite=True)(f)(F, pos, 2.0), fused(device="cuda", finite=True)(f)(F, pos, 2.0)
assert np.array_equal(cpu[0].values, gpu[0].values, equal_nan=True) and cpu[2] == gpu[2]

h = np.zeros(g.shape)
h[1:-1, 1:-1] = 0.5 + rng.random((4, 6))
z = Field.from_numpy(np.add.outer(np.zeros(6), np.linspace(20, 0, 8)), g)
p = (0.02, 5.0, 9.81, 1.0, 0.27, 500.0, 1e-4)
for step in (fused(massmov_step), fused(device="cuda")(massmov_step)):
    s = [Field.from_numpy(h, g), Field.full(0.0, g), Field.full(0.0, g)]
    for _ in range(2):
        step(*s, z, *p, out=s, region=(1, 5, 1, 7))
    if step.device == "cpu":
        ref = [x.values.copy() for x in s]
    else:
        for x, r in zip(s, ref):
            np.testing.assert_allclose(x.values, r, rtol=1e-12, atol=1e-15)
print("ok")
"""


def test_cuda_simulator_matches_cpu(tmp_path):
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1", MAPLANG_CACHE_DIR=str(tmp_path))
    r = subprocess.run(
        [sys.executable, "-c", CODE], env=env, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().endswith("ok")
