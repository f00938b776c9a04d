"""The ESPCS of seed 001 against physics: the three leakage gaps' laminar laws (seed 001
sec. 3.2, worked by hand here from the bench file's geometry), the pump's holding speed,
the motor's torque constant, the oil balance of the closed circuit with the adiabatic
accumulator, and the readings of Appendix A's maps."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_hil.paths import config_file, load_yaml
from hydraulics_sim.plants.espcs import maps, model
from hydraulics_sim.plants.espcs.bench import ESPCSBench
from hydraulics_sim.plants.espcs.plant import ESPCSPlant
from hydraulics_ctrl.servo_pump import PIDServoPump

RAW = load_yaml(config_file("espcs/bench.yaml"))
G = RAW["pump_gaps"]


def hand_leakage() -> float:
    """The three gaps of seed 001 sec. 3.2 with the bench file's numbers, written out."""
    mu, half = G["viscosity_pa_s"], G["pistons"] / 2
    r1, r2 = G["slipper_radii_m"]
    slipper = half * math.pi * G["slipper_film_m"] ** 3 / (6 * mu * math.log(r2 / r1))              # Eq. (13)
    piston = half * math.pi * G["piston_diameter_m"] * G["piston_gap_m"] ** 3 * (1 + 1.5 * G["piston_eccentricity"] ** 2) \
        / (12 * mu * G["piston_contact_m"])                                                           # Eq. (14)
    r11, r12, r13, r14 = G["port_plate_radii_m"]
    plate = G["port_plate_angle_rad"] * G["port_plate_gap_m"] ** 3 / (6 * mu * G["port_plate_coefficient"]) \
        * (1 / math.log(r12 / r11) + 1 / math.log(r14 / r13))                                         # Eq. (15)
    return slipper + piston + plate


def hold(bench: ESPCSBench, pressure: float, seconds: float = 6.0) -> tuple[ESPCSPlant, list[np.ndarray]]:
    plant, pid = ESPCSPlant(bench), PIDServoPump(1.2e-4, 9e-4)
    measured, states = dict(zip(plant.sensor_names, plant.sensors())), []
    for _ in range(int(seconds / 1e-3)):
        plant.step(np.array([pid.update(pressure, measured, 1e-3), 1.0]), 1e-3)
        measured = dict(zip(plant.sensor_names, plant.sensors()))
        states.append(plant.state)
    return plant, states


def test_the_bench_files_gaps_sum_to_the_hand_worked_leakage_coefficient():
    bench = ESPCSBench.from_config()
    assert bench.physics["pump_leakage_coefficient_m3_s_pa"] == pytest.approx(hand_leakage(), rel=1e-12)
    # a pump of this size leaks of the order of 1 % of its flow at 100 bar and 1500 rpm
    flow = bench.physics["displacement_m3_per_rev"] * 1500 / 60
    assert 0.003 < hand_leakage() * 1e7 / flow < 0.03


@pytest.mark.parametrize("pressure", [3.0e6, 6.0e6, 9.0e6])
def test_the_speed_that_holds_a_pressure_feeds_exactly_the_leakage(pressure):
    """At a steady pressure the pump delivers only what leaks: the three gaps from each
    port to the case (sec. 3.2) and the piston's internal leakage (sec. 3.4)."""
    plant, states = hold(ESPCSBench.from_config(effects=[]), pressure)
    y = np.mean(states[-1000:], axis=0)
    assert y[8] == pytest.approx(pressure, rel=2e-3)
    c_l, c_ip = hand_leakage(), RAW["cylinder_internal_leakage_m3_s_pa"]
    flow = c_l * (y[7] - y[11]) + c_l * (y[10] - y[11]) + c_ip * (y[8] - y[9])
    expected = flow * 2 * math.pi / RAW["displacement_m3_per_rev"]
    assert y[0] == pytest.approx(expected, rel=0.01)


def test_the_motor_current_carries_the_pumps_torque_through_the_torque_constant():
    """Eq. (3) with i_d = 0: ``3/2 n_p psi_f i_q`` balances the pump's ideal torque
    ``D (p_A - p_B) / (2 pi)`` and the viscous drag at a steady speed (Eq. (4))."""
    _plant, states = hold(ESPCSBench.from_config(effects=[]), 8.0e6)
    y = np.mean(states[-500:], axis=0)
    k_t = 1.5 * RAW["pole_pairs"] * RAW["pm_flux_wb"]
    assert k_t == pytest.approx(0.6)
    load = RAW["displacement_m3_per_rev"] * (y[7] - y[10]) / (2 * math.pi) + RAW["motor_damping_n_m_s"] * y[0]
    assert abs(y[2]) < 0.01 and k_t * y[3] == pytest.approx(load, rel=0.005)


def test_the_closed_circuit_keeps_its_oil_with_an_adiabatic_accumulator():
    """No oil leaves the circuit (no external leakage): over a cycle up to 8 MPa and down
    to 2 MPa, the geometric volumes, the oil's compression (Eq. (23): ``V/beta dp``) and
    the oil in the accumulator, whose gas follows ``p V^1.4 = const`` from its pre-charge
    (Eq. (19)), add up to what they started at."""
    bench = ESPCSBench.from_config(effects=[])
    plant, pid = ESPCSPlant(bench), PIDServoPump(1.2e-4, 9e-4)
    beta, a1, a2 = RAW["bulk_modulus_pa"], RAW["piston_area_m2"], RAW["annulus_area_m2"]

    def volumes(y):
        return np.array([RAW["port_volume_m3"], RAW["dead_volume_1_m3"] + a1 * y[12],
                         RAW["dead_volume_2_m3"] + a2 * (RAW["stroke_m"] - y[12]), RAW["port_volume_m3"],
                         RAW["low_side_volume_m3"]])

    def gas(y):
        p_abs, p0 = y[11] + 1e5, RAW["precharge_pa"] + 1e5
        return RAW["gas_volume_m3"] * (p0 / p_abs) ** (1 / 1.4) if p_abs > p0 else RAW["gas_volume_m3"]

    measured = dict(zip(plant.sensor_names, plant.sensors()))
    y = plant.state
    start = volumes(y).sum() - gas(y)
    compression, travel = 0.0, 0.0
    for k in range(16000):
        plant.step(np.array([pid.update(8e6 if k < 8000 else 2e6, measured, 1e-3), 1.0]), 1e-3)
        measured = dict(zip(plant.sensor_names, plant.sensors()))
        new = plant.state
        compression += float(np.sum(0.5 * (volumes(y) + volumes(new)) * (new[7:12] - y[7:12]))) / beta
        travel = max(travel, new[12] - plant.bench.initial_state()[12])
        y = new
    moved = a1 * travel
    assert moved > 3e-5                       # 30 cm^3 into chamber 1 and back
    end = volumes(y).sum() - gas(y) + compression
    assert abs(end - start) < 1e-4 * moved
    # with an isothermal gas the balance would be off by far more than that
    iso = RAW["gas_volume_m3"] * (RAW["precharge_pa"] + 1e5) / (y[11] + 1e5)
    assert abs(volumes(y).sum() - iso + compression - start) > 10 * abs(end - start)


def test_the_dead_zone_map_is_read_as_the_pressure_a_blocked_port_holds():
    """Eq. (28): 2.5 bar at rest, rising on both sides to its peaks (250 bar at +47 rpm,
    219 bar at -45 rpm); the inverse gives the speed back."""
    assert maps.hold_pressure_bar(0.0) == pytest.approx(2.49, abs=0.02)
    n = np.linspace(0, 60, 6001)
    assert n[np.argmax(maps.hold_pressure_bar(n))] == pytest.approx(47.2, abs=0.5)
    assert float(np.max(maps.hold_pressure_bar(-n))) == pytest.approx(218.7, abs=1.0)
    grid, forward, reverse = maps.hold_speed_table()
    inside = grid > 3e5
    assert np.allclose(maps.hold_pressure_bar(forward[inside] / maps.RPM), grid[inside] / 1e5, atol=0.05)
    assert np.allclose(maps.hold_pressure_bar(reverse[inside] / maps.RPM), grid[inside] / 1e5, atol=0.05)
    assert np.all(np.diff(forward) >= 0) and np.all(np.diff(reverse) <= 0)


def test_the_flow_envelope_is_read_as_flow_over_pressure_and_speed():
    """Eq. (29) with x the pressure [bar] and y the speed [rpm]: its slope in speed is the
    displacement (7.577 cm^3/rev), and the flow falls with pressure at every speed."""
    assert maps.ENVELOPE[(0, 1)] * 1e3 == pytest.approx(RAW["displacement_m3_per_rev"] * 1e6, rel=1e-9)
    pressure = np.linspace(0, 250, 51)
    for speed in (300, 1000, 1500, 2000):
        flow = maps.envelope_flow_lpm(pressure, speed)
        assert np.all(np.diff(flow) < 0)
        assert 0.6 < flow[0] / (RAW["displacement_m3_per_rev"] * 1e3 * speed) < 1.05
    loss = maps.envelope_loss(1e7, 1000 * maps.RPM) / maps.LPM
    assert loss == pytest.approx(0.444, abs=0.001)


def test_the_friction_map_opposes_the_motion_on_both_strokes():
    v, f = maps.friction_table()
    assert np.all(f * v <= 0) and np.all(np.diff(v) > 0)
    moving = np.abs(v) >= maps.FRICTION_RAMP
    assert np.all(np.abs(f[moving]) > 500) and np.all(np.abs(f) < 3000)
    # extending against the seals costs more than retracting (the loop's asymmetry)
    assert np.mean(f[v > 0.1]) < -1.5 * np.mean(f[v < -0.1])


def test_the_dead_zone_makes_the_pump_hold_at_the_maps_speed():
    """With the dead zone on, the speed that holds a pressure is the map's (28) for the
    pressure across the pump, plus the piston's internal leakage."""
    plant, states = hold(ESPCSBench.from_config(effects=["pump_dead_zone"]), 6.0e6)
    y = np.mean(states[-1000:], axis=0)
    across = (y[7] - y[10]) / 1e5                     # [bar]
    from scipy.optimize import brentq
    speed_map = brentq(lambda n: maps.hold_pressure_bar(n) - across, 0.1, 47.0) * maps.RPM
    c_l = hand_leakage()
    laminar_b = c_l * (y[10] - y[11])                 # port B's own small leak to the case
    cylinder = RAW["cylinder_internal_leakage_m3_s_pa"] * (y[8] - y[9])
    # the map is read against the pressure across the pump; port A's laminar leak is to the case
    d = RAW["displacement_m3_per_rev"] / (2 * math.pi)
    expected = speed_map + (cylinder + laminar_b + c_l * (y[7] - y[11]) - c_l * (y[7] - y[10])) / d
    assert y[0] == pytest.approx(expected, rel=0.01)
    assert y[0] > 1.5 * np.mean(hold(ESPCSBench.from_config(effects=[]), 6.0e6)[1][-1000:], axis=0)[0]


def test_a_non_finite_speed_set_point_turns_the_torque_off():
    plant = ESPCSPlant(ESPCSBench.from_config(effects=[]))
    plant.step(np.array([50.0, 1.0]), 1e-3)
    plant.step(np.array([math.nan, 1.0]), 1e-3)
    assert plant.state[3] == 0.0 and np.all(np.isfinite(plant.sensors()))


@pytest.mark.parametrize("key,value,match", [("pole_pairs", -4, "positive"), ("bulk_modulus_pa", "oil", "number"),
                                             ("annulus_area_m2", 4e-3, "below piston_area")])
def test_a_wrong_bench_file_is_refused_naming_the_key(key, value, match):
    raw = dict(RAW, **{key: value})
    with pytest.raises(ValueError, match=match):
        ESPCSBench.from_mapping(raw, "bad.yaml")


def test_the_model_step_reads_every_parameter_by_its_position():
    assert len(model.PARAMETERS) == 47 and model.P["substep_s"] == 39
    assert set(model.EFFECTS) == {"pump_dead_zone", "flow_envelope", "cylinder_friction", "speed_fluctuation",
                                  "precharge_error", "pump_leakage"}


def test_a_measured_leakage_coefficient_stands_in_for_the_gaps_sum():
    bench = ESPCSBench.from_mapping(dict(RAW, pump_leakage_coefficient_m3_s_pa=2.5e-13), "measured.yaml")
    assert bench.physics["pump_leakage_coefficient_m3_s_pa"] == 2.5e-13
    assert bench.gaps["total"] == pytest.approx(hand_leakage(), rel=1e-12)
