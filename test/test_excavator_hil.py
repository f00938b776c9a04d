"""Seed 000's excavator as a plant (issue 27): its contract (bench file, signal table, DBC),
its virtual rig on config/excavator/rig.dbc in the lockstep HIL loop commanded by an
operator's joystick strokes (its open-loop identification scenario), the recording
replayed through the plant, a command that is none, and the sim node commanded over the
command topic in real time."""
from __future__ import annotations

import subprocess
import sys

import cantools
import numpy as np
import pytest

from hydraulics_can.lockstep_hil import run
from hydraulics_can.protocol import RigProtocol
from hydraulics_hil.paths import config_file, load_yaml
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants import make_plant, plant_files
from hydraulics_sim.replay import replay

from nodes import ROOT

BENCH = "excavator/bench.yaml"
COMMANDS = ("boom_valve", "arm_valve", "bucket_valve", "enable")


def _scales() -> dict[str, float]:
    db = cantools.database.load_file(str(config_file("excavator/rig.dbc")))
    return {s.name: float(s.scale) for m in db.messages if m.name.startswith("RIG_SENSORS") for s in m.signals}


@pytest.fixture(scope="module")
def plant():
    return make_plant("excavator", load_yaml(BENCH))


def test_a_lockstep_hil_recording_of_the_excavator_replays_within_half_a_dbc_step():
    """The rig's twelve sensors go over CAN at the DBC's resolution, so the replay of the
    commands the rig applied must meet every recorded sample within half a bit of its
    signal, and a sample off in time is far outside it.

    The rig's first sample is one step on from the rest it starts in (the virtual rig steps,
    then sends), and the replay starts at the rest. The excavator's rest is not quite
    stationary (the rods creep by their leakage, 0.01 bit a step; with the spools'
    friction on the FC hunts at standby, 0.25 bit of the swash angle a step), so the
    replay gets that step in front: one row under the safe command."""
    bench = load_yaml(BENCH)
    columns = run(bench, open_loop_s=6.0, seed=2)
    assert columns["time"].size == 6000
    assert np.all(columns["enable"][100:] == 1.0) and np.all(columns["enable"][:100] == 0.0)
    for name in ("boom", "arm", "bucket"):   # the strokes move every cylinder
        assert np.ptp(columns[f"{name}_rod_position"]) > 0.01, name   # 25 bits and more
    assert np.nanmax(columns["pump_pressure"]) > 8.0e6 and np.nanmax(columns["ls_pressure"]) > 6.0e6
    before = {k: np.concatenate([[v[0] - 1e-3 if k == "time" else (0.0 if k in COMMANDS else np.nan)], v])
              for k, v in columns.items()}
    simulated = {k: v[1:] for k, v in replay(before, bench).items()}
    scales = _scales()
    for name in make_plant("excavator", bench).sensor_names:
        recorded = columns[name]
        assert np.all(np.isfinite(recorded)), name
        error = np.abs(simulated[name] - recorded)
        assert error.max() <= 0.5 * scales[name] * (1 + 1e-6), (name, error.max() / scales[name])
    for name in ("pump_pressure", "ls_pressure", "swash_angle"):
        assert np.abs(simulated[name][1:] - columns[name][:-1]).max() > 10 * scales[name], name


def test_the_excavators_protocol_carries_its_plant(plant):
    """The plant's commands and sensors are the DBC's, every command is echoed, the safe
    command closes every section and disables, and the bus at 1 kHz stays under 80 %."""
    files = plant_files("excavator")
    table = load_signal_table(files.signals)
    protocol = RigProtocol(files.dbc, table)
    assert set(plant.command_names) == set(table.names("command")) <= set(protocol.signal_of)
    assert set(plant.sensor_names) == set(protocol.sensor_signal_names) - set(table.echoes())
    assert set(table.echoes().values()) == set(plant.command_names)
    rates = {m: 1000.0 for m in protocol.sensor_messages} | {"HOST_COMMAND": 1000.0, "RIG_STATUS": 100.0,
                                                             "HOST_HEARTBEAT": 100.0}
    assert protocol.bus_load(rates) < 0.8, protocol.bus_load(rates)
    assert table.safe_command() == dict.fromkeys(COMMANDS, 0.0)
    # every sensor inside its signal's range at rest (a chamber near vapour pressure included)
    for name, value in zip(plant.sensor_names, plant.sensors()):
        signal = table.by_name(name)
        assert signal.minimum <= value <= signal.maximum, (name, value)


@pytest.mark.parametrize("none", [np.nan, np.inf, "disabled"])
def test_a_command_that_is_none_closes_every_section_and_the_front_holds(plant, none):
    """After 1 s of boom up and arm in, a NaN, infinite or disabled command: no section
    passes flow any more, so the LS line is vented (0), the pump falls to its standby
    (the FC's margin over nothing, under 25 bar), and the rods stand (closed centre and
    load-holding checks: what they move in 0.5 s is the leakage creep, under 0.5 mm)."""
    plant.reset()
    for _ in range(1000):
        plant.step(np.array([0.8, 0.6, 0.0, 1.0]), 1e-3)
    names = plant.sensor_names
    moving = plant.sensors()
    assert moving[names.index("ls_pressure")] > 3.0e6
    command = np.array([0.8, 0.6, 0.0, 0.0]) if none == "disabled" else np.array([0.8, none, 0.0, 1.0])
    for _ in range(100):
        plant.step(command, 1e-3)
    held = plant.sensors()
    for _ in range(500):
        plant.step(command, 1e-3)
    after = plant.sensors()
    assert after[names.index("ls_pressure")] == 0.0
    assert after[names.index("pump_pressure")] < 25e5
    for name in ("boom", "arm", "bucket"):
        k = names.index(f"{name}_rod_position")
        assert abs(after[k] - held[k]) < 0.5e-3, (name, after[k] - held[k])
    assert np.all(np.isfinite(after))


@pytest.mark.parametrize("change, message", [
    ({"shaft_speed": -10.0}, "shaft_speed must be > 0"),
    ({"pump": {"no_such_slot": 1.0}}, "pump.no_such_slot is not a pump parameter"),
    ({"pump": {"bulk_modulus": float("nan")}}, "pump.bulk_modulus: nan is not finite"),
    ({"sections": {"stick": {"valve_area": 1e-5}}}, "sections.stick is not a section"),
    ({"initial": {"boom": 1.5}}, "the boom cylinder's rod is at"),
    ({"pump_design": {"pc_set": 5.0e7}}, "pump_design.pc_set"),
    ({"enabled_effects": ["spool_friction"]}, "not effects of the excavator"),
    ({"effects": {}, "enabled_effects": ["fc_friction"]}, r"enabled effects \['fc_friction'\] have no values"),
    ({"pump": {"fc_static_friction": 2.0}}, "belongs to an effect: set it under effects"),
    ({"effects": {"ls_line_delay": {"ls_line_time_constant": -0.01}}}, "must be finite and >= 0"),
    ({"wheels": 4}, "unknown key"),
    ({"pump": {"bulk_modulus": -1.5e9}}, "pump.bulk_modulus must be > 0"),
    ({"pump": {"air_polytropic_index": 0.0}}, "air_polytropic_index must be 1"),
])
def test_a_wrong_bench_file_is_refused_naming_the_key(change, message):
    bench = {**load_yaml(BENCH), **change}
    with pytest.raises(ValueError, match=message):
        make_plant("excavator", bench)


@pytest.mark.slow
def test_the_sim_node_runs_the_excavator_on_joystick_commands_from_the_command_topic(tmp_path):
    """``./hil launch excavator``: the sim node in real time, the open-loop node sending an
    operator's joystick strokes on the command topic (authorised publisher), the recorder.
    The bag holds the strokes as the sim node applied them (its echo) and a machine that
    answers them: while the boom's section is open to raise, its rod extends, and while
    it is open to lower, it retracts; the pump meets the LS demand with its margin."""
    from hydraulics_hil.csvio import bag_to_table

    bag = tmp_path / "bag"
    done = subprocess.run([sys.executable, "-m", "hydraulics_app.launch", "excavator", "--bag", str(bag),
                           "--duration", "16"], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "scenario finished after 14.0 s" in done.stdout, done.stdout
    columns = bag_to_table(bag, signals="excavator/signals.yaml")
    t = columns["time"]
    assert t[-1] - t[0] > 14.0
    applied = columns["applied_boom_valve"]
    rod = columns["boom_rod_position"]
    rate = np.gradient(rod, t)
    assert np.count_nonzero(applied > 0.3) > 500 and np.count_nonzero(applied < -0.3) > 500
    assert np.median(rate[applied > 0.3]) > 5e-3 and np.median(rate[applied < -0.3]) < -5e-3
    flowing = columns["ls_pressure"] > 5e5
    margin = columns["pump_pressure"][flowing] - columns["ls_pressure"][flowing]
    assert 14e5 < np.median(margin) < 22e5, np.median(margin)


def test_the_lockstep_and_replay_commands_write_the_excavators_own_signals(tmp_path):
    """``./hil run lockstep_hil`` and ``./hil run replay`` on the excavator's bench file read
    and write its signal table (they wrote the EP bench's and refused every other plant's
    columns, leaving an empty file)."""
    from hydraulics_can.lockstep_hil import main as lockstep_main
    from hydraulics_hil.csvio import read_csv
    from hydraulics_sim.replay import main as replay_main

    rig, sim = tmp_path / "rig.csv", tmp_path / "sim.csv"
    assert lockstep_main([str(rig), "--plant-config", BENCH, "--open-loop", "1"]) == 0
    assert replay_main([str(rig), str(sim), "--plant-config", BENCH]) == 0
    recorded, replayed = read_csv(rig, "excavator/signals.yaml"), read_csv(sim, "excavator/signals.yaml")
    assert recorded["time"].size == replayed["time"].size == 1000
    assert set(make_plant("excavator", load_yaml(BENCH)).sensor_names) <= set(replayed)


def test_a_recording_with_the_echo_is_on_the_rigs_cycle_and_one_without_is_aligned():
    """The rig echoes each command in the cycle of the sensors it samples: with the echo
    recorded the diagnosis replays on that cycle (offset 0, not searched); without it, the
    sensors shifted 5 samples later than the commands (a transport delay) are found 5
    samples late, from all signals."""
    from hydraulics_sim.diagnosis import pipeline
    from hydraulics_sim.diagnosis.model import model_for

    rig = load_yaml(BENCH)
    columns = run(rig, open_loop_s=6.0, seed=4)
    model = model_for(rig, BENCH)
    table = load_signal_table(plant_files("excavator").signals)

    def alignment(cols):
        return pipeline.prepare(cols, "<columns>", model, None, 2.0, 1.0, 0.5, "stamps", [], None, table).alignment

    echoed = alignment(columns)
    assert (echoed.lag, echoed.offset_s) == (0, 0.0) and "echo" in echoed.signal, echoed
    late = {k: v for k, v in columns.items() if not k.startswith("applied_")}
    for name in model.sensor_names:   # sample k holds what the sensor read at k - 5
        late[name] = np.concatenate([np.repeat(columns[name][:1], 5), columns[name][:-5]])
    searched = alignment(late)
    assert searched.signal == "all signals" and searched.lag == 5, searched


@pytest.mark.slow
@pytest.mark.parametrize("effect", ["ls_line_delay", None])
def test_a_hidden_ls_line_delay_is_named_from_a_lockstep_hil_recording(tmp_path, effect):
    """A lockstep HIL recording over the DBC (9 s of joystick strokes) of a rig whose LS
    line lags (tau 20 ms) where the bench file's does not: the gap diagnosis, among the
    plant's effects that need no spool friction (the frictions' stick-slip makes their
    replays ~3x slower), names the lag at its size (within 5 %) and the held-out gap
    shrinks by more than 90 %; the rig as the bench file reads "no gap", and neither
    recording is shifted in time (the rig echoes its commands in its sensors' cycle: read
    against the nominal replay instead, the lag biased the offset to -3.5 ms and the fit
    to 81 %). The rig is the project's own model (the inverse crime): this checks the
    excavator's diagnosis contract (replay, parameter vector, initial state, time base),
    not the diagnosis on a foreign rig. Measured: tau 0.02008 s, 1.778 -> 0.019 % (99 %);
    no effect: 0.010 %, no gap (43 s and 32 s)."""
    from hydraulics_hil.csvio import write_csv
    from hydraulics_sim.diagnosis import diagnose

    rig = load_yaml(BENCH)
    rig["enabled_effects"] = [effect] if effect else []
    columns = run(rig, open_loop_s=9.0, seed=3)
    write_csv(columns, tmp_path / "rig.csv", "excavator/signals.yaml")
    result = diagnose(tmp_path / "rig.csv", BENCH, progress=False,
                      candidates=["ls_line_delay", "compensator_leakage", "swash_friction", "entrained_air"])
    assert result.alignment.lag == 0 and result.alignment.offset_s == 0.0, result.alignment
    if effect is None:
        assert result.outcome["verdict"] == "no_gap", result.headline()
        return
    assert result.outcome["named"] == ["ls_line_delay"], result.headline()
    assert result.how_far["shrink_pct"] > 90.0, result.how_far
    scale = next(r for r in result.ranking if r["candidate"] == "ls_line_delay")["scale"]
    assert scale == pytest.approx(1.0, rel=0.05), result.ranking[:3]


def test_the_diagnosis_replays_a_parameter_set_as_the_plant_runs_it(plant):
    """The gap diagnosis's batch replay (its parameter vector, the compiled solver in
    parallel) gives the plant's sensors step by step, bit for bit, for every set of a
    batch; a set with another bulk modulus gives others."""
    from hydraulics_sim.diagnosis.model import model_for

    model = model_for(load_yaml(BENCH), BENCH)
    commands = np.array([[0.6, -0.4, 0.3, 1.0]] * 400 + [[0.0, 0.5, -0.8, 1.0]] * 400)
    plant.reset()
    expected = []
    for row in commands:
        plant.step(row, 1e-3)
        expected.append(plant.sensors())
    params = np.tile(model.parameter_vector(), (3, 1))
    params[2, model.parameter_index["bulk_modulus"]] *= 0.8
    out = np.empty((3, len(commands), model.out_width))
    model.simulate_into(np.tile(plant.rest, (3, 1)), commands, params, 1e-3, out)
    np.testing.assert_array_equal(out[0], np.array(expected))
    np.testing.assert_array_equal(out[1], out[0])
    assert np.abs(out[2] - out[0]).max() > 1e3
