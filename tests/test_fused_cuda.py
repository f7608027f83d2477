"""@fused(device="cuda") under Numba's CUDA simulator matches the CPU path (tiny grids), in the
default and the finite mode, one sample and a batch of samples (per-sample numbers, region
spans and active flags), and set_device() moves @fused functions that name no device."""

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

# a batch: a thread per cell and sample, per-sample numbers, spans and active flags
from maplang.compile import FieldBatch, current_device, set_device

hb = FieldBatch(np.stack([a, 2.0 * a, a + 1.0]), g, "scalar")
ks = np.array([2.0, 0.5, 1.5])
jlo = np.array([[0, 2, 1, 3, 0, 0], [0, 0, 4, 0, 2, 0], [0, 0, 0, 0, 0, 0]])
jhi = np.array([[0, 6, 8, 5, 0, 0], [0, 0, 7, 0, 8, 0], [0, 0, 0, 0, 0, 0]])
act = [True, True, False]
cpu = fused(f)(hb, B, ks, region=(1, 5, jlo, jhi), active=act)
gpu = fused(device="cuda")(f)(hb, B, ks, region=(1, 5, jlo, jhi), active=act)
for s in (0, 1):
    assert np.array_equal(cpu[0].sample(s).values, gpu[0].sample(s).values, equal_nan=True)
    assert abs(cpu[1][s] - gpu[1][s]) <= 1e-12 * abs(cpu[1][s]) and cpu[2][s] == gpu[2][s]
    one = fused(f)(Field(hb._data[s], g, hb.scale), B, float(ks[s]), region=(1, 5, jlo[s], jhi[s]))
    assert np.array_equal(one[0].values, gpu[0].sample(s).values, equal_nan=True)
assert np.isnan(gpu[0].sample(0).values[0]).all()  # outside sample 0's spans: MV
assert cpu[1][0] != cpu[1][1]

hs = np.stack([h, 0.5 * h])
dts = np.array([0.02, 0.01])
for step in (fused(massmov_step), fused(device="cuda")(massmov_step)):
    sb = [FieldBatch(hs.copy(), g, "scalar")]
    sb += [FieldBatch.full(0.0, g, 2), FieldBatch.full(0.0, g, 2)]
    for _ in range(2):
        step(*sb, z, dts, *p[1:], out=sb, region=(1, 5, 1, 7))
    if step.device == "cpu":
        ref = [x._data.copy() for x in sb]
    else:
        for x, r in zip(sb, ref):
            np.testing.assert_allclose(x._data, r, rtol=1e-12, atol=1e-15)

# set_device: a function that names no device follows it, at each call
plain = fused(f)
assert plain.device == "cpu" == current_device()
set_device("cuda")
assert plain.device == "cuda"
on_gpu = plain(A, B, 2.0)
assert plain.device == "cuda" and next(iter(plain._exes))[0] == "cuda"
set_device("cpu")
assert np.array_equal(on_gpu[0].values, plain(A, B, 2.0)[0].values, equal_nan=True)
print("ok")
"""


def test_cuda_simulator_matches_cpu(tmp_path):
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1", MAPLANG_CACHE_DIR=str(tmp_path))
    r = subprocess.run(
        [sys.executable, "-c", CODE], env=env, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().endswith("ok")
