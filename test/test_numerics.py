"""The suite's numbers are the pinned ones (tools/pin-numerics.sh), on any host."""
from __future__ import annotations

import os

import numpy as np


def test_the_suite_runs_on_numpys_pinned_kernels():
    """numpy's AVX-512 kernels are off in this process, where the host has them or not: a
    diagnosis verdict of this suite is the one an AVX2 host gives (see tools/pin-numerics.sh)."""
    from numpy._core._multiarray_umath import __cpu_features__

    assert "X86_V4" in os.environ.get("NPY_DISABLE_CPU_FEATURES", "").split()
    assert not __cpu_features__.get("X86_V4") and not __cpu_features__.get("AVX512_ICL")
    # and the kernels still compute: exp(log(x)) == x to a few ulp
    x = np.linspace(0.1, 10.0, 1001)
    assert np.max(np.abs(np.exp(np.log(x)) / x - 1.0)) < 1e-15
