"""``./hil run EXE [args]``: start one of the project's executables by name."""
from __future__ import annotations

import importlib
import sys

from hydraulics_hil.executables import EXECUTABLES


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in EXECUTABLES:
        print("usage: ./hil run EXE [args]\nexecutables: " + ", ".join(sorted(EXECUTABLES)),
              file=sys.stderr)
        return 2
    module, function = EXECUTABLES[argv[0]].split(":")
    sys.argv = [argv[0], *argv[1:]]
    return getattr(importlib.import_module(module), function)() or 0


if __name__ == "__main__":
    sys.exit(main())
