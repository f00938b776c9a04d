"""Gap diagnosis: each stage against a known answer, and a slice of the blinded
benchmark end to end (recordings from the virtual rig over the DBC)."""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants.ep_bench import scenarios
from hydraulics_sim.plants.ep_bench.bench import Bench
from hydraulics_sim.diagnosis import DiagnosisError, diagnose, metrics, recording, where
from hydraulics_sim.diagnosis.periodic import PRESENT_RATIO
from hydraulics_sim.plants.ep_bench import model as ep_bench
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants.ep_bench.diagnosis import EPBenchDiagnosis
from hydraulics_sim.plants.ep_bench.layout import INPUTS
from hydraulics_sim.plants.ep_bench.effects import EFFECTS
from hydraulics_sim.plants.ep_bench.bench import sensor_model

EFFECT_SHAPES = {name: cls.shapes for name, cls in EFFECTS.items()}

DT = 1e-3
UNITS = {s.name: s.unit for s in load_signal_table().signals}


@pytest.fixture(scope="module")
def nominal():
    return Bench.from_config("ep_bench/bench.yaml", effects=[])


def synthetic(bench: Bench, inputs: np.ndarray, noise: float = 0.001, delay: int = 0, seed: int = 3) -> dict:
    """A recording of ``bench`` (the 'rig') in the csvio convention, with sensor noise
    (fraction of the table range) and a sensor delay of ``delay`` samples."""
    result = bench.simulate(inputs)
    first = np.empty(ep_bench.OUT_WIDTH)
    ep_bench.outputs(bench.initial_state(), inputs[0], bench.parameter_vector(), first)
    outputs = np.vstack([first[None, :ep_bench.N_OUTPUTS], result.outputs])
    sensors = sensor_model({"sensor_noise": {"relative_std": noise}, "sensor_delay": {"delay_s": delay * DT}}, DT, seed)
    measured = sensors.measure(outputs)
    columns = {"time": np.arange(outputs.shape[0]) * DT}
    columns.update({n: measured[:, i] for i, n in enumerate(sensors.names)})
    for j, n in enumerate(INPUTS):
        columns[n] = np.append(inputs[:, j], inputs[-1, j])
    return columns


def test_noise_floor_read_through_a_spectral_line_and_slow_signal():
    rng = np.random.default_rng(0)
    t = np.arange(60000) * DT
    sigma = 0.013
    x = 2.0 * np.sin(2 * np.pi * 0.7 * t) + 0.05 * np.sin(2 * np.pi * 225 * t) + sigma * rng.standard_normal(t.size)
    assert metrics.noise_std(x[:, None], DT)[0] == pytest.approx(sigma, rel=0.05)


def test_known_time_offset_is_recovered(nominal):
    inputs = scenarios.identification(10.0, seed=2)
    columns = synthetic(nominal, inputs, delay=7)
    prepared = recording.prepare(columns, EPBenchDiagnosis(nominal))
    sim = nominal.simulate(prepared.inputs, y0=prepared.y0)
    cols = sensor_model({}, DT).columns[prepared.columns]
    alignment = metrics.align(prepared, sim.outputs[:, cols], EPBenchDiagnosis.alignment_signal)
    assert alignment.lag == 7
    assert alignment.offset_s == pytest.approx(7e-3, abs=0.5e-3)
    assert alignment.signal == "coil_current"


def test_a_delay_on_one_channel_is_read_on_that_channel_alone(nominal):
    """The pump pressure transducer lags 6 ms (a CAN gateway, a filter), the other channels
    none: the common offset (from the coil current) stays 0, the pump pressure alone shows
    a clear lag of 6 ms, every other channel none, and the notes say so."""
    from hydraulics_sim.diagnosis import pipeline

    columns = synthetic(nominal, scenarios.identification(12.0, seed=2), noise=0.001)
    p = columns["pump_pressure"]
    columns["pump_pressure"] = np.concatenate([np.full(6, p[0]), p[:-6]])
    notes: list[str] = []
    b = pipeline.prepare(columns, "<test>", EPBenchDiagnosis(nominal), None, 4.0, 1.0, 0.5, "stamps", notes)
    assert b.alignment.lag == 0
    found = pipeline.locate(b)["channel_lags"]
    lags = {c["signal"]: c for c in found}
    notes = pipeline.channel_lag_notes(found)
    said = [re.match(r"pump_pressure lags the sim by (\d+\.\d) ms", n) for n in notes]
    assert len(notes) == 1 and said[0] and float(said[0].group(1)) == pytest.approx(6.0, abs=0.5), notes
    assert lags["pump_pressure"]["clear"] and lags["pump_pressure"]["lag_ms"] == pytest.approx(6.0, abs=0.5)
    others = {s: round(c["lag_ms"], 2) for s, c in lags.items() if s != "pump_pressure" and (c["clear"] or
                                                                                           abs(c["lag_ms"]) >= 1.0)}
    assert not others, others


def test_a_fit_horizon_before_the_first_training_window_is_refused_with_the_reason():
    """A warm-up of 1.5 s leaves window 1 (1-2 s) the first training one: a horizon of 1 s
    leaves no training window, and the error says where the first one starts; one of 1.5 s
    keeps window 1 alone, the held-out blocks all of theirs."""
    t = np.arange(1, 24001) * DT
    with pytest.raises(DiagnosisError, match=r"fit horizon of 1 s leaves no training window \(the first starts at 1 s"):
        metrics.split(t, 4.0, 1.0, 1.5, fit_horizon_s=1.0)
    sp = metrics.split(t, 4.0, 1.0, 1.5, fit_horizon_s=1.5)
    assert sp.train.tolist() == [1] and sp.held_out.tolist() == metrics.split(t, 4.0, 1.0, 1.5).held_out.tolist()


def test_a_search_replays_up_to_the_fit_horizon_and_agrees_there_with_the_whole_replay(nominal):
    """With a fit horizon of 12 s on a 30 s recording, the training windows are those of
    the blocks at 0.5-4 and 8-12 s, and a search's replay (``partial``) stops just after the
    last of them. The replay is causal, so on every training window its residual sums are the
    whole replay's, bit for bit; the held-out windows after the horizon are NaN, and their gap
    is refused until the run is completed over the whole recording."""
    from hydraulics_sim.diagnosis import pipeline

    columns = synthetic(nominal, scenarios.identification(30.0, seed=2), noise=0.001)
    notes: list[str] = []
    b = pipeline.prepare(columns, "<test>", EPBenchDiagnosis(nominal), None, 4.0, 1.0, 0.5, "stamps", notes,
                         fit_horizon_s=12.0)
    sp = b.split
    assert sorted(sp.train.tolist()) == [0, 1, 2, 3, 8, 9, 10, 11], sp.train
    assert sp.held_out.tolist() == [4, 5, 6, 7, 12, 13, 14, 15, 20, 21, 22, 23, 28, 29], sp.held_out
    assert any("first 12 s" in n and "8 windows" in n for n in notes), notes
    p = np.repeat(b.base[None, :], 2, axis=0)
    for c in b.effects[:2]:
        c.apply(p[1], 2.0)
    whole, part = b.evaluator.window_sse(p), b.evaluator.window_sse(p, partial=True)
    assert b.evaluator.simulate(p[:1], partial=True).shape[1] < 0.45 * b.evaluator.simulate(p[:1]).shape[1]
    assert np.array_equal(part[:, sp.train], whole[:, sp.train])
    assert np.isnan(part[:, 12:]).all() and np.isfinite(whole).all()
    with pytest.raises(ValueError, match="partial"):
        b.scorer.gaps(part[1], sp.held_out)
    run = b.evaluator.run([("two effects", {}, p[1])], partial=True)[0]
    assert run.partial and b.scorer.train_loss(run.sse) == b.scorer.train_loss(whole[1])
    done = b.evaluator.complete(run)
    assert not done.partial and np.array_equal(done.sse, whole[1])
    assert b.scorer.total(b.scorer.gaps(done.sse, sp.held_out)) > 0.0


def test_a_rig_echo_of_voltage_and_enable_replays_the_safe_command_while_not_enabled(nominal):
    """The rig's RIG_SENSORS_5 echoes the valve voltage and the enable only. Where its
    enable was 0 it applied every command at its safe value (config/ep_bench/signals.yaml): the
    replay takes the echoed voltage and enable, and the safe values for the rest there;
    elsewhere the recorded commands."""
    inputs = scenarios.identification(10.0, seed=2)
    columns = synthetic(nominal, inputs)
    n = columns["time"].size
    idle = (np.arange(n) >= 3000) & (np.arange(n) < 3500)   # the rig out of its running state
    columns["applied_enable"] = np.where(idle, 0.0, 1.0)
    columns["applied_valve_voltage"] = np.where(idle, 0.0, columns["valve_voltage"] + 0.25)
    notes: list[str] = []
    prepared = recording.prepare(columns, EPBenchDiagnosis(nominal), notes=notes)
    u = {name: prepared.inputs[:, j] for j, name in enumerate(INPUTS)}
    safe = load_signal_table().safe_command()
    step_idle = idle[1:]   # inputs[k] drives step k + 1: sample k + 1's echo
    for name in ("drive_speed_setpoint", "load_valve_opening", "directional_valve"):
        assert np.all(u[name][step_idle] == safe[name]), name
        assert np.array_equal(u[name][~step_idle], np.asarray(columns[name][:-1])[~step_idle]), name
    assert np.all(u["enable"][step_idle] == 0.0) and np.all(u["valve_voltage"][step_idle] == 0.0)
    assert np.allclose(u["valve_voltage"][~step_idle], np.asarray(columns["valve_voltage"][1:])[~step_idle] + 0.25)
    assert any("safe values while it was not enabled" in note for note in notes), notes


def test_a_rig_recording_is_put_on_the_rigs_cycle_count_and_its_lost_cycles_are_bridged(nominal):
    """With the bridge's ``rig_cycle``: the host's stamps jump (a 60 ms stall of the bridge,
    the rig cycling on) and 0.5 % of the cycles are not in the bag (three holes). Row k of
    the prepared recording is cycle k at the period of consecutive stamps; the recorded
    samples land on their cycles unchanged, the commands are held across a hole. 2 % lost
    cycles, or a count that falls back, are refused."""
    inputs = scenarios.identification(10.0, seed=2)
    full = synthetic(nominal, inputs, noise=0.0)
    n = full["time"].size
    full["rig_cycle"] = np.arange(n, dtype=float) + 500.0          # (the bridge started earlier)
    stamps = full["time"] + np.where(np.arange(n) >= 4000, 0.060, 0.0)   # the host's receive times
    keep = np.ones(n, dtype=bool)
    for start, length in ((2000, 20), (6000, 25), (8500, 5)):      # 50 of 10,001 cycles
        keep[start:start + length] = False
    columns = {k: (np.asarray(v)[keep] if np.ndim(v) else v) for k, v in full.items()}
    columns["time"] = stamps[keep]
    notes: list[str] = []
    prepared = recording.prepare(columns, EPBenchDiagnosis(nominal), notes=notes)
    reference = recording.prepare(full, EPBenchDiagnosis(nominal))
    assert prepared.time.size == n and np.allclose(prepared.time, np.arange(n) * DT, atol=1e-9)
    rows = np.flatnonzero(keep)
    assert np.array_equal(prepared.measured[rows], reference.measured[rows])
    assert np.array_equal(prepared.inputs[rows[rows < n - 1]], reference.inputs[rows[rows < n - 1]])
    valve = INPUTS.index("valve_voltage")
    assert np.all(prepared.inputs[2000:2020, valve] == full["valve_voltage"][1999])   # held
    assert any("50 of its 10001 cycles are not in the recording (3 holes, the longest 25)" in m for m in notes), notes
    worse = dict(columns)
    worse_keep = np.ones(columns["time"].size, dtype=bool)
    worse_keep[3000:3200] = False                                   # 250 cycles lost in all: 2.5 %
    worse = {k: (np.asarray(v)[worse_keep] if np.ndim(v) else v) for k, v in columns.items()}
    with pytest.raises(DiagnosisError, match=r"250 of the rig's 10001 cycles are not in the recording \(2.5 %"):
        recording.prepare(worse, EPBenchDiagnosis(nominal))
    restarted = dict(columns, rig_cycle=np.where(np.arange(columns["time"].size) < 5000, columns["rig_cycle"], 0.0))
    with pytest.raises(DiagnosisError, match="does not rise"):
        recording.prepare(restarted, EPBenchDiagnosis(nominal))


def test_replay_starts_from_the_rig_state_not_from_one_noisy_sample(nominal):
    """A bench at rest (0 bar gauge) with 0.5 bar of transducer noise: this draw's first
    pressure sample reads -1 bar (the transducer's end). Started there, the replay sat on
    the cavitation floor, and with entrained air it built pressure 0.3 s late."""
    columns = synthetic(nominal, scenarios.identification(10.0, seed=2), noise=0.0012, seed=53)
    assert columns["pump_pressure"][0] <= -0.9e5  # the draw this test is about
    prepared = recording.prepare(columns, EPBenchDiagnosis(nominal))
    p0 = prepared.y0[[name for name, _unit in ep_bench.STATES].index("pump_pressure")]
    assert abs(p0) < 0.6e5  # the median of 10 samples: 3 of its standard deviations (~0.2 bar)


def test_residual_is_localised_to_its_regime_and_band(nominal):
    """A 225 Hz residual on the pump pressure only above 200 bar: WHERE must name the
    >= 200 bar regime, the pump pressure, and the 200-500 Hz band with its peak."""
    inputs = scenarios.identification(16.0, seed=5)
    sim = nominal.simulate(inputs)
    names = sensor_model({}, DT).names
    cols = sensor_model({}, DT).columns
    clean = sim.outputs[:, cols]
    rig = clean.copy()
    p = rig[:, names.index("pump_pressure")]
    t = np.arange(p.size) * DT
    rig[:, names.index("pump_pressure")] += np.where(p > 2.05e7, 4e5 * np.sin(2 * np.pi * 225 * t), 0.0)
    rig += np.random.default_rng(1).standard_normal(rig.shape) * 1e-4 * np.abs(rig).max(axis=0)
    noise = metrics.noise_std(rig - clean, DT)
    scale = metrics.signal_range(rig, noise)
    result = where.locate(names, rig, clean, inputs, scale, noise, DT, t > 0.5,
                          EPBenchDiagnosis(nominal).regimes, INPUTS, UNITS)
    assert result["per_signal"][0]["signal"] == "pump_pressure"
    pressure_rows = [r for r in result["regimes"] if r["variable"] == "pump pressure"]
    assert max(pressure_rows, key=lambda r: r["density"])["regime"] == ">= 200 bar"
    top_band = result["bands"][0]
    assert (top_band["signal"], top_band["band_hz"]) == ("pump_pressure", [200.0, 500.0])
    assert top_band["peak_hz"] == pytest.approx(225, abs=2)
    assert top_band["share"] > 0.9


def test_a_residual_within_the_noise_is_placed_in_no_regime(nominal):
    """The sim as the rig, plus white noise at the estimated level: no regime has a gap
    denser than the (absent) whole, so WHERE names none (a mean excess about 0 once
    made one regime 3.5e290x denser than the rest in the headline)."""
    inputs = scenarios.identification(12.0, seed=5)
    sim = nominal.simulate(inputs)
    names = sensor_model({}, DT).names
    clean = sim.outputs[:, sensor_model({}, DT).columns]
    rig = clean + np.random.default_rng(2).standard_normal(clean.shape) * 1e-3 * np.abs(clean).max(axis=0)
    noise = metrics.noise_std(rig - clean, DT) * 1.05   # (the estimate a little above the truth: excess < 0)
    t = np.arange(rig.shape[0]) * DT
    result = where.locate(names, rig, clean, inputs, metrics.signal_range(rig, noise), noise, DT, t > 0.5,
                          EPBenchDiagnosis(nominal).regimes, INPUTS, UNITS)
    assert result["regimes"] == [], result["regimes"][:2]
    assert all(r["gap_pct"] == 0.0 for r in result["per_signal"]), result["per_signal"]
    # nor in time windows: a share of a mean excess below 0 would be any number
    assert result["windows"] == [], result["windows"][:2]


def test_cylinder_friction_residual_is_in_the_cylinder_after_it_first_moves(nominal):
    """Rod friction acts only once the rod moves (then it also holds the rod, and the
    trapped chamber pressures, where the frictionless rod would go on): the gap is in
    the cylinder signals and no top window precedes the first opening of the valve."""
    inputs = scenarios.identification(16.0, seed=5)
    rig = nominal.with_effects(["cylinder_friction"]).simulate(inputs)
    sim = nominal.simulate(inputs)
    sensors = sensor_model({}, DT)
    a, b = rig.outputs[:, sensors.columns], sim.outputs[:, sensors.columns]
    noise = np.full(a.shape[1], 1e-12)
    t = np.arange(a.shape[0]) * DT
    result = where.locate(sensors.names, a, b, inputs, metrics.signal_range(a, noise), noise, DT, t > 0.5,
                          EPBenchDiagnosis(nominal).regimes, INPUTS, UNITS)
    assert result["per_signal"][0]["signal"].startswith("cylinder_pressure")
    first_motion = int(np.argmax(np.abs(inputs[:, INPUTS.index("directional_valve")]) > 0.05))
    assert first_motion >= 500
    assert all(w["start_index"] >= first_motion for w in result["windows"])
    before = slice(0, first_motion)
    assert np.abs(a[before] - b[before]).max() == 0.0


@pytest.mark.slow
def test_known_effect_named_fitted_and_gap_shrinks(nominal):
    """Feedback-spring offset at 1.4x the configured 3 N hidden in a noisy recording."""
    inputs = scenarios.identification(12.0, seed=11)
    rig = nominal.with_effects(["feedback_offset"], feedback_offset_force=4.2)
    result = diagnose(synthetic(rig, inputs, noise=0.0015), "ep_bench/bench.yaml", effects=[], progress=False)
    assert result.outcome["verdict"] == "effect"
    assert result.outcome["named"] == ["feedback_offset"]
    assert result.how_far["parameters"]["feedback_offset"]["feedback_offset_force"] == pytest.approx(4.2, rel=0.1)
    assert result.how_far["shrink_pct"] >= 80
    low, high = result.ranking[0]["parameter_range_5_95"]["feedback_offset_force"]
    assert low <= 4.2 * 1.1 and high >= 4.2 * 0.9
    assert result.ranking[0]["p_top"] > 0.9


def test_gap_is_read_above_a_perfect_model_floor():
    """Rig = sim + white noise (+ a known offset on the held-out blocks of the first
    signal): the gap is 0 for noise alone and the offset / range with it; an offset no
    larger than what replays from slightly different initial states show (a trapped
    volume's frozen pressure) is no gap; five times that in one window counts no more
    than the window cap allows, in half of the windows in full."""
    rng = np.random.default_rng(4)
    t = np.arange(24000) * DT
    sigma = 0.01
    sim = np.column_stack([np.sin(2 * np.pi * 0.5 * t), np.sin(2 * np.pi * 1.6 * t)])  # slope ~ sigma per sample
    sp = metrics.split(t, 4.0, 1.0, 0.5)
    held = np.isin(sp.window, sp.held_out)
    noise = sigma * rng.standard_normal(sim.shape)
    limits = np.array([[-10.0, 10.0], [-10.0, 10.0]])
    scale = np.array([2.0, 2.0])

    def gap(offset, replays):
        rig = sim + noise
        rig[:, 0] += np.where(held, offset, 0.0)
        scorer = metrics.Scorer(rig=rig, scale=scale, noise=metrics.noise_std(rig - sim, DT), split=sp,
                                sim_slice=slice(0, t.size))
        scorer.set_floor(replays, limits, sim, np.random.default_rng(0))
        return scorer.gaps(scorer.window_sse(sim), sp.held_out)

    exact = np.repeat(sim[None], metrics.FLOOR_DRAWS, axis=0)
    assert np.all(gap(0.0, exact) < 0.1 * sigma / 2.0)
    g = gap(0.04, exact)
    assert g[0] == pytest.approx(0.04 / 2.0, rel=0.1)
    assert g[1] < 0.1 * sigma / 2.0
    # replays that disagree among themselves in one held-out window by ~0.05 (rms)
    w = sp.held_out[3]
    spread = exact.copy()
    spread[:, sp.window == w, 0] += np.random.default_rng(1).normal(0.0, 0.05, metrics.FLOOR_DRAWS)[:, None]
    only_there = np.where(sp.window == w, 1.0, 0.0)

    def gap_in_window(offset):
        rig = sim + noise
        rig[:, 0] += offset * only_there
        scorer = metrics.Scorer(rig=rig, scale=scale, noise=metrics.noise_std(rig - sim, DT), split=sp,
                                sim_slice=slice(0, t.size))
        scorer.set_floor(spread, limits, sim, np.random.default_rng(0))
        return scorer.gaps(scorer.window_sse(sim), sp.held_out)[0]

    assert gap_in_window(0.05) == 0.0
    # five times that in that one window counts at most WINDOW_CAP x the median window (an
    # event the sim places 30 ms off in one window must not outweigh the other 23) ...
    assert gap_in_window(0.25) <= np.sqrt(metrics.WINDOW_CAP / sp.held_out.size) * sigma / 2.0
    # ... while the same offset in half of the windows is read at its size
    half = np.isin(sp.window, sp.held_out[::2])
    rig = sim + noise
    rig[:, 0] += 0.25 * half
    scorer = metrics.Scorer(rig=rig, scale=scale, noise=metrics.noise_std(rig - sim, DT), split=sp,
                            sim_slice=slice(0, t.size))
    scorer.set_floor(exact, limits, sim, np.random.default_rng(0))
    assert scorer.gaps(scorer.window_sse(sim), sp.held_out)[0] == pytest.approx(0.25 / 2.0 * np.sqrt(0.5), rel=0.1)


@pytest.mark.parametrize("scenario_seed, noise_seed", [(12, 3), (12, 6), (12, 7)])
def test_no_effect_gives_no_false_positive(nominal, scenario_seed, noise_seed):
    """Noise seeds 6 and 7 gave false 'unexplained' gaps (0.218 and 0.311 %) when the gap
    was MSE - sigma^2: a chamber trapped on the rod's stop froze the replay's small
    initial-state error for a second (see metrics.Scorer.set_floor)."""
    inputs = scenarios.identification(12.0, seed=scenario_seed)
    result = diagnose(synthetic(nominal, inputs, noise=0.002, seed=noise_seed), "ep_bench/bench.yaml", effects=[],
                      progress=False)
    assert result.outcome["verdict"] == "no_gap"
    assert result.outcome["named"] == []
    assert result.how_far["before_pct"] < 0.2


def test_clear_errors_for_bad_recordings(nominal, tmp_path):
    inputs = scenarios.identification(12.0, seed=1)
    good = synthetic(nominal, inputs)
    lacking = {k: v for k, v in good.items() if k != "swash_angle"}
    with pytest.raises(DiagnosisError, match="lacks the sensor signals.*swash_angle"):
        diagnose(lacking, effects=[], progress=False)
    no_command = {k: v for k, v in good.items() if k != "load_valve_opening"}
    with pytest.raises(DiagnosisError, match="command signals.*load_valve_opening"):
        diagnose(no_command, effects=[], progress=False)
    short = {k: v[:5000] for k, v in good.items()}
    with pytest.raises(DiagnosisError, match="too short to tell candidates apart"):
        diagnose(short, effects=[], progress=False)
    in_bar = dict(good, pump_pressure=good["pump_pressure"] / 1e5)
    with pytest.raises(DiagnosisError, match="bar instead of Pa"):
        diagnose(in_bar, effects=[], progress=False)
    nan_cmd = dict(good, valve_voltage=np.where(np.arange(good["time"].size) == 500, np.nan, good["valve_voltage"]))
    with pytest.raises(DiagnosisError, match="NaN commands"):
        diagnose(nan_cmd, effects=[], progress=False)
    # the command line: one clear line, exit 2, no traceback
    bad = tmp_path / "bad.csv"
    bad.write_text("time [s],pump_pressure [bar]\n0.0,1.0\n")
    run = subprocess.run([sys.executable, "-m", "hydraulics_sim.diagnosis.cli", str(bad)], capture_output=True, text=True)
    assert run.returncode == 2
    assert "expected 'Pa'" in run.stderr and "Traceback" not in run.stderr


@pytest.mark.slow
def test_blinded_slice_end_to_end(tmp_path):
    """Three cases recorded from the virtual rig over the DBC: no effect, one effect,
    two effects. The diagnosis sees only the CSV files (through the command line);
    the scorer compares with the key."""
    from hydraulics_app.rig_recordings import generate
    from hydraulics_app.benchmarks.diagnosis import score

    cases = [{"case": "a", "effects": {}, "noise_relative_std": 0.0015, "scenario_seed": 21, "noise_seed": 1},
             {"case": "b", "effects": {"volumetric_loss": 1.6}, "noise_relative_std": 0.001,
              "scenario_seed": 22, "noise_seed": 2},
             {"case": "c", "effects": {"feedback_offset": 0.8, "cylinder_leakage": 1.3},
              "noise_relative_std": 0.0012, "scenario_seed": 23, "noise_seed": 3}]
    key = tmp_path / "key" / "answer_key.json"
    key.parent.mkdir()
    generate(tmp_path / "run", duration_s=16.0, key_path=key, cases=cases, progress=False)
    out = tmp_path / "diagnoses"
    out.mkdir()
    for case in cases:
        report = tmp_path / f"report_{case['case']}"
        run = subprocess.run([sys.executable, "-m", "hydraulics_sim.diagnosis.cli",
                              str(tmp_path / "run" / "recordings" / f"{case['case']}.csv"), "--effects", "",
                              "--out", str(report), "--no-progress"], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        assert "WHERE:" in run.stdout and "WHICH:" in run.stdout and "HOW FAR" in run.stdout
        html = (report / "report.html").read_text()
        assert html.count("<img src=\"data:image/png;base64,") >= 5 and "reduction 5-95 %" in html
        assert "lines at a shaft order (judged by their spectrum)" in html   # the ripple's, absent here
        (out / f"{case['case']}.json").write_text((report / "summary.json").read_text())
    figures = score(out, key)
    by_case = {r["case"]: r for r in figures["cases"]}
    assert by_case["a"]["named"] == []
    assert by_case["b"]["named"] == ["volumetric_loss"] and by_case["b"]["shrink_pct"] >= 80
    assert sorted(by_case["c"]["named"]) == ["cylinder_leakage", "feedback_offset"]
    summary = json.loads((out / "b.json").read_text())
    fitted = summary["how_far"]["parameters"]["volumetric_loss"]["leak_p"]
    assert fitted == pytest.approx(1.6 * 1.5e-12, rel=0.15)


def test_diagnosis_reads_a_bag_without_ros(nominal, tmp_path):
    """CSV -> bag (rosbags only) -> diagnosis in a process where rclpy cannot be imported:
    the laptop case. The bag gives the same columns as the CSV."""
    from hydraulics_hil.csvio import bag_to_table, table_to_bag

    inputs = scenarios.identification(10.0, seed=4)
    columns = synthetic(nominal.with_effects(["volumetric_loss"]), inputs)
    table_to_bag(columns, tmp_path / "rig")
    back = bag_to_table(tmp_path / "rig")
    assert set(back) == set(columns)
    for name in columns:
        assert np.allclose(back[name], columns[name], rtol=0, atol=1e-9), name
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "from hydraulics_sim.diagnosis.cli import main\n"
            f"sys.exit(main([{str(tmp_path / 'rig')!r}, '--effects', '', '--candidates', 'volumetric_loss,feedback_offset',"
            f" '--out', {str(tmp_path / 'report')!r}, '--no-progress']))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "WHICH: volumetric_loss" in run.stdout


# glibc picks its FMA or its SSE2 variant of sin, exp, pow, ... by the CPU it runs on; the
# two differ in the last bit now and then, and that ulp goes through the virtual rig's
# recording and every replay of the diagnosis. A blinded case diagnosed under both is a
# case diagnosed on two hosts: its verdict must not change.
LIBM = {"host": {}, "sse2": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA"}}
BLINDED = """
import json, sys
from pathlib import Path
from hydraulics_app.rig_recordings import generate
from hydraulics_sim.diagnosis import diagnose
case, out = json.loads(sys.argv[1]), Path(sys.argv[2])
generate(out, duration_s=24.0, key_path=out / "key.json", cases=[case], progress=False)
result = diagnose(str(out / "recordings" / (case["case"] + ".csv")), "ep_bench/bench.yaml", effects=[], progress=False)
(out / "summary.json").write_text(json.dumps(result.summary(), default=float))
"""


def diagnose_blinded(case: dict, tmp_path, libm: str) -> dict:
    """The summary of the diagnosis of a virtual-rig recording of ``case`` (rig_recordings),
    run in a process with the ``libm`` variant of :data:`LIBM`."""
    out = tmp_path / case["case"]
    out.mkdir()
    run = subprocess.run([sys.executable, "-c", BLINDED, json.dumps(case), str(out)], capture_output=True,
                         text=True, env={**os.environ, **LIBM[libm]}, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def alone(summary: dict) -> dict[str, float]:
    return {r["candidate"]: r["held_out_reduction_pct"] for r in summary["ranking"]}


@pytest.mark.slow
@pytest.mark.parametrize("libm", sorted(LIBM))
def test_two_effects_each_short_alone_are_named_together(tmp_path, libm):
    """Blinded case_19 (virtual rig over the DBC): cylinder friction at 0.50x and drive speed
    ripple at 0.72x of their configured magnitudes. Either alone removes a quarter to a third
    of the held-out gap; the pair removes most of it, and the forward selection from the best
    candidate names both."""
    case = {"case": "c19", "effects": {"cylinder_friction": 0.504053645442022, "drive_speed_ripple": 0.719461516559999},
            "noise_relative_std": 0.0011317832213434329, "scenario_seed": 1309607927, "noise_seed": 227464123}
    summary = diagnose_blinded(case, tmp_path, libm)
    outcome = summary["outcome"]
    assert outcome["verdict"] == "effects", outcome["text"]
    assert sorted(outcome["named"]) == ["cylinder_friction", "drive_speed_ripple"]
    assert summary["how_far"]["shrink_pct"] >= 60.0
    # the case this test is about: each alone leaves most of what the pair removes
    each = alone(summary)
    assert max(each["cylinder_friction"], each["drive_speed_ripple"]) < 0.5 * summary["how_far"]["shrink_pct"], each


@pytest.mark.slow
@pytest.mark.parametrize("libm", sorted(LIBM))
def test_the_second_effect_is_sought_where_the_first_leaves_the_gap(tmp_path, libm):
    """Blinded case_11 (virtual rig over the DBC): entrained air at 1.59x and torque loss at
    0.74x of their configured magnitudes. Entrained air explains every signal but the drive
    torque; torque loss, which only the torque shows, removes under 1 % of the total gap
    alone and ranks behind PAIR_CANDIDATES others by it. The pair candidates are chosen by
    what they explain of the gap the first effect leaves, so the pair is tried and named,
    and the torque loss fitted to its hidden size."""
    from hydraulics_sim.diagnosis import pipeline as diagnosis_run

    hidden = {"entrained_air": 1.5923289812694095, "torque_loss": 0.7390560331590118}
    case = {"case": "c11", "effects": hidden, "noise_relative_std": 0.0008228272507444604,
            "scenario_seed": 1487220833, "noise_seed": 1372953684}
    summary = diagnose_blinded(case, tmp_path, libm)
    order = [r["candidate"] for r in summary["ranking"] if r["candidate"] != "recalibrate_nominal"]
    # the case this test was written for: by the total alone, torque loss ranked behind
    # PAIR_CANDIDATES others (7th); since the window cap of the gap it ranks 3rd, so the
    # choice by the remainder is checked by
    # test_the_pair_candidates_are_those_that_explain_what_the_first_leaves; this case
    # checks the outcome
    assert order[0] == "entrained_air", order
    outcome = summary["outcome"]
    assert outcome["verdict"] == "effects", outcome["text"]
    assert sorted(outcome["named"]) == ["entrained_air", "torque_loss"]
    assert summary["how_far"]["shrink_pct"] >= 95.0
    fitted = summary["how_far"]["parameters"]
    configured = load_yaml("ep_bench/bench.yaml")["effects"]
    assert fitted["entrained_air"]["air_fraction"] == pytest.approx(
        hidden["entrained_air"] * configured["entrained_air"]["air_fraction"], rel=0.1)
    assert fitted["torque_loss"]["torque_loss_0"] == pytest.approx(
        hidden["torque_loss"] * configured["torque_loss"]["torque_loss_0"], rel=0.25)


@pytest.mark.slow
@pytest.mark.parametrize("libm", sorted(LIBM))
def test_a_single_effect_is_named_alone(tmp_path, libm):
    """Blinded case_07 of seed 2 (virtual rig over the DBC): valve dead band alone, at 0.85x.
    Under one libm its fit alone removes ~99.5 % of the gap, under the other ~94 %, and the
    rest is taken up as well by a feedback offset of 0.002x as by a flow force of 0.05x: the
    first fit's slack, not a second effect. The dead band is named alone, at its size."""
    case = {"case": "s2c07", "effects": {"valve_deadband": 0.8527473484196958},
            "noise_relative_std": 0.0019605181545578345, "scenario_seed": 1793542275, "noise_seed": 1686989950}
    summary = diagnose_blinded(case, tmp_path, libm)
    assert summary["outcome"]["named"] == ["valve_deadband"], summary["outcome"]["text"]
    assert summary["how_far"]["shrink_pct"] >= 80.0
    fitted = summary["how_far"]["parameters"]["valve_deadband"]["valve_overlap"]
    assert fitted == pytest.approx(0.8527473484196958 * load_yaml("ep_bench/bench.yaml")["effects"]["valve_deadband"]["valve_overlap"],
                                   rel=0.1)


def test_a_second_effect_is_named_only_above_the_first_fits_slack():
    """The rule that names a second effect, on pair rows (sorted best first): a best pair whose
    second effect is negligible in size means the first fit left slack, and then no pair is
    named, not the next best one; a pair of sizeable effects is named when it removes most
    of what the first leaves and enough of the whole gap."""
    from hydraulics_sim.diagnosis.pipeline import MIN_REDUCTION, SECOND_GAIN, SECOND_MIN_SCALE, second_effect

    def row(second, scale, gap_pct, before_pct=10.0):
        return {"effects": ["valve_deadband", second], "scales": {"valve_deadband": 0.88, second: scale},
                "held_out_gap_pct": gap_pct, "held_out_reduction_pct": 100 * (1 - gap_pct / before_pct)}

    after_first = 0.63   # [% of range] of a 10 % gap
    slack = [row("feedback_offset", 0.1 * SECOND_MIN_SCALE, 0.066), row("flow_forces", 5 * SECOND_MIN_SCALE, 0.094)]
    assert second_effect(slack, after_first) is None
    real = [row("flow_forces", 0.7, 0.05), row("feedback_offset", 0.01, 0.06)]
    assert second_effect(real, after_first) is real[0]
    assert second_effect([row("flow_forces", -0.7, 0.05)], after_first)["effects"][1] == "flow_forces"
    # it must take most of what the first leaves ...
    short = (1 - SECOND_GAIN) * after_first * 1.01
    assert second_effect([row("flow_forces", 0.7, short)], after_first) is None
    # ... and the pair enough of the whole gap
    weak = [row("flow_forces", 0.7, 0.5, before_pct=0.5 / (1 - 0.99 * MIN_REDUCTION))]
    assert second_effect(weak, 5.0) is None
    assert second_effect([], after_first) is None


def test_the_pair_candidates_are_those_that_explain_what_the_first_leaves():
    """_pair_candidates: beside a first effect that explains signals 0 and 1, the effect
    that explains signal 2 (which the first leaves whole) is tried, though five others
    that shave signals 0 and 1 remove more of the total alone."""
    from types import SimpleNamespace

    from hydraulics_sim.diagnosis import pipeline

    t = np.arange(24000) * DT
    sp = metrics.split(t, 4.0, 0.5, 0.5)
    scorer = metrics.Scorer(rig=np.zeros((t.size, 3)), scale=np.ones(3), noise=np.full(3, 1e-3), split=sp,
                            sim_slice=slice(0, t.size))
    per_sample = scorer.counts[:, None]

    def fit(gaps):   # a fit whose gap on every window is ``gaps`` (fractions of range per signal)
        mse = (np.asarray(gaps) ** 2 + 1e-6)[None, :]
        return SimpleNamespace(best=SimpleNamespace(sse=mse * per_sample))

    nominal = fit([0.05, 0.05, 0.02]).best.sse
    fits = {"first": fit([0.001, 0.001, 0.02]), "signal_2": fit([0.05, 0.05, 0.001])}
    shavers = [f"shaver_{k}" for k in range(5)]
    fits.update({name: fit([0.03, 0.03, 0.02]) for name in shavers})
    others = [SimpleNamespace(name=n) for n in shavers + ["signal_2"]]
    # by the total alone signal_2 ranks last
    total = {n: float(scorer.total(scorer.gaps(fits[n].best.sse, sp.train))) for n in fits}
    assert all(total[n] < total["signal_2"] for n in shavers)
    chosen = [c.name for c in pipeline._pair_candidates(scorer, nominal, fits, "first", others)]
    assert "signal_2" in chosen and len(chosen) == pipeline.PAIR_CANDIDATES


@pytest.mark.slow
def test_a_delay_on_one_channel_is_named_as_that_channels_delay(nominal):
    """The rig is the nominal sim but its pump pressure transducer lags 6 ms: the
    diagnosis names sensor_delay on that channel, at 6 ms, and adding it removes most of
    the held-out gap; no model effect is named for it."""
    columns = synthetic(nominal, scenarios.identification(12.0, seed=2), noise=0.001)
    p = columns["pump_pressure"]
    columns["pump_pressure"] = np.concatenate([np.full(6, p[0]), p[:-6]])
    result = diagnose(columns, "ep_bench/bench.yaml", effects=[], progress=False)
    outcome = result.outcome
    assert outcome["named"] == ["sensor_delay:pump_pressure"], outcome["text"]
    delay = result.how_far["parameters"]["sensor_delay:pump_pressure"]["delay_s"]
    assert delay == pytest.approx(6e-3, abs=0.5e-3)
    assert result.how_far["shrink_pct"] >= 80.0


@pytest.mark.slow
def test_a_pump_only_rig_is_diagnosed_with_the_commands_and_sensors_it_has(nominal):
    """A pump-only rig (no directional valve, no enable line, no cylinder sensors): the
    recording holds neither command nor the cylinder's three sensors. The diagnosis
    replays it with the valve centred and the amplifier on, says so, compares the six
    sensors there are, and finds no gap (the rig is the nominal sim). Where a cylinder
    did move but the directional valve's command is not recorded, the assumption shows
    as a gap on the cylinder's sensors, not hidden.

    (Scenario 2 instead of 12 gives a false "unexplained" here, 0.33 % in the control
    pressure: at 4.645 s the pump sits at its 328 bar relief and the control pressure
    chatters there in the rig's run but not in the replays from the estimated initial
    state; a 1e-9 rad change of the initial swash angle moves it by 133 bar. Issue 25.)"""
    inputs = scenarios.identification(12.0, seed=12)
    inputs[:, INPUTS.index("directional_valve")] = 0.0
    inputs[:, INPUTS.index("enable")] = 1.0
    cylinder = ("cylinder_position", "cylinder_pressure_a", "cylinder_pressure_b")
    columns = {k: v for k, v in synthetic(nominal, inputs, noise=0.002).items()
               if k not in ("directional_valve", "enable", *cylinder)}
    result = diagnose(columns, "ep_bench/bench.yaml", effects=[], progress=False)
    assert result.outcome["verdict"] == "no_gap", result.outcome["text"]
    assert set(result.unused_signals) == set(cylinder)
    assert not set(cylinder) & set(result.signals)
    notes = " ".join(result.notes)
    assert "no directional_valve command: held centred" in notes and "no enable command" in notes
    assert all(name in notes for name in cylinder)
    # the two commands a replay cannot do without are still refused, each by name
    for name in ("valve_voltage", "drive_speed_setpoint"):
        with pytest.raises(DiagnosisError, match=f"command signals.*{name}"):
            diagnose({k: v for k, v in columns.items() if k != name}, effects=[], progress=False)
    from hydraulics_sim.diagnosis import pipeline

    moved = synthetic(nominal, scenarios.identification(12.0, seed=12), noise=0.002)
    del moved["directional_valve"]
    notes: list[str] = []
    b = pipeline.prepare(moved, "<test>", EPBenchDiagnosis(nominal), None, 4.0, 1.0, 0.5, "stamps", notes)
    pipeline.noise_floor(b, 0)
    gap = dict(zip(b.prepared.signals, pipeline.nominal_gap(b, notes).held_out))
    assert gap["cylinder_position"] > 0.2, gap   # 44 % of its range: the strokes are missed


@pytest.mark.slow
def test_an_effect_the_sim_has_on_is_refit_when_the_rig_shows_another_size(nominal):
    """The sim has the pump's volumetric loss on at the bench file's size; the rig's pump
    leaks three times as much (a worn pump): the leakage is not out of reach because it
    is "already on". The diagnosis refits it, names it at about 3 x the bench file's
    size, and the held-out gap shrinks; the sim's own size (a rig that matches) leaves
    no gap to explain."""
    inputs = scenarios.identification(12.0, seed=12)
    config = nominal.effect_settings["volumetric_loss"]
    worn = nominal.with_effects(["volumetric_loss"], leak_p=3.0 * config["leak_p"], leak_pw=3.0 * config["leak_pw"])
    result = diagnose(synthetic(worn, inputs, noise=0.002), "ep_bench/bench.yaml", effects=["volumetric_loss"],
                      progress=False)
    outcome = result.outcome
    assert outcome["named"] == ["volumetric_loss"], outcome["text"]
    top = result.ranking[0]
    assert top["refit"] and top["scale"] == pytest.approx(3.0, rel=0.2)
    assert "on in the sim" in outcome["text"]
    assert result.how_far["shrink_pct"] >= 80.0
    assert any("volumetric_loss: on in the sim configuration" in n for n in result.notes)
    same = nominal.with_effects(["volumetric_loss"])
    result = diagnose(synthetic(same, inputs, noise=0.002), "ep_bench/bench.yaml", effects=["volumetric_loss"],
                      progress=False)
    assert result.outcome["verdict"] == "no_gap", result.outcome["text"]


def rig_with(bench: Bench, **physics: float) -> Bench:
    """``bench`` with other nominal values (a rig that is not its datasheet)."""
    return Bench(dict(bench.physics, **physics), bench.effect_settings, bench.enabled, bench.model, dict(bench.shape))


@pytest.mark.slow
def test_nominal_values_off_within_tolerance_are_recalibrated_within_the_bands(nominal):
    """The rig's drive imposes its speed almost at once (5 ms, where the bench file says
    50 ms) and its oil is softer (1.45 GPa against 1.6, inside the file's +-15 %): no
    effect. The recalibration finds both within their tolerance bands and explains the
    gap; no effect is named for it."""
    inputs = scenarios.identification(12.0, seed=12)
    rig = rig_with(nominal, drive_time_constant=0.005, bulk_modulus=1.45e9)
    result = diagnose(synthetic(rig, inputs, noise=0.002), "ep_bench/bench.yaml", effects=[], progress=False)
    assert result.outcome["verdict"] == "recalibrate", result.outcome["text"]
    fitted = result.how_far["parameters"]["recalibrate_nominal"]
    assert fitted["drive_time_constant"] == pytest.approx(0.005, rel=0.4)   # from 50 ms
    assert fitted["bulk_modulus"] == pytest.approx(1.45e9, rel=0.04)         # from 1.6 GPa
    assert result.how_far["shrink_pct"] >= 80.0


@pytest.mark.slow
def test_a_nominal_value_outside_its_tolerance_is_reported_at_the_bound(nominal):
    """A rig whose bulk modulus is 1.1 GPa, below the bench file's 1.36-1.84 GPa band:
    the recalibration may not follow it past the band. It ends on the low end and the
    notes say the bench file's bulk modulus looks wrong."""
    inputs = scenarios.identification(12.0, seed=12)
    result = diagnose(synthetic(rig_with(nominal, bulk_modulus=1.1e9), inputs, noise=0.002), "ep_bench/bench.yaml",
                      effects=[], progress=False)
    row = next(r for r in result.ranking if r["candidate"] == "recalibrate_nominal")
    assert row["parameters"]["bulk_modulus"] == pytest.approx(1.36e9, rel=0.01)
    assert row["at_bound"].get("bulk_modulus") == "low"
    assert any("bulk_modulus ends on the low end" in n and "looks wrong" in n for n in result.notes)


def test_tolerances_come_from_the_bench_file_and_bad_ones_are_refused(nominal):
    from hydraulics_sim.diagnosis import candidates as cand

    raw = load_yaml("ep_bench/bench.yaml")
    bands = cand.tolerances(raw, EPBenchDiagnosis(nominal))
    for name, (lo, hi) in bands.items():
        assert lo <= nominal.physics[name] <= hi, name
    assert bands["bulk_modulus"] == (1.36e9, 1.84e9)
    assert cand.tolerances({}, EPBenchDiagnosis(nominal))["bulk_modulus"] == pytest.approx((1.36e9, 1.84e9))   # the defaults
    for bad, says in (({"nope": [1, 2]}, "not a parameter"), ({"bulk_modulus": [2e9, 3e9]}, "contain the nominal"),
                      ({"bulk_modulus": "soft"}, "must be \\[low, high\\]"), ({"bulk_modulus": [0, 2e9]}, "positive")):
        with pytest.raises(DiagnosisError, match=says):
            cand.tolerances({"tolerances": bad}, EPBenchDiagnosis(nominal))


@pytest.mark.slow
def test_an_effect_on_a_rig_whose_nominal_values_are_off_is_named_with_them(nominal):
    """The rig has spool friction, and its nominal values are not the bench file's: the
    drive imposes its speed (5 ms, not 50 ms) and the oil is softer (1.45 GPa, not 1.6),
    both inside the file's tolerances. Alone, spool friction removes 66 % of the held-out
    gap and the recalibration 6 %; fitted together (stage joint) they remove nearly all of
    it: spool friction is named at its size, with the nominal values found."""
    inputs = scenarios.identification(12.0, seed=12)
    rig = rig_with(nominal, drive_time_constant=0.005, bulk_modulus=1.45e9).with_effects(["spool_friction"])
    result = diagnose(synthetic(rig, inputs, noise=0.002), "ep_bench/bench.yaml", effects=[], progress=False)
    outcome = result.outcome
    assert outcome["verdict"] == "effect" and outcome["named"] == ["spool_friction"], outcome["text"]
    fitted = result.how_far["parameters"]
    assert fitted["spool_friction"]["spool_coulomb_friction"] == pytest.approx(4.0, rel=0.1)
    assert fitted["recalibrate_nominal"]["drive_time_constant"] == pytest.approx(0.005, rel=0.4)
    assert fitted["recalibrate_nominal"]["bulk_modulus"] == pytest.approx(1.45e9, rel=0.04)
    assert result.how_far["shrink_pct"] >= 90.0


def test_only_a_channel_that_lags_inside_the_search_gets_a_delay_candidate():
    """A sensor delay makes a channel lag; it cannot make one lead. A rig whose drive is
    ten times faster than the bench file's (5 ms against 50 ms) made the drive speed
    "lag" -20.0 ms, the end of the +-20 ms search: no delay candidate for that, and the
    note says it leads and what that points to."""
    from hydraulics_sim.diagnosis import pipeline

    lags = [{"signal": "pump_pressure", "lag_ms": 6.0, "residual_ratio": 0.1, "clear": True},
            {"signal": "drive_speed", "lag_ms": -20.0, "residual_ratio": 0.3, "clear": True},
            {"signal": "swash_angle", "lag_ms": 20.0, "residual_ratio": 0.3, "clear": True},
            {"signal": "coil_current", "lag_ms": 3.0, "residual_ratio": 0.9, "clear": False}]
    assert pipeline.delay_channels(lags) == ["pump_pressure"]
    notes = pipeline.channel_lag_notes(lags)
    assert len(notes) == 3
    assert notes[0].startswith("pump_pressure lags the sim by 6.0 ms")
    assert notes[1].startswith("drive_speed leads the sim by 20.0 ms") and "no sensor delay" in notes[1]
    assert "end of the search" in notes[1] and "end of the search" in notes[2]


def test_fractional_advance_keeps_white_noise_power_and_moves_a_sine():
    """The latency shift is an all-pass: white noise keeps its variance (linear
    interpolation at half a sample halves it), a sine moves by exactly the shift."""
    rng = np.random.default_rng(5)
    n = 20000
    noise = rng.standard_normal((n, 1))
    assert np.var(metrics.fractional_advance(noise, 0.5)[600:-600]) == pytest.approx(1.0, rel=0.03)
    k = np.arange(n, dtype=float)
    f = 7.3 / 1000.0                     # cycles per sample (7.3 Hz at 1 kHz)
    moved = metrics.fractional_advance(np.sin(2 * np.pi * f * k)[:, None], 0.37)[:, 0]
    assert np.max(np.abs(moved - np.sin(2 * np.pi * f * (k + 0.37)))[600:-600]) < 1e-3


def test_each_channels_latency_is_removed_and_a_no_effect_rig_reads_no_gap(nominal):
    """A rig whose transducers lag 0.7-1.2 ms each (anti-alias filters), effect-free: each
    latency is read to 0.15 ms and removed, the notes name them, and the held-out gap is
    at the floor (0.000 %; left in, these latencies read 0.099 % of range: on the variant
    rig's 0-1 ms, 0.69 % with the true nominal values)."""
    inputs = scenarios.identification(12.0, seed=12)
    columns = synthetic(nominal, inputs, noise=0.0)
    latency = {"pump_pressure": 1.2e-3, "control_pressure": 0.7e-3, "swash_angle": 1.0e-3, "spool_position": 1.1e-3,
               "drive_torque": 0.9e-3, "pump_flow": 1.2e-3}
    t = columns["time"]
    rng = np.random.default_rng(4)
    table = sensor_model({}, DT)
    for j, name in enumerate(table.names):   # the latency on the clean signal, then the ADC's white noise
        x = np.interp(t - latency.get(name, 0.0), t, columns[name])
        columns[name] = x + 0.0005 * (table.ranges[j, 1] - table.ranges[j, 0]) * rng.standard_normal(t.size)
    result = diagnose(columns, "ep_bench/bench.yaml", effects=[], progress=False)
    said = next(n for n in result.notes if n.startswith("channel latencies removed"))
    read = {m.group(1): float(m.group(2)) for m in re.finditer(r"(\w+) ([+-]\d+\.\d+) ms", said)}
    assert set(read) == set(latency), said
    for name, lag in latency.items():
        assert read[name] == pytest.approx(1e3 * lag, abs=0.15), (name, read)
    assert result.outcome["verdict"] == "no_gap"
    assert result.how_far["before_pct"] < 0.02, result.how_far["before_per_signal_pct"]


def diagnose_variant_case(index: int, tmp_path) -> tuple[dict, object]:
    """Case ``index`` of the variant rig's benchmark plan (seed 1, 20 cases): recorded over
    the DBC, the variant's transducers added, and diagnosed against the bench file."""
    from hydraulics_app import rig_recordings as rr
    from hydraulics_can.protocol import RigProtocol
    from hydraulics_hil.csvio import write_csv

    base = load_yaml("ep_bench/bench.yaml")
    case = rr.plan_variant(rr.plan_cases(20, 1, rr.VARIANT_TYPES), base, 1)[index]
    columns = rr.record_case(rr.rig_config(base, case), scenarios.identification(24.0, seed=case["scenario_seed"]))
    table = sensor_model({}, DT)
    ranges = dict(zip(table.names, table.ranges[:, 1] - table.ranges[:, 0]))
    write_csv(rr.variant_sensors(columns, case["variant"], RigProtocol(), ranges), tmp_path / "rig.csv")
    result = diagnose(tmp_path / "rig.csv", "ep_bench/bench.yaml", effects=[], progress=False)
    return case, result


@pytest.mark.slow
def test_on_the_variant_rig_an_effect_beside_nominal_errors_is_named_by_the_model_selection(tmp_path):
    """A variant-rig case (hydraulics_app.rig_recordings, seed 1, case 19: a valve dead band
    x0.63 whose overlap and leak area are scaled apart, its own nominal values inside the
    tolerances, latencies, coloured noise, drift): the effect alone leaves 4 times what the
    recalibration + dead band leaves (0.58 % of range), and the recalibration alone,
    searched again from the joint fit's values, 1.42 %. The complexity penalty (the
    effect's gap x 10/9 against the recalibration's) names the dead band, with the nominal
    values recalibrated. (Case 2 of the same plan, flow forces x1.37, was this test's case
    before the window cap; it read "recalibrate" under the penalty's 4/3 of before, 1.25 %
    against 1.42 %, and is named at 10/9.)"""
    case, result = diagnose_variant_case(19, tmp_path)
    assert case["effects"] == {"valve_deadband": pytest.approx(0.63, abs=0.01)}
    assert result.outcome["verdict"] == "effect" and result.outcome["named"] == ["valve_deadband"], result.outcome["text"]
    assert result.how_far["shrink_pct"] > 70
    # no ripple hidden: no line at 9x shaft speed, and the ripple is no time-domain candidate
    assert any(n.startswith("drive_speed_ripple: no line") and "not a candidate" in n for n in result.notes)
    assert not result.outcome["lines"]["drive_speed_ripple"]["present"]
    assert result.outcome["lines"]["drive_speed_ripple"]["ratio"] < 0.5 * PRESENT_RATIO
    assert "drive_speed_ripple" not in {r["candidate"] for r in result.ranking}


@pytest.mark.slow
def test_on_the_variant_rig_a_ripple_beside_a_friction_is_named_by_its_line(tmp_path):
    """Variant-rig case 7 of the benchmark's plan (seed 1): a spool friction x1.14 with a
    Tustin-like curve and a drive speed ripple x1.63, the rig's own nominal values (the
    drive's time constant among them), latencies, coloured noise and drift. The sim's shaft
    runs off the rig's, so its ripple drifts in phase: in the time domain the ripple beside
    the friction fitted at several times its size and did worse held out than the friction
    alone, and the verdict was the friction alone. Its line at 9x the shaft speed is 163x
    the background in the recorded drive speed: named beside the friction, at its size
    within the variant's other anti-alias filter (read 1.61x), and left out of the replay
    (its phase is the sim's own)."""
    case, result = diagnose_variant_case(7, tmp_path)
    hidden = case["effects"]
    assert set(hidden) == {"spool_friction", "drive_speed_ripple"}
    outcome = result.outcome
    assert outcome["verdict"] == "effects" and outcome["named"] == ["spool_friction", "drive_speed_ripple"], \
        outcome["text"]
    line = outcome["periodic"]["drive_speed_ripple"]
    assert line["ratio"] > 10 * PRESENT_RATIO
    assert 0.6 * hidden["drive_speed_ripple"] < line["scale"] < 1.4 * hidden["drive_speed_ripple"], line
    assert result.how_far["periodic"]["drive_speed_ripple"]["in_replay"] is False
    assert outcome["lines"]["drive_speed_ripple"]["present"]


@pytest.mark.slow
def test_on_the_variant_rig_a_pair_beside_nominal_errors_is_named_by_the_joint_pair_fit(tmp_path):
    """Variant-rig case 11 of the benchmark's plan (seed 1): a leakage x1.69 with a
    turbulent share and a drive speed ripple x1.65, the rig's own nominal values,
    latencies, coloured noise and drift. With the nominal values recalibrated, the leakage
    alone leaves 0.89 % of range held out; stage joint's pair step puts the ripple beside
    it (its best size on top of the leakage's fit, zoomed in, then both sizes and the
    nominal values refit together): 0.64 %, under the 3/4 the model selection asks of a
    second term, and the ripple removes 24 % of what the leakage leaves at the bootstrap's
    5 % point (15 % asked). Both are named: the leakage 11 % under its hidden size (the
    variant's turbulent share), the ripple 33 % over it (its phase drifts with the drive
    speed, and the held-out error is read in time). (Without the zoom, 0.69 %: refused.)"""
    case, result = diagnose_variant_case(11, tmp_path)
    hidden = case["effects"]
    assert set(hidden) == {"volumetric_loss", "drive_speed_ripple"}
    outcome = result.outcome
    assert outcome["verdict"] == "effects" and set(outcome["named"]) == set(hidden), outcome["text"]
    pair = outcome["joint_pair"]
    sizes = dict(zip(pair["effects"], pair["scales"]))
    assert sizes["volumetric_loss"] == pytest.approx(hidden["volumetric_loss"], rel=0.25), sizes
    assert 0.5 * hidden["drive_speed_ripple"] < sizes["drive_speed_ripple"] < 1.6 * hidden["drive_speed_ripple"], sizes
    assert result.how_far["shrink_pct"] > 80


@pytest.mark.slow
def test_an_effect_of_another_shape_is_named_with_its_shape_fitted(nominal):
    """The rig's spool friction has a curve of its own: breakaway 2.5 x the Coulomb force
    (the bench file says 1.5), a Stribeck coefficient 4 x (a narrower curve) and Tustin's
    exponent 1 (the file's Gaussian is 2), at 1.3 x the file's Coulomb force. Fitted by its
    size alone it removed 17.5 % of the held-out gap ("unexplained"); with its shape (issue
    25 item 2) it is named (57 %), at its size, with a friction curve within 25 % of the
    rig's where the Stribeck drop happens, every shape parameter inside its bounds."""
    inputs = scenarios.identification(12.0, seed=12)
    f = nominal.effect_settings["spool_friction"]
    shape = dict(nominal.shape, spool_stribeck_exponent=1.0)
    rig = Bench(nominal.physics, nominal.effect_settings, (), nominal.model, shape).with_effects(
        ["spool_friction"], spool_coulomb_friction=1.3 * f["spool_coulomb_friction"],
        spool_static_friction=2.5 * 1.3 * f["spool_coulomb_friction"],
        spool_stribeck_coefficient=4.0 * 1.3 * f["spool_stribeck_coefficient"])
    result = diagnose(synthetic(rig, inputs, noise=0.002), "ep_bench/bench.yaml", effects=[], progress=False)
    assert result.outcome["named"] == ["spool_friction"], result.outcome["text"]
    top = result.ranking[0]
    assert top["candidate"] == "spool_friction"
    assert top["parameters"]["spool_coulomb_friction"] == pytest.approx(1.3 * f["spool_coulomb_friction"], rel=0.15)
    assert top["shape"]["static_to_coulomb"] > 1.9                  # from the file's 1.5 toward 2.5
    for key, sh in EFFECT_SHAPES["spool_friction"].items():
        assert sh.low <= top["shape"][key] <= sh.high

    def curve(values: dict, exponent: float, w: float) -> float:   # seed 002 (12b), the exponent's form [N]
        x = (values["spool_stribeck_coefficient"] * w * w) ** (exponent / 2)
        return values["spool_coulomb_friction"] + (values["spool_static_friction"] - values["spool_coulomb_friction"]) \
            * math.exp(-x)

    truth = rig.effect_values("spool_friction")
    fitted = top["parameters"]
    # (the exponent and the curve's width trade against each other: the curve is what the
    # recording determines, compared where the Stribeck drop happens)
    for c_w2 in (0.1, 0.3, 1.0, 3.0):
        w = math.sqrt(c_w2 / truth["spool_stribeck_coefficient"])
        assert curve(fitted, fitted["spool_stribeck_exponent"], w) == pytest.approx(curve(truth, 1.0, w), rel=0.25)
    assert result.how_far["shrink_pct"] >= 45.0


@pytest.mark.slow
def test_a_channel_delay_hidden_by_nominal_errors_is_named_on_the_recalibrated_replay(nominal):
    """The swash-angle transducer lags 5 ms on a rig whose nominal values are off within
    their tolerances (drive 5 ms, oil 1.45 GPa, swash friction 1.2 N m s/rad). Against the
    nominal replay the channel's lag is not clear (the nominal errors move the swash angle
    more), so no delay candidate comes from stage fit; read again against the recalibrated
    replay (stage joint) it is: the delay is named with the nominal values, at 3-6 ms, and
    the held-out gap nearly closes (95 %, against 70 % for the recalibration alone)."""
    inputs = scenarios.identification(12.0, seed=12)
    rig = rig_with(nominal, drive_time_constant=0.005, bulk_modulus=1.45e9, swash_viscous_friction=1.2)
    columns = synthetic(rig, inputs, noise=0.002)
    x = columns["swash_angle"]
    columns["swash_angle"] = np.concatenate([np.full(5, x[0]), x[:-5]])
    result = diagnose(columns, "ep_bench/bench.yaml", effects=[], progress=False)
    assert result.outcome["named"] == ["sensor_delay:swash_angle"], result.outcome["text"]
    assert 3e-3 <= result.how_far["parameters"]["sensor_delay:swash_angle"]["delay_s"] <= 6e-3
    assert "recalibrate_nominal" in result.how_far["parameters"]
    assert result.how_far["shrink_pct"] >= 85.0


def test_commands_the_rig_does_not_echo_are_held_from_when_it_applied_them(nominal):
    """A rig applies its command frame 3 samples after the recorder took it, from the
    directional valve's step at 4.257 s on 12 (a host's round trip that grew). It echoes
    the directional valve as applied and the valve voltage with its amplifier's offset; the
    load valve and the drive speed only the recorder has, as commanded. The prepared replay
    holds those two from when the rig applied them (the echoed directional valve's lag at
    its last step), so every step's inputs equal what the rig applied; without that, more
    than 3 of 10 samples differed."""
    commanded = scenarios.identification(10.0, seed=2)
    n = commanded.shape[0]
    dv, vv = INPUTS.index("directional_valve"), INPUTS.index("valve_voltage")
    assert abs(commanded[4257, dv] - commanded[4256, dv]) > 0.05   # a step of the directional valve
    extra = np.where(np.arange(n) < 4257, 3, 12)              # the delay beyond the recorder's [samples]
    applied = commanded[np.maximum(np.arange(n) - extra, 0)]  # what drove each step
    columns = synthetic(nominal, applied)
    for j, name in enumerate(INPUTS):                          # the recorder's view: as commanded
        columns[name] = np.append(commanded[:, j], commanded[-1, j])
    # sample k echoes step k's command, which inputs[k - 1] drove (csvio convention)
    columns["applied_directional_valve"] = np.append(applied[0, dv], applied[:, dv])
    columns["applied_valve_voltage"] = np.append(applied[0, vv], applied[:, vv]) + 0.25
    columns["applied_enable"] = np.ones(n + 1)
    notes: list[str] = []
    prepared = recording.prepare(columns, EPBenchDiagnosis(nominal), notes=notes)
    for name in ("load_valve_opening", "drive_speed_setpoint", "directional_valve"):
        j = INPUTS.index(name)
        assert np.mean(commanded[:, j] != applied[:, j]) > 0.3, name   # the test is not trivial
        settled = np.arange(n) >= 12   # (before: the commands before the recording's first)
        assert np.array_equal(prepared.inputs[settled, j], applied[settled, j]), name
    note = next(n for n in notes if "not echoed" in n)
    assert "drive_speed_setpoint" in note and "load_valve_opening" in note and "directional_valve" in note, note
    assert "3-12 samples" in note, note
