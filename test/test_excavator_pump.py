"""Seed 000's load-sensing pump on its test stand (hydraulics_sim.plants.excavator.pump):
the figures the paper states, checked against physics, not against the code's output.

Every run starts near regulation and is judged on its last 0.4 s, by the mean: the spools'
static friction makes the regulated pressure hunt in a small stick-slip cycle (0.5 bar
peak to peak at 18 Hz on the FC, 3.7 bar at 26 Hz on the PC; without friction the same
runs are steady to 1e-11 bar), which a mean over whole cycles averages out.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from hydraulics_sim.plants.excavator import pump

BAR = 1e5
OMEGA = 1000.0 * 2.0 * math.pi / 60.0     # the paper's 1000 rpm [rad/s]
P = pump.parameters()


@functools.lru_cache(maxsize=None)
def steady(area: float, load_pressure: float) -> dict:
    """The means over the last 0.4 s of a 1 s run at a fixed ball-valve area [m^2] and load
    pressure [Pa]: states and flows by name, and the swash angle."""
    run = pump.simulate(P, lambda t: (area, load_pressure, OMEGA), 1.0,
                        y0=pump.regulating_state(P, min(load_pressure, 230 * BAR)))
    tail = run.t > 0.6
    means = {name: float(np.mean(v[tail])) for name, v in {**run.y, **run.q}.items()}
    means["swash_angle"] = float(np.mean(run.swash_angle(P)[tail]))
    # (1) over the window: what flowed into the outlet volume against what it stored
    t, q = run.t[tail], run.q
    net = q["pump_ideal"] - q["drain"] - q["fc_supply"] - q["fc_land_leakage"] - q["pc_supply"] - q["relief"] - q["load"]
    means["outlet_net_volume"] = float(np.trapezoid(net[tail], t))
    means["outlet_stored_volume"] = float(P[pump.V_PUMP] / P[pump.BETA]
                                          * (run.y["pump_pressure"][tail][-1] - run.y["pump_pressure"][tail][0]))
    means["pumped_volume"] = float(np.trapezoid(q["pump_ideal"][tail], t))
    return means


def assert_outlet_conserves_volume(s: dict) -> None:
    """(1) integrated: the net inflow of the outlet equals its compressive storage, to 0.2 %
    of what the pump delivered in the window."""
    assert abs(s["outlet_net_volume"] - s["outlet_stored_volume"]) < 2e-3 * s["pumped_volume"], \
        (s["outlet_net_volume"], s["outlet_stored_volume"], s["pumped_volume"])


def test_the_flow_compensator_holds_a_margin_of_about_17_bar_whatever_the_load_pressure():
    """The FC's function (seed: "the differential pressure across the FC settles at the
    pump margin of about 17 bar"): the pump's outlet follows the load-sensed pressure at a
    fixed margin, at 50, 100 and 200 bar and at two flow demands."""
    margins = [steady(area, pl)["pump_pressure"] - pl for area in (2e-6, 1e-5) for pl in (50 * BAR, 100 * BAR, 200 * BAR)]
    assert all(16 * BAR <= m <= 20 * BAR for m in margins), [round(m / BAR, 2) for m in margins]
    # load sensing: the margin does not depend on the load pressure (within 1 bar over 150 bar)
    assert np.ptp(margins) < 1.0 * BAR, [round(m / BAR, 2) for m in margins]


def test_the_delivered_flow_is_set_by_the_orifice_and_the_swash_angle_follows_it():
    """At a fixed margin the ball valve's flow is proportional to its area (2): doubling the
    area doubles the flow; the pump supplies it by a larger swash angle, and its ideal flow
    balances every outflow of the outlet volume and its storage (1)."""
    small, large = steady(5e-6, 100 * BAR), steady(1e-5, 100 * BAR)
    assert large["load"] / small["load"] == pytest.approx(2.0, rel=0.03)
    assert large["swash_angle"] > small["swash_angle"] > 0.0
    for s in (small, large):
        assert_outlet_conserves_volume(s)


def test_the_flow_compensator_meters_only_above_3_90_mm():
    """Seed: the FC opens a flow path only above 3.90 mm of spool travel. Regulating, its
    spool sits just above that edge (it feeds the control line's bleed); when the demand
    exceeds the pump (84 l/min), the spool falls back below the tank edge, the control
    chamber drains and the swash plate stays at its maximum angle, the margin collapsing."""
    for area, pl in ((2e-6, 50 * BAR), (1e-5, 100 * BAR), (5e-6, 200 * BAR)):
        s = steady(area, pl)
        assert 3.90e-3 < s["fc_spool_position"] < 4.10e-3, s["fc_spool_position"]
        assert s["fc_supply"] > 0.0
    saturated = steady(4e-5, 100 * BAR)
    assert saturated["fc_spool_position"] < 3.60e-3 and saturated["fc_supply"] == 0.0
    assert saturated["swash_angle"] == pytest.approx(P[pump.ALPHA_MAX], rel=1e-6)
    assert saturated["pump_pressure"] - 100 * BAR < 15 * BAR
    # the load takes the pump's whole flow less its drain (and the control line's small flows)
    assert saturated["load"] == pytest.approx(P[pump.D_MAX] * OMEGA - saturated["drain"], rel=0.01)
    # (6): the control pressure is far below what would move the plate off its stop
    assert saturated["control_pressure"] < 0.362 * saturated["pump_pressure"] + 6.02 * BAR


def test_at_intermediate_angles_the_control_pressure_is_the_grey_box_balance_7():
    """(7) P_C = 0.233 P_S + 8.50 bar wherever the swash plate is held between its stops."""
    for area, pl in ((2e-6, 50 * BAR), (5e-6, 100 * BAR), (1e-5, 200 * BAR)):
        s = steady(area, pl)
        assert 0.02 < s["swash_angle"] / P[pump.ALPHA_MAX] < 0.98
        expected = 0.233 * s["pump_pressure"] + 8.50 * BAR
        assert s["control_pressure"] == pytest.approx(expected, abs=0.3 * BAR), \
            (s["control_pressure"] / BAR, expected / BAR)


def test_the_pressure_compensator_cuts_the_flow_at_its_set_pressure():
    """Seed: the PC limits the system pressure and opens above 2.10 mm. With the load's
    relief set above the PC's 250 bar the pump holds its outlet at about 250 bar with no
    flow to the load, destroked to what its own leakage and the control line take; below
    the setting the PC stays short of its opening and the FC governs."""
    cut = steady(5e-6, 300 * BAR)
    assert 250 * BAR <= cut["pump_pressure"] <= 256 * BAR, cut["pump_pressure"] / BAR
    assert cut["load"] == 0.0
    assert cut["pc_spool_position"] > 2.10e-3 and cut["pc_supply"] > 0.0
    assert cut["swash_angle"] < 0.05 * P[pump.ALPHA_MAX]
    assert_outlet_conserves_volume(cut)   # the pump's whole flow goes to its own losses
    below = steady(5e-6, 200 * BAR)
    assert below["pc_spool_position"] < 2.10e-3 and below["pc_supply"] == 0.0
    assert 16 * BAR <= below["pump_pressure"] - 200 * BAR <= 20 * BAR


def test_the_grey_box_balance_switches_from_6_to_7_off_the_stop():
    """(6) at the maximum-angle stop, (7) with the 0.644 correction once off it."""
    p_s = 150 * BAR
    assert pump.balance(0.0, p_s, P) == pytest.approx(0.362 * p_s + 6.02 * BAR)
    off = pump.balance(2.0 * P[pump.X_SWITCH], p_s, P)
    assert off == pytest.approx(0.362 * 0.644 * p_s + 8.50 * BAR)
    assert 0.362 * 0.644 == pytest.approx(0.233, abs=1e-3)


def test_a_wrong_parameter_name_is_refused():
    with pytest.raises(KeyError, match="unknown pump parameter"):
        pump.parameters(no_such_thing=1.0)
