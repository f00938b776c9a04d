"""The package graph (issue 24): the five packages are layers (app > can > ctrl > sim >
hil, the shared base), so nothing imports the app and no package imports one above it;
inside them the cores import no ROS and no node. The contracts are in .importlinter,
checked by import-linter's own lint-imports (a wrong import anywhere in the chain breaks a
contract and this test); and every module must be named in some contract, so that a new
package cannot sit outside the layers."""
from __future__ import annotations

import configparser
import pkgutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hydraulics_sim", "hydraulics_ctrl", "hydraulics_can", "hydraulics_hil", "hydraulics_app")


def test_the_import_contracts_are_kept():
    lint = Path(sys.executable).with_name("lint-imports")
    run = subprocess.run([str(lint), str(ROOT / ".importlinter")], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    contracts = configparser.ConfigParser()
    contracts.read(ROOT / ".importlinter")
    n = sum(1 for s in contracts.sections() if s.startswith("importlinter:contract:"))
    assert run.returncode == 0 and f"Contracts: {n} kept, 0 broken." in run.stdout, run.stdout[-3000:] + run.stderr


def test_every_module_below_the_app_is_a_core_or_a_node():
    """A new module of the four lower packages must be listed as a core (and so checked
    for ROS imports) or as a node; the layers contract covers every package whole."""
    contracts = configparser.ConfigParser()
    contracts.read(ROOT / ".importlinter")
    layers = contracts["importlinter:contract:package-layers"]["layers"].split()
    assert set(layers) == set(PACKAGES)
    cores_and_nodes = contracts["importlinter:contract:cores-without-ros"]
    cores = cores_and_nodes["source_modules"].split()
    nodes = [m for m in cores_and_nodes["forbidden_modules"].split() if m.startswith("hydraulics_")]
    modules = []
    for package in PACKAGES:
        if package == "hydraulics_app":
            continue
        for info in pkgutil.walk_packages([str(ROOT / package)], prefix=package + "."):
            modules.append(info.name)
    assert len(modules) > 50
    outside = [m for m in modules if not any(m == n or m.startswith(n + ".") for n in cores + nodes)]
    assert not outside, f"modules neither a core nor a node in .importlinter: {outside}"
