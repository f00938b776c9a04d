"""hydraulics_sim: plant models, unmodelled-effect terms, the solver, the sim
node, and the sim-to-real gap diagnosis. Only ``sim_node`` imports rclpy."""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path


def numba_source_digest() -> str:
    """Hash of every file that uses numba and of the plants (whose constants compiled code
    reads): the key of a numba cache directory (:func:`_numba_cache_dir`; the SocketCAN VM
    test's portable cache uses it too)."""
    digest = hashlib.sha1()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        if "plants" not in path.relative_to(root).parts and b"numba" not in path.read_bytes():
            continue
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _numba_cache_dir() -> str:
    """A numba cache directory keyed by the hash of the compiled sources.

    numba checks a cached function against its own file only: after an edit of
    ``plants/ep_bench/model.py`` the cached ``solver`` would still run the old model. Keying
    the directory by every file that uses numba and by the plants (whose constants
    compiled code reads) makes such an edit start from a fresh cache."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return str(base / "hydraulics_hil" / "numba" / numba_source_digest())


if not os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()
    if "numba" in sys.modules:  # imported before us: numba read its config already
        sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
