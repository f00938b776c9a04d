"""``./hil run EXE [args]``: start one of the project's executables by name."""
from __future__ import annotations

import importlib
import signal
import sys

from hydraulics_app.executables import EXECUTABLES


def _stop_before_start(signum, frame):  # noqa: ARG001 - signal handler signature
    """SIGTERM while the executable is still being imported (rclpy, numba's cache: seconds
    on a fresh clone): nothing has started, so leave with status 0 as a stopped node does
    (run_node installs its own handler once it runs; the default one ended the process
    with -15: test_sim_node_stops_cleanly_on_sigterm, a fresh clone in session 18)."""
    raise SystemExit(0)


def start(name: str, prog: str, args: list[str]) -> int:
    """Run executable ``name`` as program ``prog`` (its argv[0]) with ``args``."""
    signal.signal(signal.SIGTERM, _stop_before_start)   # before the import: see above
    module, function = EXECUTABLES[name].split(":")
    sys.argv = [prog, *args]
    return getattr(importlib.import_module(module), function)() or 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in EXECUTABLES:
        print("usage: ./hil run EXE [args]\nexecutables: " + ", ".join(sorted(EXECUTABLES)),
              file=sys.stderr)
        return 2
    return start(argv[0], argv[0], argv[1:])


def __getattr__(name: str):
    """``hydraulics_app.run:<executable>``: the console scripts' entry points (setup.py), so
    that ``ros2 run hydraulics_hil <exe>`` gets the early SIGTERM handler too: the
    node's module (rclpy, numba) is imported only after it is installed."""
    if name in EXECUTABLES:
        return lambda: start(name, sys.argv[0], sys.argv[1:])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if __name__ == "__main__":
    sys.exit(main())
