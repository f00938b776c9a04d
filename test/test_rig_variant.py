"""The variant rig of the blinded benchmark differs from the diagnosis's model in the
ways it claims to (hydraulics_app.rig_recordings, issue 25 item 6): each test checks
one difference against its definition, so a variant that silently fell back to the
model (a shape key ignored, a delay not applied) fails here."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_app import rig_recordings as rr
from hydraulics_can.protocol import RigProtocol
from hydraulics_hil.paths import load_yaml
from hydraulics_sim.diagnosis.candidates import tolerances
from hydraulics_sim.plants.ep_bench.bench import Bench
from hydraulics_sim.plants.ep_bench.diagnosis import EPBenchDiagnosis
from hydraulics_sim.plants.ep_bench.layout import P


@pytest.fixture(scope="module")
def planned():
    base = load_yaml("ep_bench/bench.yaml")
    cases = rr.plan_cases(24, seed=7, types=rr.VARIANT_TYPES)
    return base, rr.plan_variant(cases, base, seed=7)


def test_nominal_values_are_drawn_inside_the_tolerances_and_differ_from_the_file(planned):
    base, cases = planned
    bands = tolerances(base, EPBenchDiagnosis(Bench.from_mapping(base)))
    for case in cases:
        nominal = case["variant"]["nominal"]
        assert set(nominal) == set(bands)
        for name, value in nominal.items():
            lo, hi = bands[name]
            assert lo < value < hi, (name, value, bands[name])
    # across cases the draws spread over the bands, not cluster at the file's value
    for name, (lo, hi) in bands.items():
        values = np.log([c["variant"]["nominal"][name] for c in cases])
        assert np.ptp(values) > 0.5 * (math.log(hi) - math.log(lo)), name


def test_effect_shapes_are_not_the_bench_files(planned):
    base, cases = planned
    effects = {}
    for case in cases:
        effects.update(case["variant"]["effect_parameters"])
    spool = effects["spool_friction"]
    assert spool["spool_stribeck_exponent"] < 1.25          # Tustin-like, not the Gaussian's 2
    ratio = spool["spool_static_friction"] / spool["spool_coulomb_friction"]
    file = base["effects"]["spool_friction"]
    assert ratio != pytest.approx(file["spool_static_friction"] / file["spool_coulomb_friction"], rel=1e-3)
    leak = effects["volumetric_loss"]
    assert leak["leak_turbulent"] > 0                        # a sqrt(p) share the polynomial lacks
    # the loss at the reference pressure is the scaled bench file's: the size is kept, the form changed
    case = next(c for c in cases if "volumetric_loss" in c["effects"])
    scale = case["effects"]["volumetric_loss"]
    leak = case["variant"]["effect_parameters"]["volumetric_loss"]
    p, w = rr.LEAK_REFERENCE_PA, rr.scenarios.NOMINAL_SPEED
    want = scale * (base["effects"]["volumetric_loss"]["leak_p"] * p + base["effects"]["volumetric_loss"]["leak_pw"] * p * w)
    got = leak["leak_p"] * p + leak["leak_pw"] * p * w + leak["leak_turbulent"] * math.sqrt(p)
    assert got == pytest.approx(want, rel=1e-9)
    # and the rig's bench file puts the shape in force (Bench.shape, not a key ignored)
    case = next(c for c in cases if "spool_friction" in c["effects"])
    bench = Bench.from_mapping(rr.rig_config(base, case))
    assert bench.shape["spool_stribeck_exponent"] == case["variant"]["effect_parameters"]["spool_friction"][
        "spool_stribeck_exponent"]
    assert bench.physics["bulk_modulus"] == case["variant"]["nominal"]["bulk_modulus"]
    # the cylinder seal's friction is LuGre's dynamic law, where every candidate is a static map,
    # and the rig's bench file puts it in force (the model's bristle state is then read)
    case = next(c for c in cases if "cylinder_friction" in c["effects"])
    seal = case["variant"]["effect_parameters"]["cylinder_friction"]
    presliding = seal["cylinder_coulomb_friction"] / seal["cylinder_bristle_stiffness"]
    assert rr.BRISTLE_DEFLECTION_M[0] <= presliding <= rr.BRISTLE_DEFLECTION_M[1]
    assert seal["cylinder_bristle_damping"] > 0
    p = Bench.from_mapping(rr.rig_config(base, case)).parameter_vector()
    assert p[P["cylinder_bristle_stiffness"]] == seal["cylinder_bristle_stiffness"]
    assert Bench.from_mapping(base).parameter_vector()[P["cylinder_bristle_stiffness"]] == 0.0


def test_a_hidden_delay_is_one_named_channel_beyond_the_latencies(planned):
    _base, cases = planned
    delayed = [c for c in cases if any(k.startswith("sensor_delay:") for k in c["effects"])]
    assert delayed
    for case in delayed:
        (key,) = [k for k in case["effects"] if k.startswith("sensor_delay:")]
        channel = key.split(":", 1)[1]
        delays = case["variant"]["delays_s"]
        assert rr.HIDDEN_DELAY_S[0] <= delays[channel] <= rr.HIDDEN_DELAY_S[1]
        assert all(d <= rr.CHANNEL_LATENCY_S[1] for ch, d in delays.items() if ch != channel)


def test_the_transducers_delay_colour_and_drift_as_drawn():
    protocol = RigProtocol()
    dt, n = 1e-3, 40000
    t = np.arange(n) * dt
    ramp = np.where(t > 1.0, 1.0e7, 0.0)            # a 100 bar step at 1 s on every channel
    columns = {"time": t} | {name: ramp.copy() for name in protocol.sensor_signal_names}
    ranges = {name: 4.51e7 for name in protocol.sensor_signal_names}
    variant = {"delays_s": {"pump_pressure": 5.4e-3}, "coloured_relative_std": 1e-3,
               "coloured_correlation_s": 0.003, "drift_relative": 0.0, "sensor_seed": 3}
    quiet = rr.variant_sensors(columns, variant | {"coloured_relative_std": 0.0}, protocol, ranges)
    step = np.flatnonzero(quiet["pump_pressure"] > 5e6)[0] * dt
    assert step == pytest.approx(1.0 + 5.4e-3, abs=1.5e-3)
    noisy = rr.variant_sensors(columns, variant, protocol, ranges)
    e = noisy["control_pressure"] - ramp
    assert np.std(e) == pytest.approx(1e-3 * 4.51e7, rel=0.15)
    # first-order low pass: lag-1 autocorrelation exp(-dt / tau)
    r1 = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert r1 == pytest.approx(math.exp(-dt / 0.003), abs=0.02)
    drifting = rr.variant_sensors(columns, variant | {"coloured_relative_std": 0.0, "drift_relative": 2e-3},
                                  protocol, ranges)
    end = drifting["swash_angle"][-1] - ramp[-1]
    assert abs(end) == pytest.approx(2e-3 * 4.51e7, rel=0.01)
    assert abs(drifting["swash_angle"][0]) < 1e-6 * 4.51e7   # from 0: a drift, not an offset
