"""The fixed pump line through the plant contract of the gap diagnosis: its three effects
against closed-form physics, and a diagnosis that names each one hidden in a recording.

The recordings here come from the plant's own model (a hidden effect at another size
than the bench file's, nominal values moved inside their tolerances, sensor noise): they
show that the contract carries a second plant through every stage, not that the
diagnosis holds on a rig that is not its model (issue 25's variant rig is the EP bench's).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_hil.paths import load_yaml
from hydraulics_sim.diagnosis import diagnose
from hydraulics_sim.plants import make_plant
from hydraulics_sim.plants.fixed_pump_line import model, scenarios
from hydraulics_sim.plants.fixed_pump_line.bench import FixedPumpBench

DT = 1e-3


@pytest.fixture
def raw():
    return load_yaml("fixed_pump_line/bench.yaml")


def steady(raw: dict, command, seconds: float = 2.0) -> np.ndarray:
    plant = make_plant("fixed_pump_line", raw)
    for _ in range(int(round(seconds / DT))):
        plant.step(np.asarray(command, dtype=float), DT)
    return plant.sensors()


def test_pump_leakage_lowers_the_throttle_equilibrium_as_its_laminar_law_says(raw):
    """Q_p = C_l p + Cd A u sqrt(2 p / rho) at steady state (seed 001 sec. 3.2, seed 000
    Eq. (2)): solved for sqrt(p) as a quadratic, and the delivered flow equals the load flow."""
    c_l = 4.0e-12
    raw = dict(raw, enabled_effects=["pump_leakage"], effects={"pump_leakage": {"pump_leakage_coefficient": c_l}})
    omega, opening = 157.08, 0.5
    p, _w, delivered, load = steady(raw, [omega, opening, 1.0])
    q = raw["displacement_m3_per_rev"] * omega / (2 * math.pi)
    k = raw["discharge_coefficient"] * raw["load_valve_area_m2"] * opening * math.sqrt(2 / raw["density_kg_m3"])
    s = (-k + math.sqrt(k * k + 4 * c_l * q)) / (2 * c_l)
    assert p == pytest.approx(s * s, rel=1e-3)
    assert delivered == pytest.approx(load, rel=1e-3) and delivered == pytest.approx(q - c_l * p, rel=1e-3)
    nominal = steady(load_yaml("fixed_pump_line/bench.yaml"), [omega, opening, 1.0])[0]
    assert p < 0.95 * nominal   # 4e-12 m^3/(s Pa) at ~130 bar: 4.7 % of the flow, p ~ Q^2: 9 % of the pressure


def test_drive_speed_droop_is_linear_in_the_pump_torque(raw):
    """omega = omega_ref - k_d D p / (2 pi) at steady state (seed 001 sec. 4.2.1)."""
    k_d = 0.05
    raw = dict(raw, enabled_effects=["drive_speed_droop"], effects={"drive_speed_droop": {"drive_speed_droop": k_d}})
    p, omega, *_ = steady(raw, [157.08, 0.45, 1.0])
    torque = raw["displacement_m3_per_rev"] * p / (2 * math.pi)
    assert torque > 100.0   # a load the droop shows at
    assert omega == pytest.approx(157.08 - k_d * torque, rel=1e-4)


def test_entrained_air_softens_the_line_at_low_pressure_only(raw):
    """With the outlet shut, dp/dt = beta_e(p) Q_p / V (seed 000 Eq. (1)); beta_e from the
    mixture law (Merritt sec. 2.5) is a fraction of beta near atmospheric pressure and
    close to beta at 200 bar."""
    x = 0.01
    vector = FixedPumpBench.from_mapping(raw).parameter_vector()
    vector[model.P["air_fraction"]] = x
    beta = raw["bulk_modulus_pa"]
    for p_gauge, ratio_range in ((2.0e5, (0.02, 0.2)), (2.0e7, (0.9, 1.0))):
        expected = model.effective_bulk_modulus(p_gauge, vector)
        r = x * (1e5 / (p_gauge + 1e5)) ** (1 / 1.4)
        assert expected == pytest.approx(beta * (1 + r) / (1 + r * beta / (1.4 * (p_gauge + 1e5))), rel=1e-12)
        assert ratio_range[0] < expected / beta < ratio_range[1]
        # the compiled step: one step from p_gauge with the throttle shut, below the relief
        y, out = np.array([p_gauge, 157.08]), np.empty(4)
        model.step(y, vector, 157.08, 0.0, 1.0, 1e-5, out)
        rate = (y[0] - p_gauge) / 1e-5
        assert rate == pytest.approx(expected * out[2] / raw["line_volume_m3"], rel=1e-3)


def recording(raw: dict, hidden: dict[str, float], seed: int, noise: float = 0.002,
              nominal_factors: dict[str, float] | None = None) -> dict:
    """A 24 s identification run of the line with ``hidden`` effects (name -> scale of the
    bench file's size) and nominal values moved by ``nominal_factors``, sensor noise of
    ``noise`` x each range, in the csvio convention (row k: sample k, command k)."""
    rig = dict(raw)
    for name, factor in (nominal_factors or {}).items():
        rig[name] = raw[name] * factor
    bench = FixedPumpBench.from_mapping(rig)
    params = bench.parameter_vector()
    for name, scale in hidden.items():
        for key, value in raw["effects"][name].items():
            params[model.P[key]] = scale * value
    inputs = scenarios.identification(24.0, DT, seed=seed)
    out = np.empty((1, inputs.shape[0], 4))
    model.simulate_batch(bench.initial_state()[None, :], inputs, params[None, :], DT, out)
    first = np.array([bench.initial_state()[0], 0.0, 0.0, 0.0])
    outputs = np.vstack([first, out[0]])
    rng = np.random.default_rng(seed)
    span = np.array([4.6e7, 800.0, 4.0e-3, 4.0e-3])   # the signal table's ranges
    measured = outputs + noise * span * rng.standard_normal(outputs.shape)
    columns = {"time": np.arange(outputs.shape[0]) * DT}
    columns.update({name: measured[:, j] for j, name in enumerate(model.OUTPUTS)})
    for j, name in enumerate(model.INPUTS):
        columns[name] = np.append(inputs[:, j], inputs[-1, j])
    return columns


@pytest.mark.parametrize("effect, scale", [("pump_leakage", 1.6), ("entrained_air", 2.0), ("drive_speed_droop", 0.7)])
def test_the_diagnosis_names_the_effect_hidden_in_the_line(raw, effect, scale):
    """Each effect of the line hidden at another size than the bench file's, on a rig whose
    bulk modulus and discharge coefficient are off inside their tolerances: the diagnosis
    names it, fits its size within 25 % and those two values within 2 %, and the held-out
    gap shrinks by more than half."""
    factors = {"bulk_modulus_pa": 1.06, "discharge_coefficient": 0.97}
    result = diagnose(recording(raw, {effect: scale}, seed=7, nominal_factors=factors), "fixed_pump_line/bench.yaml",
                      progress=False)
    assert result.outcome["named"] == [effect], (result.headline(), result.notes)
    fitted = result.how_far["parameters"]
    (key, reference), = raw["effects"][effect].items()
    assert fitted[effect][key] == pytest.approx(scale * reference, rel=0.25), fitted
    for name, factor in factors.items():
        assert fitted["recalibrate_nominal"][name] == pytest.approx(factor * raw[name], rel=0.02), fitted
    assert result.how_far["shrink_pct"] > 50.0, result.how_far


def test_a_line_without_a_hidden_effect_reads_no_effect(raw):
    """The nominal line with sensor noise only: no effect is named; with its nominal values
    off inside their tolerances, the recalibration alone explains the gap."""
    result = diagnose(recording(raw, {}, seed=11), "fixed_pump_line/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "no_gap" and not result.outcome["named"], result.headline()
    moved = recording(raw, {}, seed=11, nominal_factors={"bulk_modulus_pa": 1.06, "discharge_coefficient": 0.97})
    result = diagnose(moved, "fixed_pump_line/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "recalibrate", result.headline()


def test_an_empty_line_with_the_shaft_turning_back_stays_at_zero_gauge(raw):
    """Net outflow from an empty line (a speed sensor's noise read as a reverse start):
    the pressure stays at 0 gauge and every output is finite (a NaN here made the noise
    floor's replays, and with them every gap, NaN)."""
    vector = FixedPumpBench.from_mapping(raw).parameter_vector()
    y, out = np.array([0.0, -5.0]), np.empty(4)
    for _ in range(10):
        model.step(y, vector, 0.0, 0.5, 1.0, DT, out)
    assert y[0] == 0.0 and np.all(np.isfinite(out)) and out[2] < 0.0


def test_diagnose_reads_a_line_recording_with_the_plants_own_signal_table(raw, tmp_path, capsys):
    """``./hil run diagnose line.csv --plant-config fixed_pump_line/bench.yaml``: the CSV written
    with the plant's signal table, the bench file naming its plant; the report is written."""
    from hydraulics_hil.csvio import write_csv
    from hydraulics_sim.diagnosis.cli import main

    write_csv(recording(raw, {"pump_leakage": 1.6}, seed=3), tmp_path / "line.csv", "fixed_pump_line/signals.yaml")
    status = main([str(tmp_path / "line.csv"), "--plant-config", "fixed_pump_line/bench.yaml", "--out",
                   str(tmp_path / "report"), "--no-progress"])
    out = capsys.readouterr().out
    assert status == 0 and "WHICH: pump_leakage" in out, out
    assert (tmp_path / "report" / "report.html").stat().st_size > 10_000


def test_two_effects_the_recording_cannot_tell_apart_get_the_regime_that_would(raw, monkeypatch):
    """An ambiguous verdict says where the two explanations would part (issue 25 item 4):
    both replayed at their fitted sizes, the signal and operating regime where they differ
    most in units of the sensor noise. On the line, pump leakage (C_l p) and the drive's
    speed droop (k_d D p / 2 pi) both take flow in proportion to the pressure; they part
    where the pressure is high and in the shaft speed, which only the droop moves. (The
    verdict is made ambiguous here: on this recording the diagnosis tells them apart.)"""
    from hydraulics_sim.diagnosis import pipeline

    decide = pipeline._decide

    def ambiguous(ranking, total, effects):
        decide(ranking, total, effects)
        return ({"verdict": "ambiguous", "named": [ranking[0]["candidate"]], "text": "forced ambiguous"},
                [ranking[0]["candidate"]])

    monkeypatch.setattr(pipeline, "_decide", ambiguous)
    result = diagnose(recording(raw, {"drive_speed_droop": 1.75}, seed=3), "fixed_pump_line/bench.yaml",
                      progress=False)
    separate = result.outcome.get("separate")
    assert separate is not None, result.outcome
    assert set(separate["effects"]) == {"drive_speed_droop", "pump_leakage"}, separate
    regime = separate["regime"]
    assert regime["noise_multiple"] > 3.0, separate           # far apart where they part
    assert regime["signal"] == "drive_speed", separate        # only the droop moves the shaft
    assert regime["variable"] == "line pressure" and regime["regime"] in ("150 bar to 250 bar", "relief open"), separate
    assert separate["text"] in result.outcome["text"]


def test_an_ambiguous_joint_fit_gets_the_regime_that_would_tell_them_apart(raw, monkeypatch):
    """The same for the joint stage (each effect fitted with the nominal values): pump
    leakage hidden on a rig whose bulk modulus and discharge coefficient are off; with the
    ambiguity margin at 100 % every runner-up is "not told apart". Leakage and droop part
    at high line pressure, where both take most flow."""
    from hydraulics_sim.diagnosis import pipeline

    monkeypatch.setattr(pipeline, "AMBIGUOUS_MARGIN", 1.0)
    factors = {"bulk_modulus_pa": 1.06, "discharge_coefficient": 0.97}
    result = diagnose(recording(raw, {"pump_leakage": 1.6}, seed=7, nominal_factors=factors),
                      "fixed_pump_line/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "ambiguous" and "each with the nominal values" in result.outcome["text"]
    separate = result.outcome["separate"]
    assert separate["effects"] == ["pump_leakage", "drive_speed_droop"], separate
    regime = separate["regime"]
    assert regime["noise_multiple"] > 3.0, separate
    assert regime["variable"] == "line pressure" and regime["regime"] in ("150 bar to 250 bar", "relief open"), separate
