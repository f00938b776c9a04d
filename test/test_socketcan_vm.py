"""Real SocketCAN: this machine's kernel has no CAN, so the checks in test/vcan/ run on
a stock Debian kernel booted under QEMU over this machine's root filesystem
(tools/vm/: the test installs QEMU, busybox and the kernel package itself), all in
one boot: kernel filters and receive timestamps, malformed frames from a third
socket, the interface going down and up, and the HIL loop closed over vcan0."""
from __future__ import annotations

import pytest

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# the numba kernels the HIL-loop check runs, compiled here for a generic x86-64 (the cache
# key then names no CPU: QEMU's "max" is not this host's) and loaded in the guest: compiled
# there under software emulation they took most of a 25 min boot on a slow host (the
# guest's whole run had fitted in 15 min on a faster one)
PORTABLE_NUMBA = {"NUMBA_CPU_NAME": "generic"}
WARM_UP = ("from hydraulics_can.lockstep_hil import run; from hydraulics_hil.paths import load_yaml; "
           "run(load_yaml('ep_bench/bench.yaml'), 'scenario_pressure.yaml', duration_s=0.05)")
VM_TIMEOUT_S = 2400


def portable_numba_cache() -> Path:
    # keyed by the compiled sources, as the host's cache (hydraulics_sim._numba_cache_dir): numba
    # checks a cached solver against solver.py only, so one fixed folder ran the model of
    # before an edit of the plant's layout (pump pressure 0 bar in the loop over vcan0)
    from hydraulics_sim import numba_source_digest
    cache = ROOT / ".cache" / "vm-numba" / numba_source_digest()
    subprocess.run([sys.executable, "-c", WARM_UP], cwd=ROOT, check=True, timeout=1800,
                   env={**os.environ, **PORTABLE_NUMBA, "NUMBA_CACHE_DIR": str(cache)})
    return cache


@pytest.mark.vm
def test_socketcan_checks_in_a_debian_kernel_vm():
    cache = portable_numba_cache()
    inner = (f"modprobe vcan && ip link add dev vcan0 type vcan && ip link set vcan0 up && cd {ROOT} && "
             f"cp -r {cache} /run/tmp/numba && "
             f"HIL_ISOLATION=vm NUMBA_CACHE_DIR=/run/tmp/numba NUMBA_CPU_NAME=generic {sys.executable} -m pytest "
             f"-q -p no:cacheprovider --durations=5 --basetemp=/run/tmp/pt test/vcan/vcan_checks.py")
    run = subprocess.run([str(ROOT / "tools" / "vm" / "run-in-vm.sh"), inner], capture_output=True, text=True,
                         timeout=VM_TIMEOUT_S + 300, env={**os.environ, "VM_TIMEOUT": str(VM_TIMEOUT_S)})
    print(run.stdout[-4000:], run.stderr[-2000:])
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "5 passed" in run.stdout
