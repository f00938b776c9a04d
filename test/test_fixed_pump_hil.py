"""The fixed pump line as a rig over CAN (issue 24: the second plant through the whole
chain): its virtual rig on its own DBC (config/fixed_pump_line/rig.dbc) in the lockstep
HIL loop, commanded by its open-loop identification scenario; the recording replayed
through the plant; and a rig effect the diagnosis is not told of named from it."""
from __future__ import annotations

import cantools
import numpy as np
import pytest

from hydraulics_can.lockstep_hil import run
from hydraulics_hil.paths import config_file, load_yaml
from hydraulics_sim.replay import replay


def _scales() -> dict[str, float]:
    """Each sensor's DBC resolution (its signal's scale) [SI unit per bit]."""
    db = cantools.database.load_file(str(config_file("fixed_pump_line/rig.dbc")))
    return {s.name: float(s.scale) for m in db.messages if m.name.startswith("RIG_SENSORS") for s in m.signals}


def test_a_lockstep_hil_recording_of_the_line_replays_within_half_a_dbc_step():
    """The rig's sensors go over CAN at the DBC's resolution, so the replay of the
    commands the rig applied (decoded from the frames) must meet every recorded sample
    to within half a bit of its signal, and no closer model run can be told apart."""
    bench = load_yaml("fixed_pump_line/bench.yaml")
    columns = run(bench, open_loop_s=6.0, seed=2)
    assert columns["time"].size == 6000
    assert np.nanmax(columns["enable"]) == 1.0 and np.nanmax(columns["pump_pressure"]) > 1e7   # it ran loaded
    simulated = replay(columns, bench)
    scales = _scales()
    for name in ("pump_pressure", "drive_speed", "pump_flow", "load_flow"):
        recorded = columns[name]
        assert np.all(np.isfinite(recorded)), name
        error = np.abs(simulated[name] - recorded)
        assert error.max() <= 0.5 * scales[name] * (1 + 1e-6), (name, error.max() / scales[name])
        # one sample off in time is far outside it: the rows are aligned, not merely close
        assert np.abs(simulated[name][1:] - recorded[:-1]).max() > 10 * scales[name], name


@pytest.mark.slow
def test_a_speed_droop_of_the_rig_over_can_is_named_with_its_size(tmp_path):
    """The rig's drive droops 1.75x the bench file's typical 0.02 rad/s per N m (seed 001
    sec. 4.2.1); the diagnosis, told nothing, names the droop at that size from the
    lockstep HIL recording."""
    from hydraulics_hil.csvio import write_csv
    from hydraulics_sim.diagnosis import diagnose

    rig = load_yaml("fixed_pump_line/bench.yaml")
    rig["effects"]["drive_speed_droop"] = {"drive_speed_droop": 0.035}
    rig["enabled_effects"] = ["drive_speed_droop"]
    columns = run(rig, open_loop_s=14.0, seed=5)
    write_csv(columns, tmp_path / "line.csv", "fixed_pump_line/signals.yaml")
    result = diagnose(tmp_path / "line.csv", "fixed_pump_line/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "effect" and result.outcome["named"] == ["drive_speed_droop"], \
        result.headline()
    scale = next(r for r in result.ranking if r["candidate"] == "drive_speed_droop")["scale"]
    assert scale == pytest.approx(1.75, rel=0.15), result.ranking[:3]


@pytest.mark.slow
def test_the_blinded_benchmark_records_and_scores_the_lines_cases(tmp_path):
    """The blinded benchmark on the fixed pump line (``./hil bench diagnosis --plant
    fixed_pump_line``): cases recorded by its virtual rig over its DBC with white sensor
    noise added (the line's model has no sensor chain), diagnosed blind against its bench
    file and scored in the benchmark's table. Sizes where each effect stands out of the
    noise (entrained air at 0.6x, 0.6 % air, reads 0.1 % of range: below the floor)."""
    import json

    from hydraulics_app.benchmarks.diagnosis import score
    from hydraulics_app.rig_recordings import generate
    from hydraulics_sim.diagnosis import diagnose

    cases = [{"case": f"case_{i}", "effects": effects, "noise_relative_std": 0.001, "scenario_seed": 10 + i,
              "noise_seed": 20 + i}
             for i, effects in enumerate([{}, {"pump_leakage": 1.5}, {"drive_speed_droop": 0.7},
                                          {"entrained_air": 1.9}])]
    key = generate(tmp_path, duration_s=14.0, plant_config="fixed_pump_line/bench.yaml",
                   key_path=tmp_path / "key.json", progress=False, cases=cases)
    recordings = tmp_path / "recordings"
    for case in cases:
        csv = recordings / f"{case['case']}.csv"
        result = diagnose(csv, "fixed_pump_line/bench.yaml", effects=[], progress=False)
        (tmp_path / f"{case['case']}.json").write_text(json.dumps(result.summary(), default=float))
    # the no-effect case is the model plus the stated noise: 0.1 % of each sensor's range
    from hydraulics_hil.csvio import read_csv
    from hydraulics_hil.signals import load_signal_table
    table = load_signal_table("fixed_pump_line/signals.yaml")
    recorded = read_csv(recordings / "case_0.csv", "fixed_pump_line/signals.yaml")
    clean = replay(recorded, load_yaml("fixed_pump_line/bench.yaml"))
    for name in ("pump_pressure", "drive_speed"):
        span = table.by_name(name).maximum - table.by_name(name).minimum
        assert 0.0008 < np.std(recorded[name] - clean[name]) / span < 0.0012, name
    figures = score(tmp_path, key)
    assert figures["top1_accuracy_pct"] == 100.0 and figures["exact_set_pct"] == 100.0, figures["cases"]
    assert figures["false_positives_no_effect"] == 0 and figures["n_no_effect"] == 1
    assert figures["median_shrink_named_right_pct"] >= 80.0, figures["cases"]
