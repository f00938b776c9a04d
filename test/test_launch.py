"""The launcher: a whole setup from config/setups.yaml, supervised."""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from hydraulics_hil.bag import read_raw

from nodes import ROOT


def launch(*args: str, timeout: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hydraulics_app.launch", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_sim_setup_runs_records_and_stops_cleanly(tmp_path):
    """``./hil launch sim``: the recorder first, then the loop; 6 s from when every node is up.
    The bag holds the sim's samples without a hole (its 1 ms stamps) and the controller's
    commands, and every node's output comes prefixed with its name."""
    import numpy as np
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hydraulics_hil.loopstats import sample_indices

    bag = tmp_path / "sim_run"
    result = launch("sim", "--bag", str(bag), "--duration", "6")
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"recording to {bag}" in result.stdout and f"bag: {bag}" in result.stdout
    assert "[recorder] " in result.stdout and "[sim_node] " in result.stdout, result.stdout
    topics: dict[str, list[bytes]] = {}
    for topic, _type, _t, raw in read_raw(bag):
        topics.setdefault(topic, []).append(raw)
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
              for m in (deserialize_message(raw, JointState) for raw in topics.get("/hydraulics/sensors", []))]
    steps = sample_indices(stamps)
    assert steps.size > 1000 and len(topics.get("/hydraulics/command", [])) > 1000, {k: len(v) for k, v in topics.items()}
    assert np.array_equal(np.unique(steps), np.arange(steps[0], steps[-1] + 1)), \
        f"{steps[-1] - steps[0] + 1 - np.unique(steps).size} samples missing"
    # and from the sim's first step on: the bag holds at least as many samples stamped up to
    # the sim's last report as the steps it reports having run (the issue-25 run lacked the
    # first 1.46 s: the recorder matched the sim's writer late; a step run after the report
    # may be stamped on the sim's grid before it, so not "equal")
    from diagnostic_msgs.msg import DiagnosticArray
    reports = [(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, {kv.key: kv.value for kv in s.values})
               for m in (deserialize_message(raw, DiagnosticArray) for raw in topics.get("/diagnostics", []))
               for s in m.status if s.name == "hydraulics_sim: plant"]
    assert reports, "no report of the sim in the bag"
    # the sim's first step waited for the recorder and the controller (start_subscribers 2)
    assert re.search(r"\[sim_node\] .*first step: [2-9] readers", result.stdout), result.stdout[-3000:]
    stamp, values = reports[-1]
    assert sum(1 for t in stamps if t <= stamp) >= int(values["steps"]), (values, len(stamps))


def test_a_dying_node_is_named_and_the_launcher_fails(tmp_path):
    result = launch("hil-virtual", "--bag", str(tmp_path / "x"), "--interface", "no_such_interface",
                    "--duration", "30")
    assert result.returncode == 1
    assert "node virtual_rig died" in result.stderr


def test_realtime_scheduling_from_the_environment():
    """HIL_RT_PRIORITY / HIL_CPUS put a node's process on SCHED_FIFO and pinned CPUs (CI runs
    as root); a bad value is refused with the variable's name."""
    import os
    import subprocess
    import sys

    probe = ("import os; from hydraulics_hil.ros import realtime_from_environment as r; print(r()); "
             "print(os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority, "
             "sorted(os.sched_getaffinity(0)))")
    env = dict(os.environ, HIL_RT_PRIORITY="20", HIL_CPUS="0")
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[1] == "True 20 [0]", out.stdout + out.stderr
    env["HIL_RT_PRIORITY"] = "high"
    bad = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert bad.returncode != 0 and "HIL_RT_PRIORITY='high'" in bad.stderr


def test_the_recorders_disk_writer_runs_below_the_loop_on_sched_fifo():
    """On SCHED_FIFO 50 the recorder's writer thread lowers itself to 49 (closing a bag part
    is ~30 ms of CPU; at the loop's own priority FIFO does not preempt it), while the
    process's other threads keep 50; under normal scheduling nothing changes."""
    import os
    import subprocess
    import sys

    probe = ("import os, threading; from hydraulics_hil.realtime import realtime_from_environment as r, "
             "lower_thread_priority as low; r(); got = []; "
             "t = threading.Thread(target=lambda: got.append((low(), os.sched_getparam(0).sched_priority))); "
             "t.start(); t.join(); print(got[0], os.sched_getparam(0).sched_priority)")
    out = subprocess.run([sys.executable, "-c", probe], env=dict(os.environ, HIL_RT_PRIORITY="50"),
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "('SCHED_FIFO 49', 49) 50", out.stdout + out.stderr
    env = {k: v for k, v in os.environ.items() if k != "HIL_RT_PRIORITY"}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "('', 0) 0", out.stdout + out.stderr


def test_a_nice_value_from_the_environment():
    """HIL_NICE sets the process's nice value under normal scheduling (a hardware stand-in
    that must keep its rate without real-time load, CI runs as root); out of range is refused."""
    import os
    import subprocess
    import sys

    probe = ("import os; from hydraulics_hil.realtime import realtime_from_environment as r; print(r()); "
             "print(os.sched_getscheduler(0) == os.SCHED_OTHER, os.getpriority(os.PRIO_PROCESS, 0))")
    env = {k: v for k, v in os.environ.items() if k not in ("HIL_RT_PRIORITY", "HIL_CPUS")}
    env["HIL_NICE"] = "-7"
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["nice -7", "True -7"], out.stdout + out.stderr
    env["HIL_NICE"] = "25"
    bad = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert bad.returncode != 0 and "HIL_NICE='25'" in bad.stderr


def test_a_hung_teardown_ends_the_process_with_its_stacks():
    """A node whose teardown hangs (rclpy/DDS; seen once in a loaded CI run) leaves by
    itself after SHUTDOWN_TIMEOUT_S with its threads' stacks on stderr: status 1 when its
    own node was not destroyed yet, 0 when only rclpy's shutdown hung."""
    import time

    for phase, code in (("destroying the node", 1), ("rclpy shutdown", 0)):
        probe = ("import time, hydraulics_hil.ros as r; r.SHUTDOWN_TIMEOUT_S = 0.5; "
                 f"r._shutdown_watchdog('probe', [{phase!r}]); time.sleep(30)")
        start = time.monotonic()
        out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=20)
        assert out.returncode == code and time.monotonic() - start < 15
        assert f"teardown hung for 0.5 s in {phase}" in out.stderr and "time.sleep" not in out.stdout
        assert "<module>" in out.stderr   # the main thread's stack


@pytest.mark.slow
def test_a_real_time_sim_recording_diagnosed_against_its_own_bench_file_reads_no_gap(tmp_path):
    """Issue 25: ``./hil launch sim`` for 20 s (its valve amplifier dithers 5 V in the
    plant, as on the rig), bag_to_csv, diagnose against the bench file the sim ran: no
    gap. The sim echoes the command it applied in each step (applied_<command>, dither
    included) and the diagnosis replays that; from the commanded values alone the same
    recording read "no candidate explains it" (6.3 % of range, spool position at
    50-200 Hz)."""
    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_sim.diagnosis import diagnose

    bag = tmp_path / "sim_run"
    result = launch("sim", "--bag", str(bag), "--duration", "20", timeout=150.0)
    assert result.returncode == 0, result.stdout + result.stderr
    columns = bag_to_table(bag)
    assert np.isfinite(columns["applied_valve_voltage"]).all()
    write_csv(columns, tmp_path / "sim.csv")
    diagnosis = diagnose(tmp_path / "sim.csv", progress=False)
    assert diagnosis.outcome["verdict"] == "no_gap", diagnosis.headline()
    assert any("as it echoed them" in note for note in diagnosis.notes), diagnosis.notes


@pytest.mark.slow
def test_a_real_time_hil_recording_over_can_diagnosed_against_its_own_bench_file_reads_no_gap(tmp_path):
    """Issue 25: ``./hil launch hil-virtual --realtime 50 --loop-timeout 0.1`` for 20 s (the
    virtual rig with the bench file's effects, its amplifier dithering 5 V, over
    udp_multicast CAN and DDS; CI runs as root), bag_to_csv, diagnose against that bench
    file: no gap. The bag holds every cycle the bridge published (by ``rig_cycle``), the
    rig echoes the voltage and enable it applied (RIG_SENSORS_5), and the diagnosis puts the
    samples on the rig's cycle count and replays the echo. Measured: 0.054 % of range held
    out, threshold 0.20 %."""
    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_sim.diagnosis import diagnose

    bag = tmp_path / "hil_run"
    group = f"239.74.{np.random.default_rng().integers(1, 250)}.{np.random.default_rng().integers(1, 250)}"
    result = launch("hil-virtual", "--interface", "udp_multicast", "--channel", group, "--bag", str(bag),
                    "--duration", "20", "--realtime", "50", "--loop-timeout", "0.1", timeout=150.0)
    assert result.returncode == 0, result.stdout + result.stderr
    columns = bag_to_table(bag)
    cycles = columns["rig_cycle"]
    assert np.all(np.diff(cycles) >= 1) and cycles.size >= 0.99 * (cycles[-1] - cycles[0] + 1), result.stdout
    assert np.nanmax(np.abs(columns["applied_valve_voltage"] - columns["valve_voltage"])) > 4.0   # the dither
    write_csv(columns, tmp_path / "rig.csv")
    diagnosis = diagnose(tmp_path / "rig.csv", progress=False, time_base="index")
    assert diagnosis.outcome["verdict"] == "no_gap", diagnosis.headline()
    assert any("on the rig's cycle count" in note for note in diagnosis.notes), diagnosis.notes


@pytest.mark.slow
def test_the_real_time_hil_loop_names_the_hidden_effect(tmp_path):
    """Issue 25 item 7, what ``./hil demo --realtime`` does: ``./hil launch hil-virtual
    --realtime 50 --loop-timeout 0.1`` on the demo's 26 s scenario, the virtual rig with the
    bench file's effects plus entrained air and sensor noise (the diagnosis is not told of
    the air), over udp_multicast CAN and DDS; bag_to_csv, then the diagnosis against the
    bench file names entrained_air first. (The rig is the project's own model: this checks
    the real-time recording path, not the diagnosis on a foreign rig.)"""
    import yaml

    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_sim.diagnosis import diagnose

    bench = yaml.safe_load((ROOT / "config" / "ep_bench" / "bench.yaml").read_text())
    effects = ",".join([*bench["enabled_effects"], "entrained_air", "sensor_noise"])
    bag = tmp_path / "hil_run"
    group = f"239.75.{np.random.default_rng().integers(1, 250)}.{np.random.default_rng().integers(1, 250)}"
    result = launch("hil-virtual", "--interface", "udp_multicast", "--channel", group, "--bag", str(bag),
                    "--scenario", "scenario_gap_demo.yaml", "--duration", "29", "--rig-effects", effects,
                    "--realtime", "50", "--loop-timeout", "0.1", timeout=180.0)
    assert result.returncode == 0, result.stdout + result.stderr
    columns = bag_to_table(bag)
    write_csv(columns, tmp_path / "rig.csv")
    diagnosis = diagnose(tmp_path / "rig.csv", progress=False, time_base="index")
    assert diagnosis.outcome["verdict"] == "effect", diagnosis.headline()
    assert diagnosis.outcome["named"][:1] == ["entrained_air"], diagnosis.headline()


def test_loop_timeout_sets_every_watchdog_of_the_loop_and_only_there():
    """``--loop-timeout 0.1``: the rig's command and host timeouts, the bridge's command and
    heartbeat timeouts, the controller's sensor timeout and sample age, after each node's
    own arguments (a later -p wins), except one the setup switches off; the recorder
    untouched; none without it."""
    from hydraulics_app import launch as launcher
    from hydraulics_hil.paths import load_yaml

    setups = load_yaml("setups.yaml")["setups"]
    values = {"config": "C", "bag": "B", "interface": "udp_multicast", "channel": "g", "rig_effects": "",
              "scenario": "s.yaml", "plant_config": ""}
    nodes = {c[3]: c[4:] for c in launcher.build(setups["hil-virtual"], values, 0.1)}
    assert nodes["virtual_rig"][-4:] == ["--command-timeout", "0.1", "--host-timeout", "0.1"]
    assert nodes["can_bridge"][-4:] == ["-p", "command_timeout_s:=0.1", "-p", "heartbeat_timeout_s:=0.1"]
    assert nodes["controller_node"][-4:] == ["-p", "sensor_timeout_s:=0.1", "-p", "sample_max_age_s:=0.1"]
    assert not any("timeout" in part for part in nodes["recorder"])
    # the sim setup switches the sample age off (its stamps are the plant's time): it stays off
    sim = {c[3]: c[4:] for c in launcher.build(setups["sim"], values, 0.1)}
    assert sim["controller_node"][-3:] == ["sample_max_age_s:=0.0", "-p", "sensor_timeout_s:=0.1"], sim
    assert sim["sim_node"][-2:] == ["-p", "command_timeout_s:=0.1"]
    plain = {c[3]: c[4:] for c in launcher.build(setups["hil-virtual"], values)}
    assert not any("timeout" in part for args in plain.values() for part in args)
    result = launch("hil-virtual", "--loop-timeout", "-1")
    assert result.returncode == 2 and "--loop-timeout must be >= 0" in result.stderr


def test_a_rig_recording_that_lost_samples_or_a_rig_that_stopped_is_not_diagnosed():
    """``./hil demo --realtime`` refuses a recording (exit 1, the reason) whose bag kept less
    than 99 % of what the bridge published, or whose rig, by its echoed enable, left its
    running state for more than 5 % of the samples after its first run."""
    from hydraulics_app.demo import untrusted_rig_recording

    n = 20000
    t = np.arange(n) * 1e-3
    enable = np.ones(n)
    enable[:300] = 0.0                                   # not yet armed: not counted
    assert untrusted_rig_recording({"time": t, "applied_enable": enable}, published=n) == ""
    lost = untrusted_rig_recording({"time": t, "applied_enable": enable}, published=2 * n)
    assert "holds 20000 samples of the 40000" in lost and "50.0 %" in lost
    tripped = enable.copy()
    tripped[12000:] = 0.0                                # a latched fault 12 s in
    why = untrusted_rig_recording({"time": t, "applied_enable": tripped}, published=n)
    assert "ran in only 59.4 %" in why and "12.00 s into the recording" in why
    assert "never ran" in untrusted_rig_recording({"time": t, "applied_enable": np.zeros(n)})
    assert "no echo" in untrusted_rig_recording({"time": t})
