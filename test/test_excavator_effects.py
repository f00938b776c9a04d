"""The excavator's unmodelled effects (hydraulics_sim/plants/excavator/effects.py, issue 27):
each is off exactly at its neutral values, and each term does what its physics says,
checked from outside the model (a mixture's compressibility from its volumes, a lag by
integrating its own equation, a chamber's volume balance, friction against the motion)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants import make_plant
from hydraulics_sim.plants.excavator import bench, pump, scenarios
from hydraulics_sim.plants.excavator import machine as mc
from hydraulics_sim.plants.excavator.effects import EFFECTS

BENCH = load_yaml("excavator/bench.yaml")
STROKES = scenarios.identification(1.5, 1e-3, seed=4)
# the bucket curled in (-80 deg) and its section held open: the rod reaches its end, the
# pump stalls on its PC
STALL = np.tile([0.0, 0.0, 1.0, 1.0], (3000, 1))
CURLED = {**BENCH["initial"], "bucket": math.radians(-80.0)}


def _run(effects, settings=None, rows=None, initial=None):
    rows = STROKES if rows is None else rows
    config = {**BENCH, "enabled_effects": list(effects), "initial": initial or BENCH["initial"]}
    if settings:
        config["effects"] = {**BENCH["effects"], **settings}
    plant = make_plant("excavator", config)
    out = []
    for row in rows:
        plant.step(row, 1e-3)
        out.append(plant.sensors())
    return plant, np.array(out)


@pytest.fixture(scope="module")
def nominal():
    return _run([])[1]


@pytest.mark.parametrize("effect", sorted(EFFECTS))
def test_an_effect_at_its_neutral_values_is_off_exactly(effect, nominal):
    neutral = {effect: dict(EFFECTS[effect].parameters)}
    _plant, on = _run([effect], neutral)
    np.testing.assert_array_equal(on, nominal)


@pytest.mark.parametrize("effect", sorted(EFFECTS))
def test_an_effect_at_its_typical_size_changes_what_the_sensors_read(effect, nominal):
    """Over the strokes; the PC's friction only where the PC moves: on a stall."""
    stall = effect == "pc_friction"
    rows = STALL if stall else STROKES
    base = _run([], rows=rows, initial=CURLED)[1] if stall else nominal
    _plant, on = _run([effect], rows=rows, initial=CURLED if stall else None)
    span = np.ptp(base, axis=0)
    assert np.max(np.abs(on - base) / np.where(span > 0, span, 1.0)) > 1e-3, effect


def test_the_spool_frictions_at_the_bench_files_values_are_the_papers_model():
    """The seed's model has Karnopp friction on both spools (pump.parameters, the Table 2
    runs): fc_friction and pc_friction on at the bench file's values give those slots."""
    p = bench.from_mapping({**BENCH, "enabled_effects": ["fc_friction", "pc_friction"]}).p
    paper = pump.parameters()
    for name in ("fc_static_friction", "fc_coulomb_friction", "pc_static_friction", "pc_coulomb_friction"):
        assert p[pump.P[name]] == paper[pump.P[name]] > 0.0, name
    assert bench.from_mapping(BENCH).p[pump.P["fc_static_friction"]] == 0.0   # and off in the nominal sim


@pytest.mark.parametrize("n", [1.0, 1.4])
@pytest.mark.parametrize("gauge_bar", [5.0, 50.0, 200.0])
def test_entrained_air_gives_the_mixtures_compressibility(n, gauge_bar):
    """beta_e = -V dV/dp of oil (beta) with free air x of the oil's volume at atmospheric
    pressure compressed polytropically, by central differences on the mixture's volume:
    within 2 % (the law neglects the oil's own compression in the air share: p/beta)."""
    p = pump.parameters(air_fraction=0.01, air_polytropic_index=n)
    beta, x, p0 = p[pump.P["bulk_modulus"]], 0.01, 1.0e5

    def volume(gauge):
        absolute = gauge + p0
        return math.exp(-gauge / beta) + x * (p0 / absolute) ** (1.0 / n)

    g, h = gauge_bar * 1e5, 1e3
    expected = -volume(g) / ((volume(g + h) - volume(g - h)) / (2 * h))
    assert pump.bulk_modulus(g, p) == pytest.approx(expected, rel=0.02)
    assert pump.bulk_modulus(g, pump.parameters()) == beta
    assert pump.bulk_modulus(g, p) < beta


def test_the_ls_line_delay_is_a_first_order_lag_of_the_shuttles_pressure():
    """With the effect on, the LS pressure the FC sees (state fc_ls_pressure) is the
    shuttle's (the LS sensor) through dx/dt = (p_ls - x) / tau: integrated here from the
    recorded LS sensor, it meets the model's state within 1 % of the LS range."""
    tau = 0.02
    plant = make_plant("excavator", {**BENCH, "enabled_effects": ["ls_line_delay"],
                                     "effects": {**BENCH["effects"], "ls_line_delay": {"ls_line_time_constant": tau}}})
    ls_sensor, seen = [], []
    k_ls = plant.sensor_names.index("ls_pressure")
    for row in STROKES:
        ls_sensor.append(plant.sensors()[k_ls])
        plant.step(row, 1e-3)
        seen.append(plant.y[mc.LS0])
    ls_sensor, seen = np.array(ls_sensor), np.array(seen)
    assert np.ptp(ls_sensor) > 2e6
    x, lag = 0.0, []
    for value in ls_sensor:   # the exact step of the lag under a held input
        x = value + (x - value) * math.exp(-1e-3 / tau)
        lag.append(x)
    assert np.max(np.abs(np.array(lag) - seen)) < 0.01 * np.ptp(ls_sensor)
    assert np.max(np.abs(ls_sensor - seen)) > 0.03 * np.ptp(ls_sensor)   # and it does lag (6 % here)


def test_compensator_leakage_enters_the_control_chambers_volume_balance():
    """At a state with the control piston moving, (1) for the control chamber with the
    leak: V/beta dp_c/dt = q_pc + q_supply - q_bleed + K (p_s - p_c) - A_c v_c."""
    k = 5e-12
    plant, _ = _run(["compensator_leakage"], {"compensator_leakage": {"compensator_leakage": k}})
    m = plant.machine
    y = plant.y.copy()
    dy = np.empty(mc.N_STATES)
    q, out = np.zeros(pump.N_PUMP_FLOWS + 3), np.zeros(mc.N_OUT)
    u = np.array([0.5, 0.5, 0.0, m.shaft_speed])
    mc.rhs(y, u, m.p, m.c, m.g, dy, q, out, mc.workspace())
    p_s, p_c, x_c, v_c = y[pump.Y_PS], y[pump.Y_PC], y[pump.Y_XC], y[pump.Y_VC]
    volume = m.p[pump.P["control_dead_volume"]] + m.p[pump.P["control_piston_area"]] * x_c
    inflow = q[5] + q[6] - q[7] + k * (p_s - p_c) - m.p[pump.P["control_piston_area"]] * v_c
    assert k * (p_s - p_c) > 1e-7   # the leak is a real share here
    assert volume / m.p[pump.P["bulk_modulus"]] * dy[pump.Y_PC] == pytest.approx(inflow, rel=1e-9, abs=1e-15)


def test_swash_friction_opposes_the_control_pistons_motion():
    """The same state with and without the effect: the piston's acceleration differs by
    -F tanh(v / v_stick) / m, against its velocity, whichever way it moves."""
    force = BENCH["effects"]["swash_friction"]["swash_coulomb_friction"]
    on = bench.from_mapping({**BENCH, "enabled_effects": ["swash_friction"]})
    off = bench.from_mapping(BENCH)
    y = mc.hold_state(off.p, off.c, off.g)
    for v in (2e-3, -2e-3):
        y[pump.Y_VC] = v
        rates = []
        for m in (on, off):
            dy = np.empty(mc.N_STATES)
            mc.rhs(y, np.array([0.0, 0.0, 0.0, m.shaft_speed]), m.p, m.c, m.g, dy, np.zeros(pump.N_PUMP_FLOWS + 3),
                   np.zeros(mc.N_OUT), mc.workspace())
            rates.append(dy[pump.Y_VC])
        mass = off.p[pump.P["control_piston_mass"]]
        expected = -force * math.tanh(v / off.p[pump.P["stick_velocity"]]) / mass
        assert rates[0] - rates[1] == pytest.approx(expected, rel=1e-9)
        assert np.sign(rates[0] - rates[1]) == -np.sign(v)
