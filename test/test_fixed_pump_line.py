"""The fixed pump / line / throttle plant against closed-form physics."""
import math

import numpy as np
import pytest

from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants import make_plant

DT = 1e-3


@pytest.fixture
def params():
    return load_yaml("fixed_pump_line/bench.yaml")


def run(plant, command, seconds):
    for _ in range(int(round(seconds / DT))):
        plant.step(np.asarray(command, dtype=float), DT)
    return plant.sensors()


def test_throttle_equilibrium_is_bernoulli(params):
    plant = make_plant("fixed_pump_line", params)
    omega = 157.08
    for opening in (1.0, 0.6, 0.45):
        p, w, q_pump, q_load = run(plant, [omega, opening, 1.0], 1.0)
        q = params["displacement_m3_per_rev"] * omega / (2 * math.pi)
        area = params["discharge_coefficient"] * params["load_valve_area_m2"] * opening
        expected = params["density_kg_m3"] / 2 * (q / area) ** 2  # seed 000 Eq. (2) solved for dp
        assert p == pytest.approx(expected, rel=1e-3)
        assert q_load == pytest.approx(q_pump, rel=1e-3)  # volume conserved at steady state


def test_relief_valve_caps_pressure(params):
    plant = make_plant("fixed_pump_line", params)
    p, *_ = run(plant, [157.08, 0.0, 1.0], 2.0)  # throttle shut: all flow over the relief
    q = params["displacement_m3_per_rev"] * 157.08 / (2 * math.pi)
    assert p == pytest.approx(params["relief_crack_pa"] + q / params["relief_gradient_m3_s_pa"], rel=1e-3)


def test_compressibility_rate_and_mass_balance(params):
    """dp/dt = beta/V * Q with the outlet shut (seed 000 Eq. (1)), and the integral of
    net flow equals V/beta * delta p over a run with load steps."""
    plant = make_plant("fixed_pump_line", params)
    run(plant, [157.08, 1.0, 1.0], 1.0)
    plant.pressure = 0.0
    p0 = plant.pressure
    p1, _, q_pump, _ = run(plant, [157.08, 0.0, 1.0], 0.01)
    assert (p1 - p0) / 0.01 == pytest.approx(params["bulk_modulus_pa"] / params["line_volume_m3"] * q_pump,
                                             rel=1e-3)
    plant.reset()
    start = plant.pressure
    net_volume = 0.0
    for opening in (1.0, 0.5, 0.8, 0.0, 0.3):
        for _ in range(300):
            plant.step(np.array([157.08, opening, 1.0]), DT)
            p, _, q_pump, q_load = plant.sensors()
            net_volume += (q_pump - q_load - plant.relief_flow(p)) * DT
    compressed = params["line_volume_m3"] / params["bulk_modulus_pa"] * (plant.pressure - start)
    assert net_volume == pytest.approx(compressed, rel=5e-3)


def test_disabled_rig_stops_the_drive(params):
    plant = make_plant("fixed_pump_line", params)
    p, omega, *_ = run(plant, [157.08, 1.0, 0.0], 1.0)
    assert omega == pytest.approx(0.0, abs=1e-9) and p == pytest.approx(0.0, abs=1.0)


def test_bad_parameters_are_refused(params):
    params["line_volume_m3"] = -1.0
    with pytest.raises(ValueError, match="line_volume_m3"):
        make_plant("fixed_pump_line", params)
    with pytest.raises(KeyError, match="available"):
        make_plant("no_such_plant", params)


def test_its_own_protocol_carries_the_bernoulli_equilibrium_through_the_rig_and_bridge(params):
    """The fixed pump line behind the virtual rig on its own signal table and DBC
    (config/fixed_pump_line/: two sensor frames, three commands), read by the bridge's core
    over python-can's virtual bus: armed at 157.08 rad/s and 60 % opening, the pressure
    the bridge publishes settles at the throttle's Bernoulli pressure (seed 000 Eq. (2))
    and the two flows agree, within the DBC's resolution."""
    import time

    import can

    from hydraulics_can.bridge import Bridge
    from hydraulics_can.protocol import STATE_RUNNING, RigProtocol
    from hydraulics_can.virtual_rig import VirtualRig
    from hydraulics_hil.signals import load_signal_table
    from hydraulics_sim.plants import plant_files

    files = plant_files("fixed_pump_line")
    protocol = RigProtocol(files.dbc, load_signal_table(files.signals))
    assert protocol.sensor_messages == ["RIG_SENSORS_1", "RIG_SENSORS_2"]
    now = [0.0]
    samples = []
    rig_bus = can.Bus(interface="virtual", channel="fixed_pump_line_loop", receive_own_messages=False)
    bridge = Bridge(protocol, interface="virtual", channel="fixed_pump_line_loop", heartbeat_timeout_s=60.0,
                    cycle_window_s=None, command_timeout_s=0.1, clock=lambda: now[0],
                    on_sample=lambda stamp, values: samples.append(values))
    try:
        assert bridge.connect()
        rig = VirtualRig(rig_bus, make_plant("fixed_pump_line", load_yaml(files.bench)), protocol, DT)
        omega, opening = 157.08, 0.6
        command = {"drive_speed_setpoint": omega, "load_valve_opening": opening, "enable": 1.0}
        for k in range(1500):
            now[0] = k * DT
            rig.cycle()
            if k == 0:   # the rig's first status frame is in: arm
                deadline = time.monotonic() + 20.0
                while bridge.link.last_status_time is None and time.monotonic() < deadline:
                    time.sleep(0.001)
                assert bridge.arming.request_arm(bridge.rig_refusal())
            bridge.gate.update(list(command), list(command.values()), now[0], 0.0)
            bridge.request_command()
        deadline = time.monotonic() + 20.0
        while len(samples) < 1500 and time.monotonic() < deadline:
            time.sleep(0.001)
    finally:
        bridge.close()
        rig_bus.shutdown()
    assert len(samples) == 1500 and not bridge.link.rejected and not rig.rejected
    assert bridge.link.rig_state == STATE_RUNNING and bridge.arming.armed
    last = samples[-1]
    q = params["displacement_m3_per_rev"] * omega / (2 * math.pi)
    area = params["discharge_coefficient"] * params["load_valve_area_m2"] * opening
    resolution = protocol.resolution()
    assert last["pump_pressure"] == pytest.approx(params["density_kg_m3"] / 2 * (q / area) ** 2,
                                                  rel=1e-3, abs=resolution["pump_pressure"][0])
    assert last["load_flow"] == pytest.approx(last["pump_flow"], abs=2 * resolution["pump_flow"][0])
    assert last["drive_speed"] == pytest.approx(omega, abs=resolution["drive_speed"][0] + 0.01)


def test_the_virtual_rig_runs_it_on_its_own_protocol_and_refuses_what_it_lacks():
    """``virtual_rig --plant fixed_pump_line`` takes the plant's bench file, signal table and
    DBC, runs, and stops cleanly on SIGTERM; a valve dither (the plant has no valve) or an
    effect that is not the plant's ends it at once with one line and status 2."""
    import signal
    import subprocess
    import sys
    import time

    command = [sys.executable, "-m", "hydraulics_can.virtual_rig", "--interface", "virtual", "--channel",
               "fixed_pump_line_cli", "--plant", "fixed_pump_line"]
    for extra, why in ((["--dither", "2"], "no valve whose amplifier dithers"), (["--effects", "valve_deadband"],
                                                                         "not effects of the fixed pump line")):
        refused = subprocess.run(command + extra, capture_output=True, text=True, timeout=120)
        assert refused.returncode == 2 and why in refused.stderr, refused.stderr
        assert "Traceback" not in refused.stderr
    rig = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = rig.stdout.readline()   # printed once its bus is open and it cycles
        assert first.startswith("virtual rig (fixed_pump_line) on virtual:fixed_pump_line_cli"), first
        time.sleep(0.2)
        rig.send_signal(signal.SIGTERM)
        out, err = rig.communicate(timeout=60)
    finally:
        if rig.poll() is None:
            rig.kill()
    assert rig.returncode == 0, err
    assert "virtual rig stopped after" in out and "Traceback" not in err


def test_the_step_converges_to_the_radau_reference_at_first_order(params):
    """The plant's backward-Euler step against its accuracy reference (solve_ivp Radau at
    rtol 1e-9 over each 1 ms output step of the same equations, the input held), on 3 s of
    its identification scenario with all three effects on and the relief valve reached:
    within 0.5 % of each channel's range (rms) at the plant's 1 ms, and the error halves
    with the step (backward Euler is first order; measured 0.22 % and a ratio of 1.99)."""
    from hydraulics_sim.plants.fixed_pump_line import model
    from hydraulics_sim.plants.fixed_pump_line.bench import FixedPumpBench
    from hydraulics_sim.plants.fixed_pump_line.scenarios import identification

    params["enabled_effects"] = ["pump_leakage", "entrained_air", "drive_speed_droop"]
    bench = FixedPumpBench.from_mapping(params)
    p, y0 = bench.parameter_vector(), bench.initial_state()
    inputs = identification(3.0, DT, 1)
    reference = model.reference_simulate(y0, inputs, p, DT)
    assert reference[:, 0].max() > p[model.P["relief_crack_pa"]]   # the relief branch is in it

    def rms_error(substeps):
        out = np.empty((1, inputs.shape[0] * substeps, len(model.OUTPUTS)))
        model.simulate_batch(y0[None, :], np.repeat(inputs, substeps, axis=0), p[None, :], DT / substeps, out)
        error = out[0, substeps - 1::substeps] - reference
        return np.sqrt(np.mean(error ** 2, axis=0)) / np.ptp(reference, axis=0)

    at_1ms, at_half = rms_error(1), rms_error(2)
    assert np.all(at_1ms < 0.005), dict(zip(model.OUTPUTS, at_1ms))
    assert np.all((at_1ms / at_half > 1.7) & (at_1ms / at_half < 2.3)), dict(zip(model.OUTPUTS, at_1ms / at_half))
