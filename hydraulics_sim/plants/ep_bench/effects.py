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


from hydraulics_sim.effect import Effect, Shape, registrar
from hydraulics_sim.plants.ep_bench.layout import P
from hydraulics_sim.sensors import BOX_MULLER_MIN_DRAWS, SENSOR_EFFECTS, standard_normal  # noqa: F401

__all__ = ["EFFECTS", "Effect", "Shape", "register_effect"]


EFFECTS: dict[str, type[Effect]] = {}


register_effect = registrar(EFFECTS, P, "hydraulics_sim/plants/ep_bench/layout.py")
"""Class decorator: add ``cls`` to :data:`EFFECTS` under ``cls.name``."""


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


# the sensor effects of the rig's transducers (hydraulics_sim.sensors), in the chain's order
for _sensor_effect in SENSOR_EFFECTS.values():
    register_effect(_sensor_effect)
