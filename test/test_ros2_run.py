"""`ros2 run hydraulics_hil <exe>` compatibility: build with colcon, resolve every
executable through the ament index exactly as ros2run does
(``get_package_prefix(pkg)/lib/pkg/<exe>``), and start each one."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hydraulics_app.executables import EXECUTABLES

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent

RESOLVE = """
import os, sys
from ament_index_python.packages import get_package_prefix
prefix = get_package_prefix('hydraulics_hil')
for exe in sys.argv[1:]:
    path = os.path.join(prefix, 'lib', 'hydraulics_hil', exe)
    assert os.path.isfile(path) and os.access(path, os.X_OK), path
    print(path)
"""


@pytest.fixture(scope="module")
def install_space(tmp_path_factory):
    work = tmp_path_factory.mktemp("colcon")
    src = work / "src" / "hydraulics_hil"
    # a clean copy of the package, as a user's workspace would hold it
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log",
                                                             "*.egg-info", "__pycache__", ".pytest_cache"))
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}"}
    result = subprocess.run([str(BIN / "colcon"), "build", "--base-paths", "src"], cwd=work, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return work / "install"


def sourced(install: Path, command: str, timeout: float = 60, **kwargs) -> subprocess.CompletedProcess:
    """Run ``command`` in bash after ``source install/setup.bash``, as a ROS user would."""
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH")}
    env["PATH"] = f"{BIN}:{env['PATH']}"
    return subprocess.run(["bash", "-c", f"source {install}/setup.bash && {command}"], env=env, cwd=install,
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def test_every_executable_resolves_and_starts(install_space):
    resolved = sourced(install_space, f"python -c \"{RESOLVE}\" {' '.join(EXECUTABLES)}")
    assert resolved.returncode == 0, resolved.stderr
    paths = resolved.stdout.split()
    assert len(paths) == len(EXECUTABLES)
    for path in paths:
        assert path.startswith(str(install_space))
        started = sourced(install_space, f"{path} --help")
        assert started.returncode == 0, started.stderr
        assert "usage:" in started.stdout


@pytest.mark.slow
def test_installed_sim_node_runs_from_the_install_space(install_space):
    """A real run of the resolved sim_node: its code and config come from install/."""
    where = sourced(install_space, "python -c 'import hydraulics_sim, hydraulics_hil.paths as p; "
                                   "print(hydraulics_sim.__file__); print(p.config_dir())'")
    module_file, config = where.stdout.split()
    assert module_file.startswith(str(install_space)) and config.startswith(str(install_space)), where.stdout
    exe = install_space / "hydraulics_hil" / "lib" / "hydraulics_hil" / "sim_node"
    process = subprocess.Popen(["bash", "-c", f"source {install_space}/setup.bash && exec {exe} "
                                f"--ros-args --params-file {config}/sim_node.yaml -p rate_hz:=200.0"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=install_space)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(process.stdout.readline, "")), daemon=True)
    reader.start()
    deadline = time.monotonic() + 120  # the first start compiles the model (numba) into install/
    while time.monotonic() < deadline and not any("plant ep_bench at 200.0 Hz" in line for line in lines):
        assert process.poll() is None, "".join(lines)
        time.sleep(0.2)
    time.sleep(1.0)
    assert process.poll() is None, "".join(lines)
    process.send_signal(2)
    process.wait(timeout=10)
    reader.join(timeout=5)
    output = "".join(lines)
    assert process.returncode == 0, output
    assert "plant ep_bench at 200.0 Hz" in output


def test_an_installed_node_stopped_while_it_starts_exits_cleanly(install_space):
    """SIGTERM 0.3 s after ``ros2 run``'s executable starts, while it still imports rclpy and
    the model: exit status 0, as a node stopped later (a launcher that gives up on a slow
    start must not see a crash). The console scripts go through hydraulics_app.run, which
    installs the handler before the import; the node module's own ``main`` as the entry
    point ended with -15."""
    exe = install_space / "hydraulics_hil" / "lib" / "hydraulics_hil" / "sim_node"
    process = subprocess.Popen(["bash", "-c", f"source {install_space}/setup.bash && exec {exe}"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=install_space)
    deadline = time.monotonic() + 30
    # the observed event: bash has exec'd the script and the entry point has installed its
    # SIGTERM handler (the kernel's SigCgt mask has bit 15; a fixed 0.3 s after the exec
    # fell before it on a loaded host, in the interpreter's own start-up)
    while not _catches_sigterm(process.pid):
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.002)
    process.send_signal(15)
    output, _ = process.communicate(timeout=30)
    assert process.returncode == 0, output
    assert "plant ep_bench at" not in output, output   # it was stopped while it still started
    assert "Traceback" not in output, output


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` (a Python interpreter, not bash) has a handler for SIGTERM."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        if b"python" not in Path(f"/proc/{pid}/cmdline").read_bytes():
            return False
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    return bool(caught & (1 << (15 - 1)))
