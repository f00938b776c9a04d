"""Seed 002's drive train (issue 28): two EP units and the coupling volume (16)-(18),
checked against physics: the energy balance across the train, the secondary's torque and
flow on each side of zero displacement, its EP map on both sides, the vehicle's kinetic
energy, the reduced model against the detailed one on a drive cycle, the compiled solver
against Radau. (Most with the secondary's speed an input, as in the paper: with_vehicle(False).)"""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from hydraulics_sim.plants.drive_train import model
from hydraulics_sim.plants.drive_train.layout import INPUTS, N_STATES, SECONDARY, S, U
from hydraulics_sim.plants.drive_train.scenarios import drive_cycle
from hydraulics_sim.plants.drive_train.train import DriveTrain, reference_simulate, simulate
from hydraulics_sim.plants.ep_bench import model as unit

NRMSE = lambda a, b: float(np.sqrt(np.mean((a - b) ** 2)) / (a.max() - a.min()))  # noqa: E731


def held(n: int, **values: float) -> np.ndarray:
    u = np.zeros((n, len(INPUTS)))
    u[:, U["enable"]] = 1.0
    for name, value in values.items():
        u[:, U[name]] = value
    return u


def with_effects(train: DriveTrain, effects: list[str]) -> DriveTrain:
    return dataclasses.replace(train, primary=train.primary.with_effects(effects),
                               secondary=train.secondary.with_effects(effects))


def test_engine_power_is_output_power_plus_the_modelled_losses_at_steady_state():
    """Engine torque 100 N m, the secondary motoring at 150 rad/s: at steady state the
    engine's power i0 T_i omega_c1 equals the power the secondary gives the vehicle plus
    the torque losses (6) of both units and the flows lost to the low side (leakage (9),
    the EP valves' supply flows (10)) times the pressure difference, which is what (16)
    and (18) conserve (without the valve dead band, so that the plates settle in 3 s)."""
    train = with_effects(DriveTrain.from_config().with_vehicle(False), ["volumetric_loss", "torque_loss"])
    r = simulate(train, held(3000, valve_voltage_1=8.0, valve_voltage_2=-5.0, engine_torque_request=100.0,
                             secondary_shaft_speed=150.0), y0=train.initial_state(150.0))
    end = slice(-100, None)
    speed = r["primary_shaft_speed"]
    assert abs(speed[-1] - speed[-101]) < 1e-3 * speed[-1], speed[[-101, -1]]   # settled
    p_e, p_out = r["engine_power"][-1], -r["secondary_power"][-1]
    losses = r["torque_loss_power"][-1] + r["flow_loss_power"][-1]
    assert 5e3 < p_out < p_e and losses > 0.1 * p_e, (p_e, p_out, losses)   # a real drive: 60-90 % efficient
    assert abs(p_e - p_out - losses) < 1e-3 * p_e, (p_e, p_out, losses)
    # and the torque on the engine shaft is the primary's: omega_c1 steady means i0 T_i = T_1
    assert np.allclose(r["engine_torque"][end], r["primary_torque"][end], rtol=1e-3)
    assert r["relief_flow"][-1] == 0.0 and 1.0e7 < r["high_pressure"][-1] < 3.0e7


def test_the_secondary_pumps_on_one_side_of_zero_and_motors_on_the_other():
    """At 200 bar and 150 rad/s: a positive swash angle takes torque from the shaft and
    delivers flow into the high side (braking the vehicle), a negative one gives torque
    (after its losses) and draws flow (driving); at zero only the losses remain: a
    positive torque (6) and a flow out of the high side (leakage)."""
    train = DriveTrain.from_config().with_vehicle(False)
    p = train.parameter_vector()
    out, scratch = np.empty(model.N_OUTPUTS), np.empty(N_STATES)
    u = held(1, secondary_shaft_speed=150.0)[0]
    y = train.initial_state(150.0)
    y[S["high_pressure"]] = 2.0e7
    figures = {}
    for phi in (0.15, 0.0, -0.15):
        y[SECONDARY + unit.Y_SWASH_ANGLE] = phi
        model.outputs(y, u, p, out, scratch)
        figures[phi] = (out[model.OUTPUTS.index("secondary_torque")], out[model.OUTPUTS.index("pump_flow_2")])
    ideal = 2 * 9 * 0.035 * 2.27e-4 * math.tan(0.15) / (2 * math.pi) * (2.0e7 - 2.0e6)   # V_p dp / 2 pi [N m]
    # pumping takes more than the ideal torque, motoring gives less (the loss opposes the
    # shaft on both sides), each within the bench file's ~87-95 % mechanical efficiency
    assert ideal < figures[0.15][0] < 1.2 * ideal and figures[0.15][1] > 0, figures
    assert -ideal < figures[-0.15][0] < -0.8 * ideal and figures[-0.15][1] < 0, figures
    assert 0 < figures[0.0][0] < 0.2 * ideal and figures[0.0][1] < 0, figures
    assert figures[0.15][0] - ideal == pytest.approx(ideal + figures[-0.15][0], rel=1e-9)   # the same loss (6)


def test_the_secondarys_ep_map_holds_on_both_sides_of_zero():
    """The EP map (14), (15) with the linear magnet: at equilibrium the feedback spring
    balances the magnet, sin(phi) = k_m (u / R) / (k_fb r_fb), for a positive and a
    negative current alike (a bipolar valve: the secondary swivels across zero)."""
    train = with_effects(DriveTrain.from_config().with_vehicle(False), ["volumetric_loss", "torque_loss"])
    physics = train.secondary.physics
    angles = {}
    for volts in (5.0, -5.0):
        r = simulate(train, held(1500, valve_voltage_1=8.0, valve_voltage_2=volts, engine_torque_request=60.0,
                                 secondary_shaft_speed=150.0), y0=train.initial_state(150.0))
        angles[volts] = r["swash_angle_2"][-1]
    expected = math.asin(physics["magnet_force_gain"] * 5.0 / physics["coil_resistance"]
                         / (physics["feedback_spring_rate"] * physics["feedback_radius"]))
    assert angles[5.0] == pytest.approx(expected, abs=2e-3), (angles, expected)
    assert angles[-5.0] == pytest.approx(-expected, abs=2e-3), (angles, expected)


def test_the_vehicle_gains_the_work_of_the_secondary_less_its_road_losses():
    """With the vehicle on (3.5 t, from 36 km/h) and the secondary motoring for 5 s, its
    kinetic energy rises by the work the secondary's shaft gives (-integral of T_2 omega_c2)
    less rolling (c_r m g) and air resistance (rho c_d A v^2 / 2) times the distance, each
    computed here from the recorded speed: within 0.5 % of that work."""
    train = with_effects(DriveTrain.from_config(), ["volumetric_loss", "torque_loss"])
    t = train.train
    lever = t["wheel_radius"] / t["axle_ratio"]
    start = 10.0 / lever   # 10 m/s
    r = simulate(train, held(5000, valve_voltage_1=9.0, valve_voltage_2=-6.0, engine_torque_request=150.0),
                 y0=train.initial_state(150.0, start))
    omega = np.concatenate(([start], r["secondary_shaft_speed"]))
    v = omega * lever
    assert v[-1] > v[0] + 0.5, v[[0, -1]]   # it accelerated (a 45 cm^3 unit on 3.5 t: ~0.2 m/s^2)
    power = np.concatenate(([r["secondary_power"][0]], r["secondary_power"]))   # T_2 omega_c2, < 0 driving
    road = t["rolling_resistance"] * t["vehicle_mass"] * 9.81 + 0.5 * t["air_density"] * t["drag_area"] * v ** 2
    trapz = lambda f: float(np.sum(0.5 * (f[1:] + f[:-1])) * r.dt)   # noqa: E731
    work, losses = -trapz(power), trapz(road * v)
    gained = 0.5 * t["vehicle_mass"] * (v[-1] ** 2 - v[0] ** 2)
    assert work > 0 and gained == pytest.approx(work - losses, rel=5e-3 * work / (work - losses)), \
        (gained, work, losses)


SIGNALS = ("high_pressure", "primary_shaft_speed", "swash_angle_1", "swash_angle_2", "secondary_torque")


def test_the_reduced_model_follows_the_detailed_one_on_a_drive_cycle():
    """The open-loop drive cycle (accelerate with the secondary motoring, cruise, brake
    with it pumping, roll; 10 s): the reduced model (seed 002 sec. 3, both units) within
    2 % NRMSE of the detailed one on the high pressure, the engine speed, both swash
    angles and the secondary's torque (measured: 0.88, 1.12, 0.27, 0.64, 0.61 %)."""
    u = drive_cycle()
    runs = {}
    for kind in ("detailed", "reduced"):
        train = DriveTrain.from_config(model=kind).with_vehicle(False)
        runs[kind] = simulate(train, u, y0=train.initial_state(100.0))
    d, r = runs["detailed"], runs["reduced"]
    assert d["swash_angle_2"].min() < -0.1 and d["swash_angle_2"].max() > 0.1   # both sides of zero
    for name in SIGNALS:
        assert NRMSE(d[name], r[name]) < 0.02, (name, NRMSE(d[name], r[name]))


@pytest.mark.slow
def test_the_compiled_solver_agrees_with_radau():
    """The compiled Rosenbrock-W solver against Radau (rtol 1e-6, the stops as events) on
    the first 4 s of the drive cycle (idle, the acceleration, cruise), detailed model:
    within 0.1 % NRMSE on every signal (measured on the whole cycle against Radau at
    1e-4: at most 0.006 %)."""
    u = drive_cycle()[:4000]
    train = DriveTrain.from_config().with_vehicle(False)
    fast = simulate(train, u, y0=train.initial_state(100.0))
    ref = reference_simulate(train, u, y0=train.initial_state(100.0))
    for name in SIGNALS:
        assert NRMSE(ref[name], fast[name]) < 1e-3, (name, NRMSE(ref[name], fast[name]))


def test_a_drive_train_file_with_impossible_values_is_refused(tmp_path):
    """A negative coupling volume, a missing value, an unknown one: named, not simulated."""
    from hydraulics_hil.paths import ConfigError, load_yaml
    import yaml

    raw = load_yaml("drive_train/train.yaml")
    for change, expect in (({"coupling_volume": -1e-3}, "coupling_volume = -0.001"),
                           ({"gear_ratio": None}, "missing ['gear_ratio']"),
                           ({"boost": 1.0}, "unknown ['boost']")):
        bad = {**raw, "train": {k: v for k, v in {**raw["train"], **change}.items() if v is not None}}
        path = tmp_path / "train.yaml"
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(ConfigError, match=re.escape(expect)):
            DriveTrain.from_config(path)



def test_a_drive_train_file_names_effects_per_unit():
    """Top-level effects and enabled_effects with a unit's name (as the blinded benchmark
    writes a rig case) go to that unit only; names without one go to both units; a unit's
    own list replaces its bench file's."""
    from hydraulics_hil.paths import load_yaml

    raw = load_yaml("drive_train/train.yaml")
    scoped = {**raw, "effects": {"secondary.spool_friction": {"secondary.spool_static_friction": 12.0,
                                                               "secondary.spool_coulomb_friction": 8.0}},
              "enabled_effects": ["secondary.spool_friction"]}
    train = DriveTrain.from_mapping(scoped)
    assert train.primary.enabled == () and train.secondary.enabled == ("spool_friction",)
    assert train.secondary.effect_values("spool_friction")["spool_static_friction"] == 12.0
    assert train.primary.effect_values("spool_friction")["spool_static_friction"] == 0.0   # off: neutral
    both = DriveTrain.from_mapping({**raw, "enabled_effects": ["torque_loss"]})
    assert both.primary.enabled == both.secondary.enabled == ("torque_loss",)
    own = DriveTrain.from_mapping({**raw, "primary": {**raw["primary"], "enabled_effects": ["swash_friction"]}})
    assert own.primary.enabled == ("swash_friction",) and "swash_friction" not in own.secondary.enabled
