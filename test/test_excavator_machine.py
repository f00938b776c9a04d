"""Seed 000's whole excavator through the paper's Table 2 duty cycle
(hydraulics_sim.plants.excavator.machine): the figures the issue names, each computed here
from the run's states, not read from the model's own outputs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_sim.plants.excavator import links, pump
from hydraulics_sim.plants.excavator import machine as mc
from hydraulics_sim.plants.excavator import valve_block as vb

BAR = 1e5
P = pump.parameters()
G = links.Front().vector()
C = mc.cylinder_parameters()
OMEGA = 1000.0 * 2.0 * math.pi / 60.0
# stretches of Table 2 with the same sections open for a while, 0.5 s after each change
WINDOWS = {"boom lowering": (0.8, 1.9), "arm and bucket in": (4.0, 7.0),
           "boom up, arm out": (8.5, 9.8), "bucket out": (11.0, 12.8)}

@pytest.fixture(scope="module")
def cycle():
    run = mc.simulate(P, C, G)
    valves = run.u[:, :3]   # the openings each row was computed with (held over its step)
    assert np.allclose(valves[1:], [mc.duty_cycle(t - 0.5e-3) for t in run.t[1:]])
    port = np.zeros_like(valves)
    for k, name in enumerate(vb.SECTIONS):
        pa, pb = run.y[f"piston_pressure_{name}"], run.y[f"rod_pressure_{name}"]
        port[:, k] = np.where(valves[:, k] > 0, pa, np.where(valves[:, k] < 0, pb, -np.inf))
    highest = np.max(port, axis=1)
    return run, valves, np.where(np.isfinite(highest), np.maximum(highest, 0.0), 0.0)


def window(run, name):
    t0, t1 = WINDOWS[name]
    return (run.t >= t0) & (run.t < t1)


def test_the_ls_pressure_is_at_every_instant_the_highest_pressure_of_an_open_actuator_port(cycle):
    run, valves, highest = cycle
    assert np.array_equal(run.out[:, mc.OUT_LS], highest)
    assert np.max(highest) > 40 * BAR    # the cycle does load the sections


def test_through_the_cycle_the_pump_stands_the_margin_above_the_highest_actuator(cycle):
    """The FC's margin (about 17 bar) over the LS pressure in every stretch with flow."""
    run, _valves, highest = cycle
    for name in WINDOWS:
        w = window(run, name)
        margin = np.mean(run.y["pump_pressure"][w] - highest[w])
        assert 15 * BAR <= margin <= 21 * BAR, (name, margin / BAR)


def test_the_flow_compensator_meters_above_3_90_mm_and_the_swash_follows_the_demand(cycle):
    run, _valves, _highest = cycle
    demand, displacement = {}, {}
    for name in WINDOWS:
        w = window(run, name)
        assert 3.90e-3 < np.mean(run.y["fc_spool_position"][w]) < 4.3e-3, name
        demand[name] = np.mean(run.meter_in[w].sum(axis=1))
        fraction = np.clip(1.0 - run.y["control_piston_position"][w] / P[pump.X_C_MAX], 0.0, 1.0)
        displacement[name] = np.mean(fraction)
        supplied = displacement[name] * P[pump.D_MAX] * OMEGA
        # the pump supplies the sections' flow and its own losses (drain, control, leakage: < 6 l/min)
        assert demand[name] <= supplied <= demand[name] + 6.0 / 6e4, (name, demand[name] * 6e4, supplied * 6e4)
    order = sorted(WINDOWS, key=demand.get)
    assert [displacement[n] for n in order] == sorted(displacement[n] for n in order)   # more demand, more angle


def test_the_soil_resists_the_bucket_while_it_penetrates(cycle):
    run, _valves, _highest = cycle
    q = np.array([run.y[f"angle_{s}"] for s in vb.SECTIONS])
    depth = G[links.GROUND] - np.array([links.tip(q[:, i], G)[1] for i in range(q.shape[1])])
    soil = run.out[:, mc.OUT_SOIL]
    assert np.all(soil[depth <= 0.0] == 0.0)
    inside = depth > 0.01
    assert inside.any() and np.all(soil[inside] >= G[links.SOIL_STIFFNESS] * depth[inside] * 0.999)


def test_a_stalled_cylinder_brings_the_pressure_compensator_in():
    """The bucket's section held open with its rod at the end of its stroke: no flow, the
    port pressure rises to the pump's and the LS signal with it; the FC then asks for
    full flow, and the PC cuts it at its setting (250 bar), opening above 2.10 mm."""
    y0 = mc.hold_state(P, C, G, angles=(mc.START_ANGLES[0], mc.START_ANGLES[1], math.radians(-80.0)))
    run = mc.simulate(P, C, G, t_end=5.0, y0=y0, valves=lambda t: (0.0, 0.0, 1.0))
    tail = run.t > 4.5
    rod = run.out[tail, mc.OUT_ROD + 2]
    assert np.all(rod > C[2, vb.STROKE] - 1e-3)                      # at its end
    assert 250 * BAR <= np.mean(run.y["pump_pressure"][tail]) <= 256 * BAR
    assert np.mean(run.y["pc_spool_position"][tail]) > 2.10e-3
    assert np.mean(1.0 - run.y["control_piston_position"][tail] / P[pump.X_C_MAX]) < 0.05


def test_the_compiled_solver_follows_scipys_radau():
    """The fixed-step Rosenbrock-W solver against scipy's Radau at rtol 1e-6 on the first
    3.5 s of Table 2 (boom lowering, then arm and bucket in, the tip digging), the
    spools' static and Coulomb friction off: with them the stick-slip makes either run
    one of many equally right trajectories. Pressures within 0.5 % of their range
    (NRMSE), angles within 0.1 % (measured: 0.02-0.07 % and 0.01 %)."""
    p = P.copy()
    for name in ("fc_static_friction", "fc_coulomb_friction", "pc_static_friction", "pc_coulomb_friction"):
        p[pump.P[name]] = 0.0
    fast = mc.simulate(p, C, G, t_end=3.5)
    reference = mc.simulate(p, C, G, t_end=3.5, method="radau")
    assert fast.t.shape == reference.t.shape
    for name in ("pump_pressure", "control_pressure", *(f"{part}_{s}" for part in ("piston_pressure", "rod_pressure")
                                                        for s in vb.SECTIONS)):
        a, b = fast.y[name], reference.y[name]
        assert np.sqrt(np.mean((a - b) ** 2)) < 0.005 * np.ptp(b), name
    for s in vb.SECTIONS:
        a, b = fast.y[f"angle_{s}"], reference.y[f"angle_{s}"]
        assert np.sqrt(np.mean((a - b) ** 2)) < 0.001 * np.ptp(b), s


def test_the_main_relief_valve_bounds_the_spike_when_every_section_closes(cycle):
    """Table 2 closes every section at once at 7.5 and 10 s; the PC is too slow to catch the
    outlet (the pump spiked to 287 bar without a relief valve): the main relief (270 bar,
    the pump's whole flow 10 bar above) holds it below 282 bar."""
    run, _valves, _highest = cycle
    p_s = run.y["pump_pressure"]
    assert np.max(p_s) < P[pump.RELIEF_CRACK] + 12 * BAR, np.max(p_s) / BAR
