"""Real SocketCAN: this machine's kernel has no CAN, so the checks in test/vcan/ run on
a stock Debian kernel booted under QEMU over this machine's root filesystem
(tools/vm/: the test installs QEMU, busybox and the kernel package itself), all in
one boot: kernel filters and receive timestamps, malformed frames from a third
socket, the interface going down and up, and the HIL loop closed over vcan0."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_socketcan_checks_in_a_debian_kernel_vm():
    inner = (f"modprobe vcan && ip link add dev vcan0 type vcan && ip link set vcan0 up && cd {ROOT} && "
             f"HIL_ISOLATION=vm NUMBA_CACHE_DIR=/run/tmp/numba {sys.executable} -m pytest -q -p no:cacheprovider "
             f"--basetemp=/run/tmp/pt test/vcan/vcan_checks.py")
    run = subprocess.run([str(ROOT / "tools" / "vm" / "run-in-vm.sh"), inner], capture_output=True, text=True,
                         timeout=1500)
    print(run.stdout[-4000:], run.stderr[-2000:])
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "5 passed" in run.stdout
