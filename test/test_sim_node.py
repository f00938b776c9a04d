"""The sim node as its own process: rate, loss, content against physics, and
its handling of bad commands, seen from another process over DDS."""
from __future__ import annotations

import math
import re
import signal

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState

from hydraulics_hil.paths import load_yaml
from hydraulics_hil.ros import DIAGNOSTIC_QOS, RECORD_QOS, SIGNAL_QOS, signal_message

from nodes import Commander, NodeProcess, spin_until

OMEGA = 157.08



def test_sim_node_rate_and_physics_across_processes(ros_node):
    samples: list[tuple[int, int, dict[str, float]]] = []  # (received ns, seq, values)
    diagnostics: list[dict[str, str]] = []

    def on_sensors(msg: JointState, info) -> None:
        samples.append((info["received_timestamp"], info["publication_sequence_number"],
                        dict(zip(msg.name, msg.position))))

    ros_node.create_subscription(JointState, "/hydraulics/sensors", on_sensors, SIGNAL_QOS)
    ros_node.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda m: diagnostics.extend({kv.key: kv.value for kv in s.values} for s in m.status), DIAGNOSTIC_QOS)
    commander = Commander(ros_node, signals="fixed_pump_line/signals.yaml")   # the plant's own table
    opening = 0.5
    live = {"drive_speed_setpoint": OMEGA, "load_valve_opening": opening, "enable": 1.0}
    ros_node.create_timer(0.01, lambda: commander.send(live))
    ros_node.create_timer(0.1, commander.arm)
    armed = lambda: any(d.get("arm_state") == "armed" for d in diagnostics)  # noqa: E731
    with NodeProcess("sim_node", params_file="config/sim_node.yaml",
                     # a slow test process must not trip the sim's command timeout: this test is about physics
                     params=commander.params(plant="fixed_pump_line", plant_config="fixed_pump_line/bench.yaml",
                                             command_timeout_s=2.0, diagnostics_period_s=0.2)) as sim:
        assert spin_until(ros_node, lambda: len(samples) > 0 and armed(), timeout=20.0), sim.output
        start = len(samples)
        spin_until(ros_node, lambda: False, timeout=3.0)
        window = samples[start:]
        # bad commands are refused whole and counted, and do not disturb the plant
        commander.send({**live, "load_valve_opening": math.nan})
        commander.send({**live, "load_valve_opening": 7.0})
        spin_until(ros_node, lambda: any(int(d.get("rejected_not_finite", 0)) >= 1
                                         and int(d.get("rejected_out_of_range", 0)) >= 1
                                         for d in diagnostics), timeout=3.0)
        assert sim.alive()
    assert sim.process.returncode == 0, sim.output

    seconds = (window[-1][0] - window[0][0]) * 1e-9
    rate = (len(window) - 1) / seconds  # receive side, includes catch-up bursts
    assert rate == pytest.approx(1000.0, rel=0.05), f"sensor rate {rate:.1f} Hz"
    seq = np.array([s for _, s, _ in window])
    assert np.all(np.diff(seq) == 1), "lost or reordered sensor messages"
    # steady state: line pressure equals the throttle's Bernoulli pressure (seed 000 Eq. (2))
    params = load_yaml("fixed_pump_line/bench.yaml")
    q = params["displacement_m3_per_rev"] * OMEGA / (2 * math.pi)
    area = params["discharge_coefficient"] * params["load_valve_area_m2"] * opening
    expected = params["density_kg_m3"] / 2 * (q / area) ** 2
    last = window[-1][2]
    assert last["pump_pressure"] == pytest.approx(expected, rel=0.01)
    assert last["drive_speed"] == pytest.approx(OMEGA, rel=1e-3)
    assert diagnostics, "no /diagnostics from the sim node"
    assert max(int(d["commands_accepted"]) for d in diagnostics) > 100


def test_sim_node_goes_safe_without_commands(ros_node):
    """No command at all: the rig stays disabled (drive at rest, no pressure) and says so.
    (The plant named alone: its own bench file and signal table, config/fixed_pump_line/.)"""
    samples: list[dict[str, float]] = []
    diagnostics: list[str] = []
    ros_node.create_subscription(JointState, "/hydraulics/sensors",
                                 lambda m: samples.append(dict(zip(m.name, m.position))), SIGNAL_QOS)
    ros_node.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: diagnostics.extend(s.message for s in m.status), DIAGNOSTIC_QOS)
    with NodeProcess("sim_node", params={"diagnostics_period_s": 0.2, "plant": "fixed_pump_line"}) as sim:
        assert spin_until(ros_node, lambda: len(samples) > 500 and diagnostics, timeout=20.0), sim.output
    # the four sensors, and the command applied in the step: the table's safe command
    assert set(samples[-1]) == {"pump_pressure", "drive_speed", "pump_flow", "load_flow",
                                "applied_drive_speed_setpoint", "applied_load_valve_opening", "applied_enable"}
    assert samples[-1]["drive_speed"] == 0.0 and samples[-1]["pump_pressure"] == 0.0
    assert (samples[-1]["applied_enable"], samples[-1]["applied_drive_speed_setpoint"],
            samples[-1]["applied_load_valve_opening"]) == (0.0, 0.0, 1.0)
    assert any("safe state" in m for m in diagnostics)


def test_sim_node_stops_cleanly_on_sigterm():
    with NodeProcess("sim_node") as sim:
        import time
        time.sleep(2.0)
        assert sim.alive(), sim.output
        assert sim.stop(signal.SIGTERM) == 0, sim.output


def test_a_sim_node_compiling_its_plant_stops_at_once_on_sigterm(tmp_path):
    """On a cold numba cache (a fresh clone, or an edit of plants/) the EP plant compiles
    for tens of seconds while the node is built; a SIGTERM then must end the process at
    once with status 0, not once the build is done (it took over 10 s: the stop request
    was only noted for the executor loop, which had not begun)."""
    import time
    with NodeProcess("sim_node", env={"NUMBA_CACHE_DIR": str(tmp_path)}) as sim:
        time.sleep(2.0)
        assert sim.alive(), sim.output
        assert sim.stop(signal.SIGTERM) == 0, sim.output
        assert "plant ep_bench at" not in sim.output   # it was still being built


def test_a_node_asked_for_its_stacks_prints_them_and_keeps_running():
    """SIGQUIT: every thread's stack from C (what the launcher and NodeProcess ask a node
    that outlived its stop request for, before they kill it: twice a CI run killed a node
    that said nothing of where it hung); the node goes on and then stops cleanly."""
    import time

    from hydraulics_hil.ros import STACKS_SIGNAL
    with NodeProcess("controller_node") as ctrl:
        deadline = time.monotonic() + 60.0
        while "model pressure control" not in ctrl.output and time.monotonic() < deadline:
            time.sleep(0.1)
        ctrl.process.send_signal(STACKS_SIGNAL)
        while "most recent call first" not in ctrl.output and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "most recent call first" in ctrl.output and 'File "' in ctrl.output, ctrl.output
        assert ctrl.alive(), ctrl.output
        assert ctrl.stop() == 0, ctrl.output


def test_sim_node_refuses_a_wrong_config():
    sim = NodeProcess("sim_node", params={"plant": "no_such_plant"})
    assert sim.process.wait(timeout=20) != 0
    sim.stop()
    from hydraulics_sim.plants import PLANTS
    assert "unknown plant 'no_such_plant'" in sim.output and f"available: {', '.join(sorted(PLANTS))}" in sim.output


@pytest.mark.parametrize("exe, name, value, says", [
    ("sim_node", "command_timeout_s", "nan", "must be a finite number"),   # NaN would never time out
    ("sim_node", "rate_hz", "-5.0", "must be positive"),
    ("controller_node", "sensor_timeout_s", "inf", "must be a finite number"),
    ("can_bridge", "heartbeat_timeout_s", "-0.05", "must not be negative"),
])
def test_a_node_refuses_a_parameter_that_cannot_be_meant(exe, name, value, says):
    """Exit 2 with one line naming the parameter, before anything runs: a NaN safety timeout
    compared false with every age and switched the timeout off without a word."""
    node = NodeProcess(exe, params={name: value})
    assert node.process.wait(timeout=60) == 2
    node.stop()
    assert f"parameter {name} = {value}: {says}" in node.output, node.output
    assert "Traceback" not in node.output


def test_the_controller_refuses_set_point_limits_that_hold_no_value():
    """lowest above highest: a clip into the empty range held every set point at one end."""
    node = NodeProcess("controller_node", params={"pressure_min_pa": 2.0e7, "pressure_max_pa": 1.0e7})
    assert node.process.wait(timeout=60) == 2
    node.stop()
    assert "pressure_setpoint limits: the lowest 2e+07 is above the highest 1e+07" in node.output, node.output


def run_lockstep(ros_node, inputs: np.ndarray) -> np.ndarray:
    """Drive a lockstep sim node: answer sample k (stamp k ms) with command row k."""
    from builtin_interfaces.msg import Time as StampMsg

    from hydraulics_sim.plants.ep_bench.layout import INPUTS
    samples: dict[int, list[float]] = {}
    commander = Commander(ros_node)

    def on_sensors(msg: JointState) -> None:
        k = round((msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec) / 1e6)
        if k in samples:
            return
        samples[k] = list(msg.position)
        if k < len(inputs):
            commander.send(dict(zip(INPUTS, inputs[k])), StampMsg(sec=msg.header.stamp.sec,
                                                                   nanosec=msg.header.stamp.nanosec))

    subscription = ros_node.create_subscription(JointState, "/hydraulics/sensors", on_sensors, SIGNAL_QOS)
    timer = ros_node.create_timer(0.1, commander.arm)   # sample 0 waits for the arm request
    with NodeProcess("sim_node", params=commander.params(lockstep=True, command_timeout_s=0.0)) as sim:
        assert spin_until(ros_node, lambda: len(samples) > len(inputs), timeout=60.0), (len(samples), sim.output)
    ros_node.destroy_subscription(subscription)
    ros_node.destroy_timer(timer)
    commander.destroy()
    return np.array([samples[k] for k in range(1, len(inputs) + 1)])


def test_lockstep_says_what_sample_zero_waits_for(ros_node):
    """A lockstep sim asked for more sensor readers than there are does not start, and says
    why in its log instead of sitting silent at step 0."""
    samples = []
    subscription = ros_node.create_subscription(JointState, "/hydraulics/sensors", samples.append, SIGNAL_QOS)
    with NodeProcess("sim_node", params={"lockstep": True, "lockstep_subscribers": 3}) as sim:
        spin_until(ros_node, lambda: False, timeout=8.0)
    ros_node.destroy_subscription(subscription)
    assert samples == []
    assert re.search(r"sample 0 waits for 3 readers of /hydraulics/sensors \([01] matched so far", sim.output), \
        sim.output


def test_lockstep_runs_are_identical_and_equal_the_offline_simulation(ros_node):
    from hydraulics_sim.plants.ep_bench import scenarios
    from hydraulics_sim.plants.ep_bench.bench import Bench
    from hydraulics_sim.plants.ep_bench.bench import sensor_model

    inputs = scenarios.full_stroke(0.5)
    first = run_lockstep(ros_node, inputs)
    second = run_lockstep(ros_node, inputs)
    assert np.array_equal(first, second)
    offline = sensor_model({}, 1e-3).measure(Bench.from_config().simulate(inputs).outputs)
    sensors = offline.shape[1]
    assert np.array_equal(first[:, :sensors], offline)
    # then the echo of the command applied in each step: sample k + 1 carries command k
    assert np.array_equal(first[:, sensors:], inputs)


def test_loop_statistics_percentiles_match_the_exact_ones_and_stay_cheap():
    """The nodes' run-long timing figures (hydraulics_hil.loopstats): percentiles within
    the bins' resolution of numpy's exact ones on a skewed sample with outliers (what loop
    jitter looks like), zeros counted as zeros, the maximum exact."""
    import numpy as np

    from hydraulics_hil.loopstats import Distribution

    rng = np.random.default_rng(3)
    values = np.concatenate([rng.lognormal(np.log(50e-6), 0.6, 100_000), rng.uniform(5e-3, 40e-3, 700),
                             np.zeros(500)])
    rng.shuffle(values)
    d = Distribution()
    for v in values:
        d.append(float(v))
    assert len(d) == values.size
    assert d.max == values.max()
    for q in (1, 50, 90, 99, 99.9):
        exact = np.percentile(values, q)
        assert d.percentile(q) == pytest.approx(exact, rel=0.012, abs=1e-7), q
    assert d.percentile(0.2) == 0.0


def test_a_publishers_outage_is_not_counted_as_messages_lost_on_the_way():
    """A plant side stopped or restarted for longer than the receiver's timeout sent
    nothing: an outage, apart from the odd sample the transport dropped (issue 23)."""
    from hydraulics_hil.loopstats import SequenceCounter

    counter = SequenceCounter(outage_after=20)   # a 20 ms sensor timeout at 1 kHz
    for index in [0, 1, 2, 4, 5, 600, 601, 603, 603, 602]:   # (a repeat and a late one: not loss)
        counter.update(index)
    assert (counter.received, counter.lost, counter.outages, counter.outage_messages) == (10, 2, 1, 594)
    plain = SequenceCounter()
    for index in [0, 1, 2, 4, 5, 600]:
        plain.update(index)
    assert plain.lost == 595 and plain.outages == 0


def test_sim_node_valve_amplifier_dither_drives_the_coil_as_its_rl_circuit(ros_node):
    """``dither_amplitude_v`` adds the rig amplifier's dither per plant step: at a constant
    command of 6 V, the coil current (seed 002 (11), L di/dt = u - R i) has the mean u/R and
    a 100 Hz component of amplitude A / |R + j w L|."""
    from hydraulics_hil.loopstats import sample_indices

    samples: list[tuple[int, float]] = []
    ros_node.create_subscription(JointState, "/hydraulics/sensors", lambda m: samples.append(
        (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, dict(zip(m.name, m.position))["coil_current"])),
        SIGNAL_QOS)
    commander = Commander(ros_node)
    values = {"valve_voltage": 6.0, "drive_speed_setpoint": OMEGA, "load_valve_opening": 0.4, "enable": 1.0}
    ros_node.create_timer(0.005, lambda: commander.send(values))
    ros_node.create_timer(0.1, commander.arm)
    armed = []
    ros_node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: armed.extend(
        s for s in m.status if s.name == "hydraulics_sim: plant" and s.message.startswith("armed")), DIAGNOSTIC_QOS)
    with NodeProcess("sim_node", params_file="config/sim_node.yaml",
                     params=commander.params(dither_amplitude_v=5.0, dither_frequency_hz=100.0, command_timeout_s=2.0,
                                             diagnostics_period_s=0.2)) as sim:
        assert spin_until(ros_node, lambda: len(samples) > 0 and armed, timeout=20.0), sim.output
        spin_until(ros_node, lambda: False, timeout=1.0)  # the coil's 5 ms transient
        start = len(samples)
        spin_until(ros_node, lambda: len(samples) > start + 1500, timeout=10.0)
    stamps, current = (np.array(x) for x in zip(*samples[start:]))
    t = sample_indices(stamps) * 1e-3
    basis = np.column_stack([np.ones_like(t), np.sin(2 * np.pi * 100 * t), np.cos(2 * np.pi * 100 * t)])
    (mean, a, b), *_ = np.linalg.lstsq(basis, current, rcond=None)
    p = load_yaml("ep_bench/bench.yaml")["parameters"]
    r, inductance = p["coil_resistance"], p["coil_inductance"]
    assert mean == pytest.approx(6.0 / r, rel=0.02)
    assert math.hypot(a, b) == pytest.approx(5.0 / abs(complex(r, 2 * np.pi * 100 * inductance)), rel=0.05)


def test_a_real_time_sim_that_falls_behind_says_so(ros_node):
    """The host freezes the real-time sim for 0.6 s (SIGSTOP), longer than the 0.2 s it
    catches up on: it gives the rest up, says how far its time (its sample stamps) is now
    behind the wall clock on /diagnostics (level WARN) and in its log, and runs on; the
    stamps stay the plant's 1 ms grid, without a hole."""
    import time

    from hydraulics_sim.pacing import MAX_CATCH_UP

    stamps: list[int] = []
    reports: list[tuple[int, str, dict[str, str]]] = []
    # a reader as deep as the recorder's: a stall of this process must not overwrite samples
    ros_node.create_subscription(JointState, "/hydraulics/sensors", lambda m: stamps.append(
        m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), RECORD_QOS)
    ros_node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: reports.extend(
        (s.level, s.message, {kv.key: kv.value for kv in s.values})
        for s in m.status if s.name == "hydraulics_sim: plant"), DIAGNOSTIC_QOS)
    with NodeProcess("sim_node", params={"diagnostics_period_s": 0.2, "command_timeout_s": 30.0}) as sim:
        assert spin_until(ros_node, lambda: len(stamps) > 1000, timeout=30.0), sim.output
        dropped_before = int(reports[-1][2]["dropped_steps"]) if reports else 0
        sim.process.send_signal(signal.SIGSTOP)
        time.sleep(0.6)
        sim.process.send_signal(signal.SIGCONT)
        assert spin_until(ros_node, lambda: reports and int(reports[-1][2]["dropped_steps"]) > dropped_before,
                          timeout=10.0), sim.output
        n = len(stamps)
        spin_until(ros_node, lambda: len(stamps) > n + 500, timeout=10.0)
        assert sim.alive()
    level, message, values = next(r for r in reports if int(r[2]["dropped_steps"]) > dropped_before)
    given_up = int(values["dropped_steps"]) - dropped_before
    assert 600 - MAX_CATCH_UP - 100 <= given_up, values   # a frozen 0.6 s less the 0.2 s caught up on
    assert level == DiagnosticStatus.WARN and "fell behind the wall clock" in message, (level, message)
    assert float(values["behind_wall_clock_s"]) == pytest.approx(int(values["dropped_steps"]) * 1e-3)
    assert "steps given up" in sim.output and "behind the wall clock" in sim.output, sim.output
    steps = np.rint((np.array(stamps) - stamps[0]) / 1e6).astype(np.int64)
    assert np.array_equal(np.diff(steps), np.ones(steps.size - 1)), "a hole in the sample stamps"
