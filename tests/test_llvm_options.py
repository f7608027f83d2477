"""The LLVM setting that lets many-array kernels vectorise (maplang/compile/llvm_options.py)."""

import platform

import numpy as np
import pytest
from numba import njit

import maplang  # noqa: F401  (importing maplang sets the options)

N_IN, N_OUT = 20, 11  # a heavy fused stage: ~200 overlap checks, above LLVM's default 128


def _many_array_kernel():
    ins = [f"a{i}" for i in range(N_IN)]
    outs = [f"o{j}" for j in range(N_OUT)]
    lines = [f"def kernel(n, {', '.join(ins + outs)}):", "    for c in range(n):"]
    for j, o in enumerate(outs):
        terms = " + ".join(
            f"a{(j + k) % N_IN}[c] / (a{(j + k + 1) % N_IN}[c] + 1.0)" for k in range(4)
        )
        lines.append(f"        {o}[c] = {terms}")
    env = {}
    exec("\n".join(lines), env)
    return njit(error_model="numpy")(env["kernel"])


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86 assembly check")
def test_a_kernel_of_many_arrays_vectorises():
    # with LLVM's default limit the column loop stays scalar (only vdivsd); with maplang's,
    # LLVM emits the packed divide of the vector loop
    k = _many_array_kernel()
    rng = np.random.default_rng(0)
    arrays = [rng.random(64) for _ in range(N_IN)] + [np.zeros(64) for _ in range(N_OUT)]
    k(64, *arrays)
    want = sum(arrays[k_ % N_IN] / (arrays[(k_ + 1) % N_IN] + 1.0) for k_ in range(4))
    np.testing.assert_array_equal(arrays[N_IN], want)
    asm = k.inspect_asm(k.signatures[0])
    assert "divpd" in asm
