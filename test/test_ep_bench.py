"""The EP pump bench (seed 002 unit, seed 000/001 bench parts) against physics:
conservation, the EP map (15), limit stops, power, reduced vs detailed model,
and the solver against solve_ivp."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from hydraulics_sim.plants.ep_bench import scenarios
from hydraulics_sim.plants.ep_bench.bench import Bench, inputs_from, reference_simulate, simulate_batch
from hydraulics_sim.plants.ep_bench.effects import EFFECTS
from hydraulics_sim.plants.ep_bench.layout import STATES

DT = 1e-3


@pytest.fixture(scope="module")
def nominal():
    """The reference bench with every effect neutral."""
    return Bench.from_config(effects=[])


def ep_map_alpha(bench: Bench, current: np.ndarray, offset: float = 0.0) -> np.ndarray:
    """Seed 002 (15): c_fb r_fb sin(phi) + F_0 = F_m(i) = k_m i, solved for alpha."""
    p = bench.physics
    s = (p["magnet_force_gain"] * current - offset) / (p["feedback_spring_rate"] * p["feedback_radius"])
    phi = np.arcsin(np.clip(s, -1, 1))
    return np.tan(phi) / math.tan(p["swash_max_angle"])


def branches(result, low=0.03, high=0.97, bins=40):
    """Mean alpha per current bin on the rising and the falling half of a triangle sweep."""
    n = len(result["coil_current"])
    i, a = result["coil_current"], result["displacement_ratio"]
    edges = np.linspace(0.1, 1.1, bins + 1)
    up, down = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        rising = (np.arange(n) < n // 2) & (i >= lo) & (i < hi)
        falling = (np.arange(n) >= n // 2) & (i >= lo) & (i < hi)
        up.append(a[rising].mean() if rising.any() else np.nan)
        down.append(a[falling].mean() if falling.any() else np.nan)
    centres = 0.5 * (edges[:-1] + edges[1:])
    up, down = np.array(up), np.array(down)
    keep = np.isfinite(up) & np.isfinite(down) & (up > low) & (up < high) & (down > low) & (down < high)
    return centres[keep], up[keep], down[keep]


def test_line_volume_mass_balance(nominal):
    """Integrated net flow into the line equals V/beta * delta p (seed 002 (18)), within 0.5 %."""
    dt = 1e-4
    t = np.arange(int(1.5 / dt)) * dt
    u = inputs_from({"valve_voltage": np.where(t < 0.6, 6.0, 9.0),
                     "drive_speed_setpoint": scenarios.NOMINAL_SPEED,
                     "load_valve_opening": np.select([t < 0.4, t < 0.9], [0.45, 0.8], 0.55)}, t.size)
    r = nominal.simulate(u, dt=dt)
    p = r["pump_pressure"]
    assert p.max() < nominal.physics["relief_crack_pressure"]
    net = r["pump_flow"] - r["load_flow"]
    volume = np.sum(0.5 * (net[1:] + net[:-1])) * dt  # trapezoid over the output grid
    compressed = nominal.physics["line_volume"] / nominal.physics["bulk_modulus"] * (p[-1] - p[0])
    assert abs(p[-1] - p[0]) > 2e6
    assert volume == pytest.approx(compressed, rel=5e-3)


def test_ep_map_without_effects_matches_seed_equation_15(nominal):
    # below alpha ~ 0.2 the line pressure is too low for the self-supplied unit to pull the
    # plate under its spring's neutral angle: the map holds where the unit can control
    r = nominal.simulate(scenarios.slow_sweep(20.0, opening=0.3))
    current, up, down = branches(r, low=0.2)
    assert len(current) > 20
    assert np.max(np.abs(up - down)) < 0.01  # same map up and down, within 1 % of full stroke
    assert np.max(np.abs(up - ep_map_alpha(nominal, current))) < 0.01
    assert np.max(np.abs(down - ep_map_alpha(nominal, current))) < 0.01


def test_spool_friction_opens_a_hysteresis_loop_that_grows_with_the_force(nominal):
    widths = []
    for force in (0.0, 4.0, 8.0):
        bench = nominal.with_effects(["spool_friction"], spool_static_friction=1.5 * force,
                                     spool_coulomb_friction=force)
        _, up, down = branches(bench.simulate(scenarios.slow_sweep(20.0, opening=0.3)), low=0.2)
        widths.append(np.max(np.abs(down - up)))  # loop width (stick-slip makes the branches jump)
    assert widths[0] < 0.01  # without friction: only the lag of the 20 s sweep
    assert widths[1] > widths[0] + 0.01
    assert widths[2] > 1.5 * widths[1]


def nrmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.ptp(b))


def test_reduced_model_tracks_the_detailed_one():
    """Seed 002 sec. 4: the reduced model almost preserves the detailed model's accuracy."""
    detailed = Bench.from_config(model="detailed")
    reduced = Bench.from_config(model="reduced")
    slow = scenarios.slow_sweep(20.0, opening=0.5)
    fast = scenarios.full_stroke(1.0)
    a_slow = nrmse(reduced.simulate(slow)["displacement_ratio"], detailed.simulate(slow)["displacement_ratio"])
    a_fast = nrmse(reduced.simulate(fast)["displacement_ratio"], detailed.simulate(fast)["displacement_ratio"])
    assert a_slow <= 0.02, a_slow
    assert a_fast <= 0.06, a_fast


def test_limit_stops_hold_and_release():
    bench = Bench.from_config()
    r = bench.simulate(scenarios.mixed(2.0))
    alpha = r["displacement_ratio"]
    assert alpha.max() <= 1.0 and alpha.min() >= 0.0
    at_max = np.flatnonzero(alpha >= 1.0 - 1e-12)
    assert at_max.size > 50  # the 16 V phase drives the plate onto its stop and holds it there
    released = at_max[-1] + 1
    assert alpha[released + 100] < 0.9  # and it leaves the stop when the command drops
    spool = r["spool_position"]
    assert np.all(np.abs(spool) <= bench.physics["spool_max_stroke"])
    x = r["cylinder_position"]
    assert x.min() >= 0.0 and x.max() <= bench.physics["cylinder_stroke"]


def test_the_plate_leaves_its_stop_with_the_reference():
    """The mixed scenario holds the plate on its full-stroke stop (16 V) until 0.6 s and
    then drops the command to 6 V: the plate must leave the stop with the reference
    (Radau, rtol 1e-8). With the held rows of the Jacobian kept zeroed after the
    release, the stiff plate was integrated explicitly: 5.8 % of full stroke behind Radau
    20 ms later (solver._follow_holds puts the free-motion rows back)."""
    bench = Bench.from_config(effects=[])
    u = scenarios.mixed(2.0)[:700]
    alpha = bench.simulate(u)["displacement_ratio"]
    reference = reference_simulate(bench, u, rtol=1e-8)["displacement_ratio"]
    assert np.all(alpha[400:600] == 1.0) and np.all(reference[400:600] == 1.0)  # held on its stop
    assert u[599, 0] > u[600, 0]  # the command drops
    error = np.abs(alpha[600:700] - reference[600:700])
    assert reference[699] < 0.9 and error.max() <= 0.01, error.max()


def test_chamber_pressures_stop_at_the_cavitation_floor_and_leave_it():
    """A rod at speed stopped by closing the directional valve: the mass rebounds and
    draws a chamber empty. Oil cannot hold tension: the pressure stops at the cavitation
    pressure (gauge, about 0.1 bar absolute) instead of going further negative, and
    rises again when the rod comes back."""
    bench = Bench.from_config(effects=[])
    p_cav = bench.physics["cavitation_pressure"]
    assert -1.0e5 < p_cav < 0.0  # below atmospheric, above vacuum
    n = 1500
    valve = np.zeros(n)
    valve[100:600] = 1.0  # extend for 0.5 s, then closed centre
    r = bench.simulate(inputs_from({"valve_voltage": 14.0, "drive_speed_setpoint": 157.0,
                                    "directional_valve": valve}, n))
    chambers = np.stack([r["cylinder_pressure_a"], r["cylinder_pressure_b"], r["pump_pressure"],
                         r["control_pressure"]])
    assert chambers.min() >= p_cav
    on_floor = np.flatnonzero(r["cylinder_pressure_b"] <= p_cav + 5.0e3)  # within 0.05 bar
    assert on_floor.size > 0 and on_floor[0] > 600  # reached after the valve closed
    assert r["cylinder_pressure_b"][on_floor[-1] + 20] > 1.0e6  # and left again (> 10 bar)


def test_a_small_initial_difference_does_not_grow_through_cavitation(nominal):
    """The bench is dissipative: 5 kPa more in one chamber at the start must not grow into
    a different run, also where a closing valve makes the rod ring and a chamber cavitate
    (seed 11 closes the valve on the moving rod at 0.75 s). A hard pressure stop did
    that numerically (2 % of the range apart); Radau keeps the two runs 0.01 bar apart."""
    inputs = scenarios.identification(12.0, seed=11)
    a = nominal.simulate(inputs)
    y0 = nominal.initial_state()
    y0[[name for name, _unit in STATES].index("cylinder_pressure_a")] += 5.0e3
    b = nominal.simulate(inputs, y0=y0)
    assert a["cylinder_pressure_a"].min() < nominal.physics["cavitation_pressure"] + 0.1e5  # it cavitates
    for name in ("cylinder_pressure_a", "cylinder_pressure_b", "cylinder_position", "pump_pressure"):
        rms = np.sqrt(np.mean((a[name] - b[name]) ** 2))
        assert rms < 0.005 * np.ptp(a[name]), name


def test_hydraulic_power_never_exceeds_shaft_power():
    """Energy per 20 ms window: the pump cannot deliver more than the shaft puts in."""
    bench = Bench.from_config(effects=["volumetric_loss", "torque_loss", "flow_forces", "valve_deadband"])
    r = bench.simulate(scenarios.mixed(2.0))
    hydraulic = r["hydraulic_power"].reshape(-1, 20).sum(axis=1)
    shaft = r["shaft_power"].reshape(-1, 20).sum(axis=1)
    assert np.all(hydraulic <= shaft + 1e-9 * np.abs(shaft).max())
    assert shaft.max() > 1e4  # the run does real work (tens of kW)


@pytest.mark.parametrize("model,effects", [("detailed", None), ("detailed", "spool_friction"), ("detailed", "all"),
                                           ("reduced", None), ("reduced", "all")])
def test_fixed_step_solver_matches_solve_ivp_radau(model, effects):
    """Against Radau at rtol 1e-8: NRMSE <= 0.5 % on alpha, pump pressure and cylinder position
    (the reduced model's W-method keeps only its pressures implicit: solver.ACTIVE_REDUCED).
    Spool friction alone makes the plate stick and slip between 0.18 and 0.28 s of the
    scenario; with the default velocity tolerances the fixed-step run's stick-slip phases
    drifted from Radau's (2.8 % NRMSE alone, 0.37 % with all effects, which then changed
    chaotically with the tolerance; solver.FRICTION_VELOCITY_RESOLUTION)."""
    bench = Bench.from_config().with_model(model)
    if effects == "all":
        bench = bench.with_effects([name for name, cls in EFFECTS.items() if cls.kind == "model"])
    elif effects is not None:
        bench = bench.with_effects([effects])
    u = scenarios.mixed(0.5)
    fixed = bench.simulate(u)
    reference = reference_simulate(bench, u, rtol=1e-8)
    for name in ("displacement_ratio", "pump_pressure", "cylinder_position"):
        assert nrmse(fixed[name], reference[name]) <= 0.005, name


def test_the_reference_holds_a_plate_resting_on_its_stop_without_chattering(monkeypatch):
    """Every model effect on, mixed scenario 1.40-1.46 s: the plate comes to rest on its
    zero-displacement stop while its net torque crosses zero (a sliding contact). Radau
    integrated through the stop's hold/free switch with ~1e-11 s steps there (957,513 rhs
    calls in the output step at 1.417 s, then it stalled at 1.446 s); the reference resolves
    the contact and the release as events (bench.reference_simulate). Here: every output step
    within 5,000 rhs calls, the plate at or above its stop and at rest while on it (to 1e-12
    rad/s, never into it), and the
    fixed-step solver within 0.5 % NRMSE of it."""
    from hydraulics_sim.plants.ep_bench import bench as bench_module
    from hydraulics_sim.plants.ep_bench import model as ep_bench
    bench = Bench.from_config().with_effects([n for n, cls in EFFECTS.items() if cls.kind == "model"])
    u = scenarios.mixed(2.0)
    start = bench.simulate(u[:1400]).states[-1]
    window = u[1400:1460]
    calls = [0]   # rhs calls per output step (the reference computes a step's outputs at its end)
    real_rhs, real_outputs = ep_bench.rhs, ep_bench.outputs

    def counted(*args):
        calls[-1] += 1
        return real_rhs(*args)

    def step_done(*args):
        calls.append(0)
        return real_outputs(*args)

    monkeypatch.setattr(ep_bench, "rhs", counted)
    monkeypatch.setattr(ep_bench, "outputs", step_done)
    reference = reference_simulate(bench, window, rtol=1e-8, y0=start)
    monkeypatch.undo()
    calls = calls[:-1]
    assert len(calls) == window.shape[0]
    assert max(calls) <= 5000, (int(np.argmax(calls)), max(calls))
    alpha = reference["displacement_ratio"]
    on_stop = reference.states[:, 0] <= bench.physics["swash_min_angle"]
    assert on_stop.sum() >= 5 and np.all(alpha >= 0.0)   # it comes to rest there, more than once
    rate = reference.states[on_stop, 1]   # at rest or just leaving, never into the stop
    assert np.all(rate >= 0.0) and np.all(rate <= 1e-12)
    fixed = bench.simulate(window, y0=start)
    assert nrmse(fixed["displacement_ratio"], alpha) <= 0.005


def test_derived_constants_follow_the_physics_of_each_run():
    """The right-hand side reads tan(phi_hat), 2 alpha_v cos(phi_jet) and sqrt(2/rho) from
    derived slots of p (ep_bench.derive). The orifice law (seed 002 (8), seed 000 (2)):
    at equal pressure drop a 21 % denser oil passes 1/1.1 of the flow. And a batch row
    whose density was changed after parameter_vector() (its derived slots stale) must
    run as a bench built with that density."""
    from hydraulics_sim.plants.ep_bench import model as ep_bench
    from hydraulics_sim.plants.ep_bench.layout import P
    bench = Bench.from_config()
    p = bench.parameter_vector()
    rho = bench.physics["density"]
    assert p[P["orifice_coefficient"]] == pytest.approx(math.sqrt(2.0 / rho), rel=1e-15)
    assert p[P["tan_restoring_spring_neutral_angle"]] == pytest.approx(
        math.tan(bench.physics["restoring_spring_neutral_angle"]), rel=1e-15)
    denser = Bench(dict(bench.physics, density=1.21 * rho), bench.effect_settings, bench.enabled, bench.model,
                   dict(bench.shape))
    u = np.array([10.0, 157.0, 0.5, 0.0, 1.0])
    q_light = ep_bench.load_flow(2.0e7, u, p)
    q_dense = ep_bench.load_flow(2.0e7, u, denser.parameter_vector())
    assert q_light > 0 and q_dense / q_light == pytest.approx(1.0 / 1.1, rel=1e-12)
    stale = p.copy()
    stale[P["density"]] = 1.21 * rho
    inputs = scenarios.mixed(0.3)
    batch = simulate_batch(np.stack([p, stale]), inputs, bench.initial_state())
    assert np.array_equal(batch[1], denser.simulate(inputs).outputs)
    assert not np.array_equal(batch[0], batch[1])
    # a bench is a value: its parameter vector is built once, handed out as a copy, and its
    # mappings do not change under it (a kept vector would then be stale)
    p[P["density"]] = 2.0 * rho
    assert bench.parameter_vector()[P["density"]] == rho
    with pytest.raises(TypeError):
        bench.physics["density"] = 2.0 * rho
    with pytest.raises(TypeError):
        bench.effect_settings["valve_deadband"]["valve_overlap"] = 0.0
    import copy
    import pickle
    assert pickle.loads(pickle.dumps(bench)) == bench == copy.deepcopy(bench)


def test_runs_are_deterministic_and_the_batch_equals_single_runs():
    bench = Bench.from_config(effects=["spool_friction", "entrained_air"])
    u = scenarios.mixed(0.4)
    first, second = bench.simulate(u), bench.simulate(u)
    assert np.array_equal(first.outputs, second.outputs)
    other = bench.with_effects(["volumetric_loss"])
    batch = simulate_batch(np.stack([bench.parameter_vector(), other.parameter_vector()]), u,
                           bench.initial_state())
    assert np.array_equal(batch[0], first.outputs)
    assert np.array_equal(batch[1], other.simulate(u).outputs)
    # into a reused buffer (as the effect search runs batch after batch): the same, whatever
    # the buffer held before
    from hydraulics_sim.plants.ep_bench import model as ep_bench
    buffer = np.full((2, u.shape[0], ep_bench.OUT_WIDTH), np.nan)
    for _ in range(2):
        again = simulate_batch(np.stack([other.parameter_vector(), bench.parameter_vector()]), u,
                               bench.initial_state(), out=buffer)
        assert np.shares_memory(again, buffer)
        assert np.array_equal(again[0], batch[1]) and np.array_equal(again[1], batch[0])


@pytest.mark.parametrize("model", ["detailed", "reduced"])
def test_the_solvers_outputs_are_the_outputs_of_its_states(model):
    """The solver takes each step's outputs from the next step's first right-hand side
    (ep_bench.rhs_outputs); they must be what ep_bench.outputs gives for the state and
    inputs of that step, to the bit, with every effect on (the stops, cavitation floor
    and the reduced model's algebraic states included)."""
    from hydraulics_sim.plants.ep_bench import model as ep_bench
    bench = Bench.from_config(effects=[]).with_model(model).with_effects(
        [n for n, cls in EFFECTS.items() if cls.kind == "model"])
    u = scenarios.mixed(1.0)
    result = bench.simulate(u)
    p = bench.parameter_vector()
    expected = np.empty((u.shape[0], ep_bench.OUT_WIDTH))
    for k in range(u.shape[0]):
        ep_bench.outputs(result.states[k], u[k], p, expected[k])
    assert np.array_equal(result.outputs, expected[:, :ep_bench.N_OUTPUTS])
    # and the batch path (no states kept) gives the same outputs
    assert np.array_equal(simulate_batch(p[None, :], u, bench.initial_state())[0], result.outputs)


def test_every_model_effect_is_off_at_its_neutral_value(nominal):
    u = scenarios.mixed(0.4)
    reference = nominal.simulate(u).outputs
    for name, cls in EFFECTS.items():
        if cls.kind != "model":
            continue
        neutral = nominal.with_effects([name], **cls.neutral()).simulate(u).outputs
        assert np.array_equal(neutral, reference), name
        switched = nominal.with_effects([name]).simulate(u).outputs
        assert not np.array_equal(switched, reference), f"{name} at its configured magnitude does nothing"


def test_bad_configuration_is_refused(tmp_path):
    from hydraulics_hil.paths import ConfigError
    with pytest.raises(ConfigError, match="unknown effect"):
        Bench.from_config(effects=["no_such_effect"])
    with pytest.raises(ConfigError, match="model must be"):
        Bench.from_config(model="fast")
    bad = tmp_path / "bench.yaml"
    bad.write_text("parameters: {bulk_modulus: 1.6e9}\n")
    with pytest.raises(ConfigError, match="missing parameters"):
        Bench.from_config(str(bad))
    with pytest.raises(ValueError, match="NaN"):
        Bench.from_config().simulate(np.full((10, 5), np.nan))


@pytest.mark.parametrize("key, value, says", [
    ("bulk_modulus", -1.6e9, "bulk_modulus = -1.6e+09 (must be > 0)"),   # ran: the line pressure fell as it filled
    ("line_volume", 0.0, "line_volume = 0 (must be > 0)"),                # ran: NaN outputs
    ("density", float("nan"), "density = nan"),
    ("cylinder_viscous_friction", -10.0, "cylinder_viscous_friction = -10 (must be >= 0)"),
    ("swash_max_angle", 1.6, "need min < max < pi/2"),
])
def test_physically_impossible_parameters_are_refused(key, value, says):
    from hydraulics_hil.paths import ConfigError, load_yaml
    raw = load_yaml("ep_bench/bench.yaml")
    raw["parameters"][key] = value
    with pytest.raises(ConfigError, match=re.escape(says)):
        Bench.from_mapping(raw, "bench.yaml")
    raw = load_yaml("ep_bench/bench.yaml")
    raw["effects"]["entrained_air"] = {"air_fraction": float("nan")}
    with pytest.raises(ConfigError, match="entrained_air.*not finite"):
        Bench.from_mapping(raw, "bench.yaml")



BAD_ARGUMENTS = '''
import numpy as np
from hydraulics_sim.plants.ep_bench import scenarios, solver
from hydraulics_sim.plants.ep_bench.bench import Bench, simulate_batch
from hydraulics_sim.plants.ep_bench import model as ep_bench
bench = Bench.from_config()
u = scenarios.mixed(0.05)
T = u.shape[0]
p, atol, y = bench.parameter_vector(), solver.atol_for(1e-2), bench.initial_state()
calls = {
    "y0 short": lambda: bench.simulate(u, y0=np.zeros(3)),
    "y0 NaN": lambda: bench.simulate(u, y0=np.full(13, np.nan)),
    "dt negative": lambda: bench.simulate(u, dt=-1e-3),
    "batch params short": lambda: simulate_batch(np.zeros((2, 5)), u, y),
    "batch params NaN": lambda: simulate_batch(np.full((2, p.size), np.nan), u, y),
    "batch y0": lambda: simulate_batch(np.stack([p, p]), u, np.zeros(4)),
    "batch out shape": lambda: simulate_batch(np.stack([p, p]), u, y, out=np.empty((2, T, 4))),
    "batch out strided": lambda: simulate_batch(np.stack([p, p]), u, y,
                                                out=np.empty((2, T, 2 * ep_bench.OUT_WIDTH))[:, :, ::2]),
    "solver out short": lambda: solver.simulate(y, u, p, 1e-3, atol, 1e-2, np.empty((T, 13)),
                                                np.empty((T - 20, ep_bench.OUT_WIDTH))),
    "solver y0 short": lambda: solver.simulate(np.zeros(2), u, p, 1e-3, atol, 1e-2, np.empty((T, 13)),
                                               np.empty((T, ep_bench.OUT_WIDTH))),
    "solver batch out": lambda: solver.simulate_batch(np.zeros((2, 13)), u, np.stack([p, p]), 1e-3, atol, 1e-2,
                                                      np.empty((2, T, 4))),
}
for name, call in calls.items():
    try:
        call()
        print(name, "| no error")
    except ValueError as error:
        print(name, "| ValueError", error)
print("done")
'''


def test_bad_arguments_get_a_clear_error_not_a_crash():
    """The compiled loops index without bounds checks: a wrong shape must be refused before
    them (it was a segmentation fault: y0 of 3 values). In a subprocess, so a regression
    fails this test and not the whole run."""
    import subprocess
    import sys
    run = subprocess.run([sys.executable, "-c", BAD_ARGUMENTS], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"crashed (rc {run.returncode}):\n{run.stdout}\n{run.stderr[-2000:]}"
    lines = run.stdout.strip().splitlines()
    assert lines[-1] == "done"
    refused = [line for line in lines[:-1] if "| ValueError" in line]
    assert len(refused) == len(lines) - 1 == 11, run.stdout

@pytest.mark.parametrize("model", ["detailed", "reduced"])
def test_jacobian_structure_holds_and_grouped_columns_equal_dense_differences(model):
    """The solver's Jacobian perturbs columns that share no row together, by the structure
    declared in ep_bench.jacobian_pattern. At random states (stops, cavitation floor and
    relief included), inputs (both valve directions, disabled) and effect magnitudes: every
    dependency the dense finite differences find is in the pattern, and the grouped
    Jacobian equals the dense one entry for entry."""
    from hydraulics_sim.plants.ep_bench import solver
    from hydraulics_sim.plants.ep_bench import model as ep_bench
    from hydraulics_sim.plants.ep_bench.layout import P

    rng = np.random.default_rng(7)
    model_effects = [name for name, cls in EFFECTS.items() if cls.kind == "model"]
    bench = Bench.from_config().with_model(model).with_effects(model_effects)
    phys = bench.physics
    pattern = ep_bench.jacobian_pattern(model == "reduced")
    n = len(STATES)
    jac_d, jac_g = np.empty((n, n)), np.empty((n, n))
    f0, ytmp, ftmp = np.empty(n), np.empty(n), np.empty(n)
    found = np.zeros((n, n), dtype=bool)
    for trial in range(300):
        p = bench.parameter_vector()
        for name in model_effects:
            for key in EFFECTS[name].parameters:
                p[P[key]] *= rng.uniform(0.0, 2.0)
        stroke, s_max = phys["cylinder_stroke"], phys["spool_max_stroke"]
        y = np.array([rng.uniform(0.0, phys["swash_max_angle"]), rng.normal(0, 1.0), rng.uniform(-0.9e5, 3e7),
                      rng.uniform(-1, 2.5), rng.uniform(-s_max, s_max), rng.normal(0, 0.05),
                      rng.uniform(-0.9e5, 3.6e7), rng.uniform(0, 200), rng.uniform(0, stroke), rng.normal(0, 0.2),
                      rng.uniform(-0.9e5, 3e7), rng.uniform(-0.9e5, 3e7), rng.uniform(0, 2 * math.pi),
                      rng.normal(0, 3e-5)])
        if trial % 2:  # the cylinder's friction as LuGre's (its bristle state read)
            p[P["cylinder_bristle_stiffness"]] = rng.uniform(1e6, 3e7)
            p[P["cylinder_bristle_damping"]] = rng.uniform(0.0, 5e4)
        if trial % 5 == 0:  # on a stop
            y[0] = phys["swash_max_angle"] if trial % 10 else 0.0
            y[4] = s_max if trial % 10 else -s_max
            y[8] = stroke if trial % 10 else 0.0
        u = np.array([rng.uniform(0, 24), rng.uniform(0, 200), rng.uniform(0, 1), rng.uniform(-1, 1),
                      float(trial % 7 != 0)])
        ep_bench.rhs(0.0, y, u, p, f0)
        solver.jacobian_dense(0.0, y, u, p, f0, jac_d, ytmp, ftmp)
        solver.jacobian(0.0, y, u, p, f0, jac_g, ytmp, ftmp)
        outside = (jac_d != 0) & ~pattern
        assert not outside.any(), [(STATES[r][0], STATES[c][0]) for r, c in zip(*np.nonzero(outside))]
        assert np.array_equal(jac_g, jac_d), np.argwhere(jac_g != jac_d)
        found |= jac_d != 0
    # the pattern is not padded much: most declared dependencies show up somewhere
    assert found.sum() >= 0.8 * pattern.sum(), (found.sum(), pattern.sum())


@pytest.mark.parametrize("name,state,effect", [("spool", "spool_velocity", "spool_friction"),
                                               ("swash", "swash_rate", "swash_friction"),
                                               ("cylinder", "cylinder_velocity", "cylinder_friction")])
def test_friction_slopes_are_the_friction_terms_share_of_the_jacobian(name, state, effect):
    """ep_bench.friction_slopes (the solver's trigger to form its Jacobian anew) against
    the right-hand side itself: the central difference d(acceleration)/d(velocity) with
    the friction on, less the same with it off, is minus the slope at v = 0 (5e3 to 5e5 1/s
    on the reference bench) and for the bearing's pure Coulomb friction everywhere; with Stribeck friction
    (spool, cylinder) the slope, taken with the largest force of the term, bounds it; far
    outside the zone both vanish."""
    from hydraulics_sim.plants.ep_bench import model as ep_bench

    j = [s for s, _unit in STATES].index(state)   # dy[velocity] is the acceleration
    on = Bench.from_config(effects=[effect])
    off = Bench.from_config(effects=[])
    u = scenarios.mixed(0.5)
    y = off.simulate(u).states[300].copy()   # plate, spool and rod between their stops
    p_on = on.parameter_vector()
    zone = {"spool": p_on[ep_bench.P_SPOOL_FRICTION_VELOCITY], "swash": ep_bench.SWASH_FRICTION_VELOCITY,
            "cylinder": ep_bench.cylinder_friction_sign_velocity(p_on)}[name]
    slopes = np.empty(ep_bench.N_FRICTION)
    found = {}
    for v in (0.0, 0.5 * zone, 2.0 * zone, 30.0 * zone):
        y[j] = v
        deriv = []
        for bench in (on, off):
            f_plus, f_minus = np.empty_like(y), np.empty_like(y)
            y_plus, y_minus = y.copy(), y.copy()
            y_plus[j] += 1e-4 * zone
            y_minus[j] -= 1e-4 * zone
            ep_bench.rhs(0.0, y_plus, u[300], bench.parameter_vector(), f_plus)
            ep_bench.rhs(0.0, y_minus, u[300], bench.parameter_vector(), f_minus)
            deriv.append((f_plus[j] - f_minus[j]) / (2e-4 * zone))
        ep_bench.friction_slopes(y, p_on, slopes)
        found[v] = (slopes[["spool", "swash", "cylinder"].index(name)], deriv[1] - deriv[0])
    slope0, share0 = found[0.0]
    assert slope0 > 1e3 and share0 == pytest.approx(slope0, rel=1e-3)
    for v, (slope, share) in found.items():
        if name == "swash":
            assert share == pytest.approx(slope, rel=1e-3, abs=1e-6 * slope0), v
        else:
            assert share <= slope * (1 + 1e-3) + 1e-6 * slope0, v
    assert found[30.0 * zone][0] < 1e-9 * slope0


def test_the_substep_size_carried_between_steps_is_a_power_of_two_fraction_of_dt():
    """The last substep of an output step is cut to what remains of it; that cut must not
    become the next step's first substep (it did: a 10 ns remainder started the next step
    at 20 ns, and the substeps took ~47 doublings back; mixed scenario, 13 % of all
    substeps). So each step hands on dt / 2^L, the level whose factored W is kept."""
    from hydraulics_sim.plants.ep_bench import solver
    from hydraulics_sim.plants.ep_bench import model as ep_bench

    u = scenarios.mixed(2.0)
    for model in ("detailed", "reduced"):
        bench = Bench.from_config().with_model(model)
        p = bench.parameter_vector()
        ep_bench.derive(p)
        atol = solver.model_atol(solver.atol_for(solver.DEFAULT_RTOL), p)
        work, jac, w, piv, factored = solver.workspace(len(STATES))
        y, h, rejected, u_ref = bench.initial_state(), DT, 0, u[0].copy()
        out = np.empty(ep_bench.OUT_WIDTH)
        levels = {DT / 2.0 ** level for level in range(solver.MAX_HALVINGS + 1)}
        cut = 0
        for k in range(u.shape[0]):
            refresh = solver.needs_refresh(k, u[k], u_ref, rejected, p)
            h, substeps, rejected = solver.step(k * DT, y, u[k], p, DT, h, atol, solver.DEFAULT_RTOL, work, jac,
                                                w, piv, refresh, factored, u[k], out, False)
            assert h in levels, (model, k, h)
            cut += substeps > 1
        assert cut > 50   # the scenario does make the solver cut steps
