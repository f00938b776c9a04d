"""A project executable as a process of its own, with its output collected as it comes:
what tests, benchmarks and the fault injection start nodes with."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the starting process dies (a test run killed
    by a timeout must not leave real-time nodes running, on SCHED_FIFO, starving the next)."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def dump_stacks_and_kill(process: subprocess.Popen, wait_s: float = 1.0) -> None:
    """Kill a node that outlived its stop request, after asking it for every thread's stack
    (SIGQUIT, answered from C by the node's faulthandler: see hydraulics_hil.ros.run_node),
    so that its output says where it hung."""
    try:
        process.send_signal(signal.SIGQUIT)
        process.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        pass
    if process.poll() is None:
        process.kill()
    process.wait()


class NodeProcess:
    """A project executable started as its own process (``python -m hydraulics_app.run``)."""

    def __init__(self, exe: str, *args: str, params: dict[str, object] | None = None,
                 params_file: str | None = None, env: dict[str, str] | None = None) -> None:
        ros_args: list[str] = []
        if params_file or params:
            ros_args.append("--ros-args")
        if params_file:
            ros_args += ["--params-file", params_file]
        for name, value in (params or {}).items():
            ros_args += ["-p", f"{name}:={value}"]
        self.command = [sys.executable, "-m", "hydraulics_app.run", exe, *args, *ros_args]
        self.exe = exe
        self.process = subprocess.Popen(self.command, cwd=ROOT, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, env={**os.environ, **(env or {})},
                                        preexec_fn=_die_with_parent)
        self.lines: list[str] = []   # its output so far (a thread reads it as it comes)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def alive(self) -> bool:
        return self.process.poll() is None

    def wait_for(self, text: str, timeout: float = 120.0) -> None:
        """Until a line of the node's output contains ``text``: an observed event (a node's
        start-up takes seconds on a loaded host), not a fixed delay."""
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            if not self.alive():
                raise RuntimeError(f"{self.command} exited ({self.process.returncode}) before saying {text!r}:\n"
                                   f"{self.output}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"{self.command} did not say {text!r} in {timeout} s:\n{self.output}")
            time.sleep(0.02)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        if self.alive():
            self.process.send_signal(sig)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            dump_stacks_and_kill(self.process)
            self._reader.join(timeout=5.0)
            raise RuntimeError(f"{self.command} did not stop within {timeout} s:\n{self.output}")
        self._reader.join(timeout=5.0)
        return self.process.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
