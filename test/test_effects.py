"""Each unmodelled effect moves the bench the way the physics says it must."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_sim.plants.ep_bench import scenarios
from hydraulics_sim.plants.ep_bench.bench import Bench, inputs_from
from hydraulics_sim.plants.ep_bench.effects import BOX_MULLER_MIN_DRAWS, EFFECTS, Effect, register_effect, standard_normal
from hydraulics_sim.plants.ep_bench.bench import sensor_model
from hydraulics_sim.plants.ep_bench.layout import S

SPEED = scenarios.NOMINAL_SPEED


@pytest.fixture(scope="module")
def nominal():
    return Bench.from_config(effects=[])


def hold(voltage=8.0, opening=0.5, seconds=1.5, direction=0.0):
    n = int(seconds / 1e-3)
    return inputs_from({"valve_voltage": voltage, "drive_speed_setpoint": SPEED, "load_valve_opening": opening,
                        "directional_valve": direction}, n)


def test_volumetric_loss_costs_more_flow_at_high_pressure(nominal):
    leaky = nominal.with_effects(["volumetric_loss"])
    deficits = []
    for opening in (0.9, 0.35):  # low and high line pressure at the same displacement command
        a, b = nominal.simulate(hold(opening=opening)), leaky.simulate(hold(opening=opening))
        deficits.append((a["pump_flow"][-1] - b["pump_flow"][-1], b["pump_pressure"][-1]))
    (low_loss, low_p), (high_loss, high_p) = deficits
    assert high_p > 2 * low_p
    assert 0 < low_loss < high_loss
    # the loss is the configured polynomial q_l = c_p p + c_pw p omega at the operating point
    c = leaky.effect_values("volumetric_loss")
    expected = c["leak_p"] * high_p + c["leak_pw"] * high_p * SPEED
    assert high_loss == pytest.approx(expected, rel=0.1)


def test_turbulent_leakage_grows_with_the_root_of_the_pressure(nominal):
    """The gap flow the polynomial lacks: q = c_t sqrt(p) (orifice law), so the flow lost at
    two line pressures goes as the root of their ratio, not as the ratio itself."""
    c_t = 8.2e-9   # m^3/(s Pa^0.5): 45 cm^3/s at 300 bar, as the laminar 1.5e-12 m^3/(s Pa)
    leaky = nominal.with_effects(["volumetric_loss"], leak_p=0.0, leak_pw=0.0, leak_turbulent=c_t)
    lost = []
    for opening in (0.9, 0.35):
        a, b = nominal.simulate(hold(opening=opening)), leaky.simulate(hold(opening=opening))
        lost.append((a["pump_flow"][-1] - b["pump_flow"][-1], b["pump_pressure"][-1]))
    (low_loss, low_p), (high_loss, high_p) = lost
    assert high_p > 2 * low_p
    assert high_loss == pytest.approx(c_t * math.sqrt(high_p), rel=0.1)
    assert high_loss / low_loss == pytest.approx(math.sqrt(high_p / low_p), rel=0.1)


@pytest.mark.parametrize("exponent", [1.0, 2.0])
def test_a_stribeck_exponent_in_the_bench_file_shapes_the_spool_friction(exponent):
    """Stribeck curve F = F_c + (F_s - F_c) exp(-(c w^2)^(delta/2)) (delta = 2: seed 002 (12b);
    1: Tustin). Set under the effect's entry of a bench file, the exponent is in force."""
    from hydraulics_hil.paths import ConfigError, load_yaml
    from hydraulics_sim.plants.ep_bench import model
    raw = load_yaml("ep_bench/bench.yaml")
    raw["effects"]["spool_friction"]["spool_stribeck_exponent"] = exponent
    bench = Bench.from_mapping(raw, effects=["spool_friction"])
    assert bench.shape["spool_stribeck_exponent"] == exponent
    p = bench.parameter_vector()
    f = raw["effects"]["spool_friction"]
    k_s, k_c, c = f["spool_static_friction"], f["spool_coulomb_friction"], f["spool_stribeck_coefficient"]
    for c_w2 in (0.25, 1.0, 4.0):    # (c w^2): below, at and above the Stribeck velocity 1/sqrt(c)
        w = math.sqrt(c_w2 / c)        # m/s, far above the sign's regularisation (tanh = 1)
        friction = (model.spool_forces(0.0, w, 0.0, 0.0, 0.0, p, False)
                    - model.spool_forces(0.0, w, 0.0, 0.0, 0.0, p, True))
        assert friction == pytest.approx(k_c + (k_s - k_c) * math.exp(-c_w2 ** (exponent / 2)), rel=1e-9)
    raw["effects"]["spool_friction"]["spool_stribeck_exponent"] = 0.0
    with pytest.raises(ConfigError, match="must be > 0"):
        Bench.from_mapping(raw, effects=["spool_friction"])


def test_torque_loss_adds_the_polynomial_to_the_shaft_torque(nominal):
    lossy = nominal.with_effects(["torque_loss"])
    a, b = nominal.simulate(hold()), lossy.simulate(hold())
    c = lossy.effect_values("torque_loss")
    p_h, omega = b["pump_pressure"][-1], b["drive_speed"][-1]
    expected = c["torque_loss_0"] + c["torque_loss_w"] * omega + c["torque_loss_p"] * p_h
    assert b["drive_torque"][-1] - a["drive_torque"][-1] == pytest.approx(expected, rel=0.01)


def test_feedback_offset_shifts_the_ep_map_by_f0(nominal):
    """Seed 002 (15): c_fb r_fb sin(phi) = k_m i - F_0, so F_0 lowers phi at a given current."""
    offset = nominal.with_effects(["feedback_offset"])
    f0 = offset.effect_values("feedback_offset")["feedback_offset_force"]
    a, b = nominal.simulate(hold(voltage=7.0)), offset.simulate(hold(voltage=7.0))
    k = nominal.physics["feedback_spring_rate"] * nominal.physics["feedback_radius"]
    shift = math.asin(math.sin(a["swash_angle"][-1]) - f0 / k) - a["swash_angle"][-1]
    assert b["swash_angle"][-1] - a["swash_angle"][-1] == pytest.approx(shift, rel=0.05)


def test_dead_band_delays_the_response_to_a_small_step(nominal):
    t = np.arange(1500) * 1e-3
    u = inputs_from({"valve_voltage": np.where(t < 1.0, 6.0, 6.4), "drive_speed_setpoint": SPEED,
                     "load_valve_opening": 0.4}, t.size)

    def t50(result):
        a = result["displacement_ratio"]
        start, end = a[999], a[-1]
        return np.argmax((a[1000:] - start) >= 0.5 * (end - start))

    assert t50(nominal.with_effects(["valve_deadband"]).simulate(u)) > t50(nominal.simulate(u)) + 2


def test_entrained_air_softens_the_line(nominal):
    """Closing the load valve: pressure rises as beta_e/V * Q, slower with air in the oil."""
    t = np.arange(600) * 1e-3
    u = inputs_from({"valve_voltage": 8.0, "drive_speed_setpoint": SPEED,
                     "load_valve_opening": np.where(t < 0.4, 0.8, 0.0)}, t.size)
    a, b = nominal.simulate(u), nominal.with_effects(["entrained_air"]).simulate(u)
    rise_a = a["pump_pressure"][410] - a["pump_pressure"][400]
    rise_b = b["pump_pressure"][410] - b["pump_pressure"][400]
    assert 0 < rise_b < 0.9 * rise_a


def test_flow_forces_slow_the_full_stroke(nominal):
    """The jet force (seed 002 (13)) acts against the spool's opening: the full stroke
    reaches 90 % later, the more so the stronger the force. The effect is small at the
    configured factor (Radau rtol 1e-8: 61.88 -> 62.06 ms, this solver 62.00 -> 62.13 ms),
    so the crossing time is interpolated between samples rather than counted in them."""
    u = scenarios.full_stroke(1.0)

    def t90(result):
        a = result["displacement_ratio"]
        target = a[300] + 0.9 * (a[640] - a[300])
        k = 300 + int(np.argmax(a[300:] >= target))
        return k - 1 + (target - a[k - 1]) / (a[k] - a[k - 1])   # [ms]

    off = t90(nominal.simulate(u))
    on = t90(nominal.with_effects(["flow_forces"]).simulate(u))
    double = t90(nominal.with_effects(["flow_forces"], flow_force_factor=2.0).simulate(u))
    assert off < on < double and double - off > 0.5, (off, on, double)


def test_cylinder_friction_and_leakage_slow_the_rod(nominal):
    u = hold(voltage=9.0, opening=0.2, seconds=1.0, direction=0.5)
    x0 = nominal.simulate(u)["cylinder_position"][-1]
    assert x0 > 0.01
    for name in ("cylinder_friction", "cylinder_leakage"):
        assert nominal.with_effects([name]).simulate(u)["cylinder_position"][-1] < x0 - 1e-4, name


def test_drive_speed_ripple_appears_at_its_order(nominal):
    rippled = nominal.with_effects(["drive_speed_ripple"], speed_ripple_amplitude=0.05)
    speed = rippled.simulate(hold(seconds=2.0))["drive_speed"][1000:]
    spectrum = np.abs(np.fft.rfft(speed - speed.mean()))
    freq = np.fft.rfftfreq(speed.size, 1e-3)
    expected = rippled.shape["speed_ripple_order"] * SPEED / (2 * math.pi)  # 9 per rev at 25 Hz = 225 Hz
    assert abs(freq[np.argmax(spectrum)] - expected) < 3.0   # 1 Hz bins; the ripple slows the mean revolution by sqrt(1 - a^2)
    # the ripple is on the shaft speed itself: amplitude a * omega (not filtered by the drive's lag)
    amplitude = 2.0 * np.abs(np.fft.rfft((speed - speed.mean()) * np.hanning(speed.size))).max() / np.hanning(speed.size).sum()
    assert amplitude == pytest.approx(0.05 * SPEED, rel=0.1)
    assert np.ptp(nominal.simulate(hold(seconds=2.0))["drive_speed"][1000:]) < 1e-6


def test_sensor_effects(nominal):
    r = nominal.simulate(hold(seconds=0.5))
    dt = 1e-3
    clean = sensor_model({}, dt).measure(r.outputs)
    delayed = sensor_model({"sensor_delay": {"delay_s": 0.005}}, dt).measure(r.outputs)
    assert np.array_equal(delayed[5:], clean[:-5])  # shifted by exactly the delay
    noisy = sensor_model({"sensor_noise": {"relative_std": 0.001}}, dt, seed=3)
    residual = noisy.measure(r.outputs) - clean
    i_p = noisy.names.index("pump_pressure")
    span = noisy.ranges[i_p, 1] - noisy.ranges[i_p, 0]
    assert np.std(residual[:, i_p]) == pytest.approx(0.001 * span, rel=0.1)
    quantised = sensor_model({"sensor_quantisation": {"bits": 10}}, dt).measure(r.outputs)
    lsb = span / 1023
    steps = (quantised[:, i_p] - noisy.ranges[i_p, 0]) / lsb
    assert np.allclose(steps, np.round(steps)) and np.max(np.abs(quantised - clean)[:, i_p]) <= lsb / 2 + 1e-6
    # streaming gives the same as the whole-run chain
    stream = sensor_model({"sensor_delay": {"delay_s": 0.005}}, dt)
    assert np.array_equal(np.array([stream.sample(row) for row in r.outputs]), delayed)


@pytest.mark.parametrize("size", [200_001, 400])   # the Box-Muller path (odd size) and numpy's ziggurat
def test_sensor_noise_draws_are_standard_normal(size):
    """Moments and tails of N(0, 1) within a few standard errors, and no correlation between
    neighbours or between the cos and sin halves of the Box-Muller pairs."""
    assert (size >= BOX_MULLER_MIN_DRAWS) == (size > 1000)
    z = np.asarray(standard_normal(np.random.default_rng(7), size), dtype=float)
    assert z.shape == (size,) and np.all(np.isfinite(z))
    n = z.size
    assert abs(z.mean()) < 5 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 5 * math.sqrt(0.5 / n)
    kurtosis = np.mean((z - z.mean()) ** 4) / z.var() ** 2
    assert abs(kurtosis - 3.0) < 5 * math.sqrt(24 / n)
    tail = np.mean(np.abs(z) > 1.959964)   # 5 % two-sided
    assert abs(tail - 0.05) < 5 * math.sqrt(0.05 * 0.95 / n)
    half = n // 2
    for a, b in ((z[:-1], z[1:]), (z[:half], z[half:2 * half])):
        assert abs(np.corrcoef(a, b)[0, 1]) < 5 / math.sqrt(a.size)


def test_saturation_keeps_a_missing_reading_missing(nominal):
    """A NaN from the plant stays NaN through the sensor chain (it must not read as a plausible
    value at a range limit); out-of-range values go to the range."""
    outputs = nominal.simulate(hold(seconds=0.01)).outputs.copy()
    sensors = sensor_model({"sensor_quantisation": {"bits": 12}, "sensor_noise": {"relative_std": 0.001}}, 1e-3)
    i_p = sensors.names.index("pump_pressure")
    column = int(sensors.columns[i_p])
    outputs[3, column] = np.nan
    outputs[4, column] = 1e12
    measured = sensors.measure(outputs)
    assert np.isnan(measured[3, i_p]) and np.isfinite(np.delete(measured[:, i_p], 3)).all()
    assert measured[4, i_p] == sensors.ranges[i_p, 1]
    with pytest.raises(ValueError, match="plant outputs must be"):
        sensors.measure(outputs[:, :5])   # too few columns: an error, not a read past the row


def test_a_user_effect_is_one_registered_class(nominal):
    @register_effect
    class WornValve(Effect):
        name = "worn_valve_test"
        enters = "control valve: leak and overlap together"
        source = "test"
        parameters = {"valve_overlap": 0.0, "valve_leak_area": 0.0}

    try:
        bench = nominal.with_effects(["worn_valve_test"], valve_overlap=1e-4, valve_leak_area=3e-9)
        from hydraulics_sim.plants.ep_bench.layout import P
        assert bench.parameter_vector()[P["valve_overlap"]] == 1e-4
        u = hold(seconds=0.3)
        assert not np.array_equal(bench.simulate(u).outputs, nominal.simulate(u).outputs)
        # switched off, it does not write its neutral values over the effect it shares slots with
        deadband = nominal.with_effects(["valve_deadband"])
        assert deadband.parameter_vector()[P["valve_overlap"]] == deadband.effect_values("valve_deadband")["valve_overlap"] > 0
        with pytest.raises(ValueError, match="not model parameters"):
            register_effect(type("Bad", (Effect,), {"name": "bad", "enters": "", "source": "",
                                                    "parameters": {"no_such_slot": 0.0}}))
    finally:
        EFFECTS.pop("worn_valve_test", None)


def _candidates(nominal):
    from hydraulics_sim.diagnosis.candidates import effect_candidates
    from hydraulics_sim.plants.ep_bench.diagnosis import EPBenchDiagnosis
    return {c.name: c for c in effect_candidates(EPBenchDiagnosis(nominal))[0]}


def test_each_effects_shape_starts_inside_its_bounds_and_keeps_the_bench_files_values(nominal):
    """Every shape an effect declares has physical bounds that hold the bench file's shape,
    and the bench file's shape gives back the bench file's parameters exactly."""
    shaped = [c for c in _candidates(nominal).values() if c.shapes]
    assert {c.name for c in shaped} >= {"spool_friction", "cylinder_friction", "volumetric_loss", "entrained_air"}
    for c in shaped:
        for key, sh in c.shapes.items():
            assert sh.low <= c.shape[key] <= sh.high, (c.name, key)
        again = c.with_shape(c.shape)
        assert again.reference == pytest.approx(c.reference, rel=1e-12, abs=0.0), c.name
        for slot, value in again.fixed.items():
            assert value == nominal.parameter_vector()[c.index[slot]], (c.name, slot)


def test_a_friction_shape_is_the_stribeck_curve_with_that_ratio_width_and_exponent(nominal):
    """Spool friction with static/Coulomb 2.2, a Stribeck coefficient x3 and Tustin's
    exponent 1: the force is F_c + (2.2 F_c - F_c) exp(-(3 c w^2)^(1/2)) (seed 002 (12b) with
    that curve) at the fitted size; the Coulomb force (the size) is the bench file's x the scale."""
    from hydraulics_sim.plants.ep_bench import model
    c = _candidates(nominal)["spool_friction"].with_shape(
        {"static_to_coulomb": 2.2, "stribeck_factor": 3.0, "stribeck_exponent": 1.0})
    p = nominal.parameter_vector()
    c.apply(p, 0.5)
    f = nominal.effect_settings["spool_friction"]
    k_c, coefficient = 0.5 * f["spool_coulomb_friction"], 0.5 * 3.0 * f["spool_stribeck_coefficient"]
    for c_w2 in (0.25, 1.0, 4.0):
        w = math.sqrt(c_w2 / coefficient)
        friction = model.spool_forces(0.0, w, 0.0, 0.0, 0.0, p, False) - model.spool_forces(0.0, w, 0.0, 0.0, 0.0, p, True)
        assert friction == pytest.approx(k_c + (2.2 * k_c - k_c) * math.exp(-math.sqrt(c_w2)), rel=1e-9)


def test_a_leakage_split_keeps_the_flow_at_its_reference_point_and_follows_the_root_law_below(nominal):
    """Laminar share 0.4: at 200 bar and 1500 rpm the pump loses what the bench file's
    laminar leakage loses there; at 50 bar the turbulent 60 % goes as sqrt(50/200) = 0.5 of
    its flow, the laminar 40 % as 50/200 (seed 002 (9) plus the orifice law (8))."""
    from hydraulics_sim.plants.ep_bench import model
    lam = _candidates(nominal)["volumetric_loss"]
    split = lam.with_shape({"laminar_share": 0.4})
    w = 157.08
    flows = {}
    for name, c in (("laminar", lam), ("split", split)):
        p = nominal.parameter_vector()
        c.apply(p, 1.0)
        flows[name] = [model.pump_leakage(pressure, w, p) for pressure in (2.0e7, 5.0e6)]
    assert flows["split"][0] == pytest.approx(flows["laminar"][0], rel=1e-3)
    expected = flows["laminar"][0] * (0.4 * flows["laminar"][1] / flows["laminar"][0] + 0.6 * 0.5)
    assert flows["split"][1] == pytest.approx(expected, rel=1e-3)


def _lugre(stiffness: float, damping: float) -> Bench:
    """The bench file's cylinder friction as LuGre's dynamic law (bristles of this stiffness)."""
    from hydraulics_hil.paths import load_yaml
    raw = load_yaml("ep_bench/bench.yaml")
    raw["effects"]["cylinder_friction"].update(cylinder_bristle_stiffness=stiffness, cylinder_bristle_damping=damping)
    return Bench.from_mapping(raw, effects=["cylinder_friction"])


def test_lugre_cylinder_friction_slides_on_the_stribeck_map_and_presliding_is_the_bristles_spring():
    """LuGre (Canudas de Wit et al., IEEE TAC 40(3) 1995, eqs (1)-(3)), integrated here with
    scipy from the model's dz/dt: in steady sliding z = g(v) sign(v) / sigma_0 and F = g(v)
    sign(v) + b v, the static Stribeck map (their (4)); from rest, a displacement x far below
    F_c / sigma_0 deflects the bristles as a spring, F - (sigma_1 + b) v = sigma_0 x."""
    from scipy.integrate import solve_ivp
    from hydraulics_hil.paths import ConfigError, load_yaml
    from hydraulics_sim.plants.ep_bench import model
    sigma_0, sigma_1 = 1.0e7, 1.0e4       # N/m (F_c / sigma_0 = 30 um), N s/m
    bench = _lugre(sigma_0, sigma_1)
    p = bench.parameter_vector()
    f = bench.effect_values("cylinder_friction")
    f_c, f_s = f["cylinder_coulomb_friction"], f["cylinder_static_friction"]
    v_s, b = bench.shape["cylinder_stribeck_velocity"], bench.physics["cylinder_viscous_friction"]
    assert bench.shape["cylinder_stribeck_exponent"] == 2.0
    for v in (0.3 * v_s, v_s, 3.0 * v_s, -v_s):
        sol = solve_ivp(lambda _t, z: [model.cylinder_friction(v, z[0], p)[1]], (0.0, 2.0), [0.0],
                        method="LSODA", rtol=1e-11, atol=1e-15)
        z = sol.y[0, -1]
        g = f_c + (f_s - f_c) * math.exp(-(v / v_s) ** 2)
        assert z == pytest.approx(math.copysign(g, v) / sigma_0, rel=1e-6)
        assert model.cylinder_friction(v, z, p)[0] == pytest.approx(math.copysign(g, v) + b * v, rel=1e-6)
    v = 1.0e-3                            # m/s, for 1 ms: x = 1 um, 3 % of the bristles' reach
    sol = solve_ivp(lambda _t, z: [model.cylinder_friction(v, z[0], p)[1]], (0.0, 1.0e-3), [0.0],
                    method="LSODA", rtol=1e-11, atol=1e-16)
    force = model.cylinder_friction(v, sol.y[0, -1], p)[0]
    assert force - (sigma_1 + b) * v == pytest.approx(sigma_0 * v * 1.0e-3, rel=0.03)
    # at rest nothing creeps: the bristles hold their deflection (the static map's tanh creeps)
    assert model.cylinder_friction(0.0, 2.0e-5, p) == (pytest.approx(sigma_0 * 2.0e-5), 0.0)
    raw = load_yaml("ep_bench/bench.yaml")
    raw["effects"]["cylinder_friction"]["cylinder_bristle_stiffness"] = -1.0
    with pytest.raises(ConfigError, match="cylinder_bristle_stiffness"):
        Bench.from_mapping(raw, effects=["cylinder_friction"])


def test_a_lugre_cylinder_moves_as_its_static_map_once_sliding(nominal):
    """Through the bench: the rod's travel under LuGre friction is the static map's once
    it slides (the same steady force, above): of what friction costs the travel, the law
    changes less than 5 %. Its bristles stay within F_s / sigma_0 of rest; under the static
    map the bristle state is never touched."""
    u = hold(voltage=9.0, opening=0.2, seconds=1.0, direction=0.5)
    static = nominal.with_effects(["cylinder_friction"])
    sigma_0 = 1.0e7
    lugre = _lugre(sigma_0, 0.3 * 2.0 * math.sqrt(sigma_0 * nominal.physics["load_mass"]))
    a, b = static.simulate(u), lugre.simulate(u)
    z = S["cylinder_bristle_deflection"]
    assert np.all(a.states[:, z] == 0.0)
    f_s = static.effect_values("cylinder_friction")["cylinder_static_friction"]
    assert 0.0 < np.abs(b.states[:, z]).max() <= f_s / sigma_0
    def travel(result):
        return result["cylinder_position"][-1] - result["cylinder_position"][0]
    # what friction costs the rod (0.7 mm of 181 mm here), and what the law changes of it
    cost = travel(nominal.simulate(u)) - travel(a)
    assert travel(a) > 0.01 and cost > 1e-4
    assert abs(travel(b) - travel(a)) < 0.05 * cost
