"""Seed 000's valve block and cylinders on the load-sensing pump
(hydraulics_sim.plants.excavator.valve_block), the rods under imposed forces: load
sensing through the shuttle network, the sections' pressure compensation, standby."""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from hydraulics_sim.plants.excavator import pump
from hydraulics_sim.plants.excavator import valve_block as vb

BAR = 1e5
OMEGA = 1000.0 * 2.0 * math.pi / 60.0
P = pump.parameters()
C = vb.cylinder_parameters()


@functools.lru_cache(maxsize=None)
def run(valves: tuple[float, float, float], forces: tuple[float, float, float], t_end: float = 1.2):
    """Valves opened at 0.1 s, forces held; the means over the last 0.4 s."""
    r = vb.simulate(P, C, lambda t: (*(valves if t > 0.1 else (0.0, 0.0, 0.0)), *forces, OMEGA), t_end,
                    vb.initial_state(P, C, (0.3, 0.3, 0.3), forces))
    tail = r.t > t_end - 0.4
    means = {name: float(np.mean(v[tail])) for name, v in r.y.items()}
    means["ls_pressure"] = float(np.mean(r.ls_pressure[tail]))
    for k, name in enumerate(vb.SECTIONS):
        means[f"{name}_meter_in"] = float(np.mean(r.meter_in[tail, k]))
    # the pump's own flows over the window, from its states (pump.pump_flows)
    states = np.array(list(r.y.values())).T[tail]
    flows = np.zeros((len(states), pump.N_PUMP_FLOWS))
    for row, y in zip(flows, states):
        pump.pump_flows(y, OMEGA, P, row)
    for i, name in enumerate(pump.FLOWS[:pump.N_PUMP_FLOWS]):
        means[f"{name}_flow"] = float(np.mean(flows[:, i]))
    return means


def test_the_pump_follows_the_highest_working_port_pressure_at_its_margin():
    """Boom and arm open at once under different loads: the pump's outlet stands at the
    higher of the two working-port pressures plus the margin (about 17 bar), whichever
    section carries it; the lighter section's compensator takes up the difference."""
    for forces in ((-150e3, -60e3, -20e3), (-60e3, -110e3, -20e3)):
        s = run((0.4, 0.6, 0.0), forces)
        highest = max(s["boom_piston_pressure"], s["arm_piston_pressure"])
        assert 16 * BAR <= s["pump_pressure"] - highest <= 20 * BAR, (s["pump_pressure"] / BAR, highest / BAR)
        # the working-port pressure is what the force needs on the piston (no motion lost to it)
        for k, name in enumerate(("boom", "arm")):
            held = -forces[k] / C[k, vb.A_A] + s[f"{name}_rod_pressure"] * C[k, vb.A_B] / C[k, vb.A_A]
            assert s[f"{name}_piston_pressure"] == pytest.approx(held, rel=0.02)


def test_a_compensated_section_delivers_a_flow_set_by_its_opening_not_by_its_load():
    """The ideal pressure compensators: the arm moves at the same speed under 30 kN and
    under 100 kN; with two sections open their flows are in the ratio of their openings."""
    light, heavy = run((0.0, 0.5, 0.0), (-150e3, -30e3, -20e3)), run((0.0, 0.5, 0.0), (-150e3, -100e3, -20e3))
    assert heavy["arm_piston_pressure"] > 2.5 * light["arm_piston_pressure"]
    assert heavy["arm_rod_velocity"] == pytest.approx(light["arm_rod_velocity"], rel=0.01)
    both = run((0.4, 0.6, 0.0), (-150e3, -60e3, -20e3))
    assert both["arm_meter_in"] / both["boom_meter_in"] == pytest.approx(0.6 / 0.4, rel=0.01)
    # the rod's speed is the meter-in flow over the piston area (1) (less the small leakage)
    for k, name in enumerate(("boom", "arm")):
        assert both[f"{name}_rod_velocity"] == pytest.approx(both[f"{name}_meter_in"] / C[k, vb.A_A], rel=0.01)


def test_with_every_section_closed_the_pump_idles_at_standby_and_the_rods_hold():
    """No LS signal (vented to tank): the pump holds the margin above tank pressure,
    nearly destroked, and the loaded rods stay where they are but for their leakage."""
    s = run((0.0, 0.0, 0.0), (-150e3, -60e3, -20e3))
    assert s["ls_pressure"] == 0.0
    # (about 2 bar above the margin under flow: with so little pressure across it the FC's
    # supply edge opens further to feed the control line's bleed, against its spring)
    assert 16 * BAR <= s["pump_pressure"] <= 22 * BAR
    # nearly destroked: the pump delivers only what its own drain and control line take
    # (no section takes any), and that is a few per cent of its 84 l/min
    losses = s["drain_flow"] + s["fc_supply_flow"] + s["fc_land_leakage_flow"] + s["pc_supply_flow"] + s["relief_flow"]
    assert s["pump_ideal_flow"] == pytest.approx(losses, rel=0.02)
    assert 0.0 < s["pump_ideal_flow"] < 0.1 * P[pump.D_MAX] * OMEGA
    # only the internal leakage across the piston lets a rod creep: at most the leak over
    # the smaller area, C_li (p_A - p_B) / A_B (the boom: ~0.07 mm/s)
    for k, name in enumerate(vb.SECTIONS):
        creep = C[k, vb.C_LI] * abs(s[f"{name}_piston_pressure"] - s[f"{name}_rod_pressure"]) / C[k, vb.A_B]
        assert abs(s[f"{name}_rod_velocity"]) <= 1.05 * creep + 1e-7, (name, s[f"{name}_rod_velocity"], creep)
