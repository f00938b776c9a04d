"""Test-session set-up: DDS isolation, per-run domain, shared-memory clean-up.

If pytest was started outside ``./hil test`` (e.g. plain ``.venv/bin/pytest``),
the session re-executes itself through ``tools/netns-exec`` so that no node a
test starts can talk to the host network.
"""
from __future__ import annotations

import glob
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent



def pytest_configure(config):
    if os.environ.get("HIL_ISOLATION"):
        return
    capture = config.pluginmanager.getplugin("capturemanager")
    if capture is not None:
        capture.stop_global_capturing()  # give the re-executed session the real stdout
    os.chdir(config.invocation_params.dir)
    # the SocketCAN VM's kernel and QEMU need the network: fetch them before leaving it
    import subprocess
    ensure = str(ROOT / "tools" / "vm" / "ensure-kernel.sh")
    if subprocess.run([ensure, "--check"], capture_output=True).returncode != 0:
        logfile = ROOT / ".cache" / "logs" / "setup-vm.log"
        logfile.parent.mkdir(parents=True, exist_ok=True)
        print(f"[hil] installing QEMU and a Debian kernel with vcan for the SocketCAN tests (apt; log: {logfile})",
              file=sys.stderr)
        with open(logfile, "w") as log:
            if subprocess.run([ensure], stdout=log, stderr=subprocess.STDOUT).returncode != 0:
                print(f"[hil] could not prepare the SocketCAN VM: the vm tests will fail (log: {logfile})",
                      file=sys.stderr)
    wrapper = str(ROOT / "tools" / "netns-exec")
    os.execv(wrapper, [wrapper, sys.executable, "-m", "pytest", *config.invocation_params.args])

SHM_PATTERNS = ("/dev/shm/fastrtps_*", "/dev/shm/sem.fastrtps_*", "/dev/shm/fast_datasharing*")


def _shm_segments() -> set[str]:
    return {p for pattern in SHM_PATTERNS for p in glob.glob(pattern)}


@pytest.fixture(scope="session", autouse=True)
def clean_fastdds_shm():
    """Remove the Fast DDS shared-memory segments this session's processes left.

    Inside ``tools/netns-exec`` /dev/shm is a private tmpfs anyway; in the
    LOCALHOST fallback this keeps the host's /dev/shm clean.
    """
    before = _shm_segments()
    yield
    for path in _shm_segments() - before:
        try:
            os.unlink(path)
        except OSError:
            pass


@pytest.fixture
def ros_node(request):
    """An rclpy node in the test process, on its own context (cleaned up after the test)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f"test_{request.node.name[:40]}".replace("[", "_").replace("]", "_")
                             .replace("-", "_").replace(".", "_"), context=context)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)
