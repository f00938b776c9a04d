"""Cylinder-pressure control of the ESPCS (seed 001 sec. 4.2.5): on the documented
scenario (pressure steps 3-8-2 MPa, the bench file's nonlinearities on, noisy
transducers), the compound control follows the reference within the paper's +-0.037
MPa, at least 3x better than the PID, without overshoot past 1 %, and still so on a
worn pump; the adaptive leakage estimate finds the worn pump's extra leakage."""
from __future__ import annotations

import numpy as np
import pytest

from hydraulics_ctrl import servo_pump
from hydraulics_sim.plants.espcs.bench import ESPCSBench
from hydraulics_sim.plants.espcs.plant import ESPCSPlant

BENCH = ESPCSBench.from_config()
WORN = BENCH.with_effects(list(BENCH.enabled) + ["pump_leakage"])


@pytest.fixture(scope="module")
def runs():
    out = {}
    for rig_name, rig in (("nominal", BENCH), ("worn", WORN)):
        for name, controller in servo_pump.controllers(BENCH).items():
            out[rig_name, name] = (servo_pump.pressure_steps(controller, ESPCSPlant(rig), seed=3), controller)
    return out


@pytest.mark.parametrize("rig", ["nominal", "worn"])
def test_the_compound_control_follows_within_the_papers_bound_and_beats_the_pid(runs, rig):
    pid, compound = runs[rig, "pid"][0], runs[rig, "compound"][0]
    # the paper: +-0.12 MPa with PID, +-0.037 MPa with the compound control, no overshoot
    assert compound["accuracy_mpa"] <= 0.037 * 0.8
    assert pid["accuracy_mpa"] >= 3.0 * compound["accuracy_mpa"]
    assert compound["overshoot_pct"] <= 1.0
    # and it reached every level: the steady band is the transducers' noise, not an offset
    assert compound["steady_band_mpa"] < 0.02 and pid["steady_band_mpa"] < 0.02
    # the drive was not saturated: the comparison is of the control laws
    assert compound["max_current_a"] < BENCH.physics["current_limit_a"]


def test_the_reference_is_the_rate_limited_set_point_for_both(runs):
    trace = runs["nominal", "pid"][0]["reference"]
    slope = np.diff(trace) / 1e-3
    assert np.max(np.abs(slope)) == pytest.approx(servo_pump.RAMP_PA_S, rel=1e-9)
    assert np.array_equal(trace, runs["nominal", "compound"][0]["reference"])


def test_the_adaptive_estimate_finds_the_worn_pumps_leakage(runs):
    worn = runs["worn", "compound_adaptive"][1].leakage / BENCH.physics["pump_leakage_coefficient_m3_s_pa"]
    nominal = runs["nominal", "compound_adaptive"][1].leakage / BENCH.physics["pump_leakage_coefficient_m3_s_pa"]
    # the rig's pump leaks 1.3x; within the 30 s of held levels the estimate has taken up
    # more than half of that (it moves only while a level is held), and on the nominal
    # pump it stays within the flow the maps miss
    assert worn == pytest.approx(1.3, abs=0.1)        # the rig's pump: 1.3x the bench file's
    assert nominal == pytest.approx(1.0, abs=0.15)    # the bench file's pump
    assert runs["worn", "compound_adaptive"][0]["accuracy_mpa"] <= 0.037 * 0.8


def test_with_its_maps_the_feedforward_predicts_the_speed_that_holds_a_pressure():
    """The mapping compensation (dead zone (28), envelope (29)) is what the compound
    control adds over the mechanism model alone: at 8 MPa the pump holds at about three
    times the speed its laminar gaps alone need, and only with the maps does the
    feed-forward predict that speed (the PID's integral then carries almost nothing)."""
    shares = {}
    for maps in (True, False):
        controller = servo_pump.controllers(BENCH)["compound"]
        if not maps:
            controller.model.dead_zone = controller.model.envelope = 0.0
        trace = servo_pump.pressure_steps(controller, ESPCSPlant(BENCH), seed=4, levels=(8e6,), hold_s=6.0)["trace"]
        holding = float(np.mean(trace.true["motor_speed"][-1000:]))
        at = {"cylinder_pressure_2": trace.true["cylinder_pressure_2"][-1],
              "cylinder_position": trace.true["cylinder_position"][-1]}
        shares[maps] = (controller.model.speed_for(8e6, 0.0, at["cylinder_pressure_2"], controller.leakage, 0.0),
                        holding, controller.ki * controller.pid.integral)
    (full, holding, integral), (bare, _, bare_integral) = shares[True], shares[False]
    assert full == pytest.approx(holding, rel=0.05) and abs(integral) < 0.1 * holding
    assert bare < 0.7 * holding and bare_integral > 0.3 * holding
