"""The fixed pump / line / throttle plant against closed-form physics."""
import math

import numpy as np
import pytest

from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants import make_plant

DT = 1e-3


@pytest.fixture
def params():
    return load_yaml("bench_fixed_pump.yaml")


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
