"""Registry of unmodelled-effect terms: name -> class.

Each effect is a named term with parameters whose *neutral* value switches it
off exactly (the term is multiplied by, or is, that parameter). ``model``
effects enter the compiled right-hand side where the physics puts them (a
force, torque or flow balance of :mod:`hydraulics_sim.plants.ep_bench.model`);
``sensor`` effects act on the measured signals (:class:`SensorModel`).

Add one by writing a class and decorating it with :func:`register_effect`:
a model effect names existing parameter slots (for instance a "worn valve"
that combines leak area and overlap); a sensor effect implements ``apply``.
The gap diagnosis enumerates :data:`EFFECTS` as its candidates.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.effect import Effect, Shape
from hydraulics_sim.plants.ep_bench.model import JIT
from hydraulics_sim.plants.ep_bench.layout import P

__all__ = ["EFFECTS", "Effect", "Shape", "register_effect"]


EFFECTS: dict[str, type[Effect]] = {}


def register_effect(cls: type[Effect]) -> type[Effect]:
    """Class decorator: add ``cls`` to :data:`EFFECTS` under ``cls.name``."""
    if cls.kind == "model":
        unknown = [k for k in (*cls.parameters, *cls.shape_slots) if k not in P]
        if unknown:
            raise ValueError(f"effect {cls.name!r}: {unknown} are not model parameters "
                             f"(hydraulics_sim/plants/ep_bench/layout.py)")
    EFFECTS[cls.name] = cls
    return cls


def _ratio(a: float, b: float, default: float = 1.0) -> float:
    """a / b, or ``default`` where b is 0."""
    return a / b if b != 0.0 else default


@register_effect
class SpoolFriction(Effect):
    name = "spool_friction"
    enters = "spool force balance, seed 002 (12b): Stribeck-type friction F_d"
    source = "seed 002 (12b), Fig. 5"
    parameters = {"spool_static_friction": 0.0, "spool_coulomb_friction": 0.0, "spool_stribeck_coefficient": 0.0}
    shapes = {"static_to_coulomb": Shape("1", 1.0, 3.0, doc="breakaway over sliding friction, F_h / F_c"),
              "stribeck_factor": Shape("1", 0.1, 10.0, log=True,
                                       doc="x the Stribeck coefficient (1 / v_s^2: the curve's width)"),
              "stribeck_exponent": Shape("1", 0.5, 2.0, doc="delta of exp(-(v/v_s)^delta): 2 Gaussian, 1 Tustin "
                                                             "(Armstrong-Helouvry 1994: 0.5 .. 2)")}
    shape_slots = ("spool_stribeck_exponent",)

    @classmethod
    def shape_of(cls, reference, slots):
        return {"static_to_coulomb": _ratio(reference["spool_static_friction"], reference["spool_coulomb_friction"]),
                "stribeck_factor": 1.0, "stribeck_exponent": slots["spool_stribeck_exponent"]}

    @classmethod
    def shaped(cls, reference, shape, slots):
        out = dict(reference)
        out["spool_static_friction"] = shape["static_to_coulomb"] * reference["spool_coulomb_friction"]
        out["spool_stribeck_coefficient"] = shape["stribeck_factor"] * reference["spool_stribeck_coefficient"]
        return out, {"spool_stribeck_exponent": shape["stribeck_exponent"]}


@register_effect
class SwashFriction(Effect):
    name = "swash_friction"
    enters = "swash plate torque balance, seed 002 (4a): Coulomb term k_c sign(omega_s)"
    source = "seed 002 (4a)"
    parameters = {"swash_coulomb_friction": 0.0}


@register_effect
class ValveDeadband(Effect):
    name = "valve_deadband"
    enters = "control valve flow, seed 002 (8): overlap gamma and small leak opening in the dead band"
    source = "seed 002 (8), Fig. 4"
    parameters = {"valve_overlap": 0.0, "valve_leak_area": 0.0}
    shapes = {"leak_area_factor": Shape("1", 0.25, 4.0, log=True,
                                        doc="x the leak opening in the dead band, the overlap being the size")}

    @classmethod
    def shape_of(cls, reference, slots):
        return {"leak_area_factor": 1.0}

    @classmethod
    def shaped(cls, reference, shape, slots):
        return dict(reference, valve_leak_area=shape["leak_area_factor"] * reference["valve_leak_area"]), {}


@register_effect
class VolumetricLoss(Effect):
    name = "volumetric_loss"
    enters = "pump flow balance, seed 002 (9): leakage q_l(p_h, omega_c) rising with pressure"
    source = "seed 002 (9), Fig. 3"
    parameters = {"leak_p": 0.0, "leak_pw": 0.0, "leak_w": 0.0, "leak_turbulent": 0.0}
    # the split is set at a reference point (any point spans the same family of curves)
    REFERENCE_PRESSURE = 2.0e7      # Pa
    REFERENCE_SPEED = 157.08        # rad/s (1500 rpm)
    shapes = {"laminar_share": Shape("1", 0.2, 1.0, doc="laminar share of the leakage at 200 bar, 1500 rpm; the "
                                                         "rest through a turbulent gap, c_t sqrt(p)")}

    @classmethod
    def _laminar(cls, reference) -> float:
        p, w = cls.REFERENCE_PRESSURE, cls.REFERENCE_SPEED
        return reference["leak_p"] * p + reference["leak_pw"] * p * w + reference["leak_w"] * w

    @classmethod
    def shape_of(cls, reference, slots):
        laminar = cls._laminar(reference)
        turbulent = reference["leak_turbulent"] * math.sqrt(cls.REFERENCE_PRESSURE)
        return {"laminar_share": _ratio(laminar, laminar + turbulent, default=1.0)}

    @classmethod
    def shaped(cls, reference, shape, slots):
        share = shape["laminar_share"]
        laminar = cls._laminar(reference)
        total = laminar + reference["leak_turbulent"] * math.sqrt(cls.REFERENCE_PRESSURE)
        k = share * total / laminar if laminar > 0.0 else 0.0
        out = {key: k * reference[key] for key in ("leak_p", "leak_pw", "leak_w")}
        out["leak_turbulent"] = (1.0 - share) * total / math.sqrt(cls.REFERENCE_PRESSURE)
        return out, {}


@register_effect
class TorqueLoss(Effect):
    name = "torque_loss"
    enters = "shaft torque balance, seed 002 (4b), (6): T_d(p_h, omega_c)"
    source = "seed 002 (6), Fig. 3"
    parameters = {"torque_loss_0": 0.0, "torque_loss_w": 0.0, "torque_loss_p": 0.0, "torque_loss_pw": 0.0}
    shapes = {"speed_term_factor": Shape("1", 0.33, 3.0, log=True, doc="x the speed term c_w"),
              "pressure_term_factor": Shape("1", 0.33, 3.0, log=True, doc="x the pressure terms c_p, c_pw")}

    @classmethod
    def shape_of(cls, reference, slots):
        return {"speed_term_factor": 1.0, "pressure_term_factor": 1.0}

    @classmethod
    def shaped(cls, reference, shape, slots):
        return dict(reference, torque_loss_w=shape["speed_term_factor"] * reference["torque_loss_w"],
                    torque_loss_p=shape["pressure_term_factor"] * reference["torque_loss_p"],
                    torque_loss_pw=shape["pressure_term_factor"] * reference["torque_loss_pw"]), {}


@register_effect
class FlowForces(Effect):
    name = "flow_forces"
    enters = "spool force balance, seed 002 (13): jet force 2 alpha_v cos(phi_jet) A dp"
    source = "seed 002 (13); jet angle 69 deg from seed 000"
    parameters = {"flow_force_factor": 0.0}


@register_effect
class FeedbackOffset(Effect):
    name = "feedback_offset"
    enters = "feedback spring force, seed 002 (14): offset F_0 (asymmetry of the EP map (15))"
    source = "seed 002 (14), (15)"
    parameters = {"feedback_offset_force": 0.0}


@register_effect
class EntrainedAir(Effect):
    name = "entrained_air"
    enters = "every pressure build-up equation: pressure-dependent effective bulk modulus"
    source = "Merritt, Hydraulic Control Systems, sec. 2.5"
    parameters = {"air_fraction": 0.0}
    shapes = {"polytropic_index": Shape("1", 1.0, 1.4, doc="n of the air's compression: 1 isothermal, 1.4 adiabatic")}
    shape_slots = ("air_polytropic_index",)

    @classmethod
    def shape_of(cls, reference, slots):
        return {"polytropic_index": slots["air_polytropic_index"]}

    @classmethod
    def shaped(cls, reference, shape, slots):
        return dict(reference), {"air_polytropic_index": shape["polytropic_index"]}


@register_effect
class CylinderFriction(Effect):
    name = "cylinder_friction"
    enters = "cylinder force balance: Stribeck friction"
    source = "seed 001 sec. 4.2.4 (measured friction vs velocity)"
    parameters = {"cylinder_coulomb_friction": 0.0, "cylinder_static_friction": 0.0}
    shapes = {"static_to_coulomb": Shape("1", 1.0, 3.0, doc="breakaway over sliding friction, F_s / F_c"),
              "stribeck_velocity": Shape("m/s", 1.0e-3, 0.1, log=True, doc="v_s of the Stribeck curve"),
              "stribeck_exponent": Shape("1", 0.5, 2.0, doc="delta of exp(-|v/v_s|^delta): 2 Gaussian, 1 Tustin")}
    shape_slots = ("cylinder_stribeck_velocity", "cylinder_stribeck_exponent")

    @classmethod
    def shape_of(cls, reference, slots):
        return {"static_to_coulomb": _ratio(reference["cylinder_static_friction"],
                                            reference["cylinder_coulomb_friction"]),
                "stribeck_velocity": slots["cylinder_stribeck_velocity"],
                "stribeck_exponent": slots["cylinder_stribeck_exponent"]}

    @classmethod
    def shaped(cls, reference, shape, slots):
        out = dict(reference, cylinder_static_friction=shape["static_to_coulomb"]
                   * reference["cylinder_coulomb_friction"])
        return out, {"cylinder_stribeck_velocity": shape["stribeck_velocity"],
                     "cylinder_stribeck_exponent": shape["stribeck_exponent"]}


@register_effect
class CylinderLeakage(Effect):
    name = "cylinder_leakage"
    enters = "cylinder chamber flow balances, seed 001 sec. 3.4: C_ip (p1 - p2), C_ep p"
    source = "seed 001 sec. 3.4"
    parameters = {"cylinder_internal_leakage": 0.0, "cylinder_external_leakage": 0.0}
    shapes = {"external_to_internal": Shape("1", 0.0, 1.0, doc="C_ep / C_ip: leakage to tank beside the piston's")}

    @classmethod
    def shape_of(cls, reference, slots):
        return {"external_to_internal": _ratio(reference["cylinder_external_leakage"],
                                               reference["cylinder_internal_leakage"], default=0.0)}

    @classmethod
    def shaped(cls, reference, shape, slots):
        return dict(reference, cylinder_external_leakage=shape["external_to_internal"]
                    * reference["cylinder_internal_leakage"]), {}


@register_effect
class DriveSpeedRipple(Effect):
    name = "drive_speed_ripple"
    enters = "pump shaft speed: omega_c (1 + a sin(k theta_c)), k per revolution (flow, torque, shaft angle)"
    source = "seed 001 (servo speed fluctuation)"
    parameters = {"speed_ripple_amplitude": 0.0}


class SensorEffect(Effect):
    kind = "sensor"

    @classmethod
    def apply(cls, values: np.ndarray, settings: dict[str, float], dt: float, ranges: np.ndarray,
              rng: np.random.Generator) -> np.ndarray:
        """Transform measured signals ``values`` (T, n_signals); ``ranges`` (n_signals, 2).
        May work in place (``values`` is the chain's own array) and returns the result."""
        raise NotImplementedError


@register_effect
class SensorDelay(SensorEffect):
    name = "sensor_delay"
    enters = "every measured signal: transport delay (whole samples)"
    source = "bench electronics"
    parameters = {"delay_s": 0.0}

    @classmethod
    def apply(cls, values, settings, dt, ranges, rng):
        n = int(round(settings["delay_s"] / dt))
        if n <= 0:
            return values
        values[n:] = values[:-n]   # (numpy copies overlapping slices as if through a buffer)
        values[:n] = values[0]     # rows before n are untouched by the shift
        return values


@register_effect
class SensorNoise(SensorEffect):
    name = "sensor_noise"
    enters = "every measured signal: white Gaussian noise, std = relative_std * signal range"
    source = "bench electronics"
    parameters = {"relative_std": 0.0}

    @classmethod
    def apply(cls, values, settings, dt, ranges, rng):
        relative_std = settings["relative_std"]
        if not relative_std > 0.0:   # (0, negative or NaN: off; the signal table's ranges are positive)
            return values
        std = relative_std * (ranges[:, 1] - ranges[:, 0])
        _add_scaled(values, standard_normal(rng, values.size), std)
        return values


# Below this many draws, numpy's ziggurat (one call) is quicker than the transform's passes
# (the sim node draws one sample's 12 at a time).
BOX_MULLER_MIN_DRAWS = 1024


def standard_normal(rng: np.random.Generator, size: int) -> np.ndarray:
    """``size`` independent standard normal draws (float32 for large ``size``).

    Large sizes by the Box-Muller transform (Box, Muller, Ann. Math. Statist. 29 (1958)
    610-611: ``sqrt(-2 ln u) (cos 2 pi v, sin 2 pi v)`` of two uniforms on (0, 1] x [0, 1),
    exact), numpy's float32 log/sin/cos running vectorised: 5.5 ns per draw on the VM of
    session 13 against 10.9 for ``rng.standard_normal`` (float64 ziggurat; float32 9.8).
    Both uniforms of a pair come as 24-bit fractions of one raw 64-bit word of ``rng``'s
    bit generator (``random_raw``: one call instead of two float32 ``random`` calls, which
    draw a 32-bit word per uniform; 2 x 47 against 53 us for 12,000 pairs here); 24 bits
    bound a draw to 5.77 sigma (a sensor's noise beyond it: 8e-9 of the samples)."""
    if size < BOX_MULLER_MIN_DRAWS:
        return rng.standard_normal(size)
    half = (size + 1) // 2
    radius = np.empty(half, dtype=np.float32)
    draws = np.empty(2 * half, dtype=np.float32)
    _uniform_pairs(rng.bit_generator.random_raw(half), radius, draws[half:])
    np.log(radius, out=radius)
    np.cos(draws[half:], out=draws[:half])
    np.sin(draws[half:], out=draws[half:])
    _scale_by_radius(radius, draws)
    return draws[:size]


_FRACTION_24 = np.float32(2.0 ** -24)
_ANGLE_24 = np.float32(2.0 * math.pi * 2.0 ** -24)
_LOW_24 = np.uint64(0xFFFFFF)
_HIGH_SHIFT = np.uint64(40)


@nb.njit(**JIT)
def _uniform_pairs(raw, radius, angle):
    """From each 64-bit word: ``radius`` = (top 24 bits + 1) 2^-24 on (0, 1] (the log stays
    finite), ``angle`` = (low 24 bits) 2 pi 2^-24 on [0, 2 pi), float32 (both exact)."""
    for k in range(raw.shape[0]):
        bits = raw[k]
        radius[k] = np.float32((bits >> _HIGH_SHIFT) + np.uint64(1)) * _FRACTION_24
        angle[k] = np.float32(bits & _LOW_24) * _ANGLE_24


@nb.njit(**JIT)
def _scale_by_radius(log_u, draws):
    """``draws[k] *= sqrt(-2 log_u[k])``, ``draws[h + k]`` likewise (h = log_u's length):
    the Box-Muller radius on its cos and sin halves, one pass."""
    h = log_u.shape[0]
    for k in range(h):
        r = np.sqrt(np.float32(-2.0) * log_u[k])
        draws[k] *= r
        draws[h + k] *= r


@nb.njit(**JIT)
def _add_scaled(values, noise, std):
    """``values[t, j] += std[j] * noise[t n + j]`` in place, one pass (numpy: a product
    array and an add)."""
    n = values.shape[1]
    for t in range(values.shape[0]):
        for j in range(n):
            values[t, j] += std[j] * noise[t * n + j]


@register_effect
class SensorQuantisation(SensorEffect):
    name = "sensor_quantisation"
    enters = "every measured signal: ADC with the given bits over the signal range (0 = off)"
    source = "bench electronics"
    parameters = {"bits": 0.0}

    @classmethod
    def apply(cls, values, settings, dt, ranges, rng):
        bits = int(settings["bits"])
        if bits <= 0:
            return values
        lsb = (ranges[:, 1] - ranges[:, 0]) / (2 ** bits - 1)
        _quantise(values, np.ascontiguousarray(ranges[:, 0]), lsb, 1.0 / lsb)   # (contiguous: a strided lo
        # keeps the loop from vectorising, 3x slower)
        return values


@nb.njit(**JIT)
def _quantise(values, lo, lsb, per_lsb):
    """``lo + round((v - lo) / lsb) lsb`` (round half to even) in place, one pass, the
    division as a product with ``per_lsb = 1 / lsb`` (in numpy five passes: 30 of 250 ns
    per sample of the sensor chain; one pass dividing 19, multiplying 7)."""
    for t in range(values.shape[0]):
        for j in range(values.shape[1]):
            values[t, j] = lo[j] + np.rint((values[t, j] - lo[j]) * per_lsb[j]) * lsb[j]
