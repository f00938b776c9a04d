"""The launcher: a whole setup from config/setups.yaml, supervised."""
from __future__ import annotations

import subprocess
import sys

from hydraulics_hil.bag import read_raw

from nodes import ROOT


def launch(*args: str, timeout: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hydraulics_hil.launch", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_sim_setup_runs_records_and_stops_cleanly(tmp_path):
    bag = tmp_path / "sim_run"
    result = launch("sim", "--bag", str(bag), "--duration", "6")
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"recording to {bag}" in result.stdout and f"bag: {bag}" in result.stdout
    topics = {}
    for topic, _type, _t, _raw in read_raw(bag):
        topics[topic] = topics.get(topic, 0) + 1
    assert topics.get("/hydraulics/sensors", 0) > 1000 and topics.get("/hydraulics/command", 0) > 1000, topics


def test_a_dying_node_is_named_and_the_launcher_fails(tmp_path):
    result = launch("hil-virtual", "--bag", str(tmp_path / "x"), "--interface", "no_such_interface",
                    "--duration", "30")
    assert result.returncode == 1
    assert "node virtual_rig died" in result.stderr
