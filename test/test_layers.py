"""The package graph (issue 24): cores import no ROS, nothing imports the app layer, plant
cores import no controller or CAN code, controller cores no CAN code. The contracts are
in .importlinter, checked by import-linter's own lint-imports (a wrong import anywhere in
the chain breaks a contract and this test); and every module of the four packages must
be named in some contract, so that a new module cannot sit outside the layers."""
from __future__ import annotations

import configparser
import pkgutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hydraulics_sim", "hydraulics_ctrl", "hydraulics_can", "hydraulics_hil")


def test_the_import_contracts_are_kept():
    lint = Path(sys.executable).with_name("lint-imports")
    run = subprocess.run([str(lint), str(ROOT / ".importlinter")], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    contracts = configparser.ConfigParser()
    contracts.read(ROOT / ".importlinter")
    n = sum(1 for s in contracts.sections() if s.startswith("importlinter:contract:"))
    assert run.returncode == 0 and f"Contracts: {n} kept, 0 broken." in run.stdout, run.stdout[-3000:] + run.stderr


def test_every_module_has_a_place_in_the_layers():
    contracts = configparser.ConfigParser()
    contracts.read(ROOT / ".importlinter")
    named = set()
    for section in contracts.sections():
        for key in ("source_modules", "forbidden_modules"):
            named |= {m.strip() for m in contracts[section].get(key, "").split() if m.strip()}
    modules = []
    for package in PACKAGES:
        for info in pkgutil.walk_packages([str(ROOT / package)], prefix=package + "."):
            modules.append(info.name)
    assert len(modules) > 50
    outside = [m for m in modules if not any(m == n or m.startswith(n + ".") for n in named)]
    assert not outside, f"modules in no layer of .importlinter: {outside}"
