"""The excavator's unmodelled-effect terms (issue 27): name -> class, as the EP bench's
registry (:mod:`hydraulics_sim.plants.ep_bench.effects`). Each names parameter slots of
:data:`layout.PARAMETERS` whose neutral value switches it off exactly; a bench file's
``effects`` gives their values at scale 1 and ``enabled_effects`` switches them on
(:func:`bench.from_mapping`).

- ``fc_friction``, ``pc_friction``: the compensator spools' static and Coulomb friction
  with the Stribeck effect (the seed's Karnopp friction in (4); the paper's model has it,
  the sim's nominal model does not, so that a rig's friction is a finding);
- ``swash_friction``: Coulomb friction of the swash plate's bearings and slippers, on the
  control piston (the grey-box balance (6)/(7) has none);
- ``compensator_leakage``: worn FC/PC lands, laminar leakage from the outlet into the
  control chamber (beyond the FC's own land leakage (3));
- ``entrained_air``: every pressure build-up (1) with the mixture's bulk modulus;
- ``ls_line_delay``: the LS line from the shuttle network to the FC as a first-order lag.

A sensor's own delay is the diagnosis's per-channel ``sensor_delay`` candidate, not a term
of the model.
"""
from __future__ import annotations

from hydraulics_sim.effect import Effect, Shape, registrar
from hydraulics_sim.plants.ep_bench import effects as ep_effects
from hydraulics_sim.plants.ep_bench.effects import _ratio
from hydraulics_sim.plants.excavator.layout import P

EFFECTS: dict[str, type[Effect]] = {}


register_effect = registrar(EFFECTS, P, "hydraulics_sim/plants/excavator/layout.py")


class _SpoolFriction(Effect):
    """Static and Coulomb friction of one compensator spool, (4): the size is the Coulomb
    force; the shape the breakaway ratio and the Stribeck velocity."""

    spool: str
    source = "seed 000 (4): Karnopp friction with the Stribeck effect"
    shapes = {"static_to_coulomb": Shape("1", 1.0, 3.0, doc="breakaway over sliding friction, F_s / F_c"),
              "stribeck_velocity": Shape("m/s", 5e-4, 5e-2, log=True, doc="v_s of exp(-(v/v_s)^2)")}

    @classmethod
    def shape_of(cls, reference, slots):
        s = cls.spool
        return {"static_to_coulomb": _ratio(reference[f"{s}_static_friction"], reference[f"{s}_coulomb_friction"]),
                "stribeck_velocity": slots[f"{s}_stribeck_velocity"]}

    @classmethod
    def shaped(cls, reference, shape, slots):
        s = cls.spool
        out = dict(reference)
        out[f"{s}_static_friction"] = shape["static_to_coulomb"] * reference[f"{s}_coulomb_friction"]
        return out, {f"{s}_stribeck_velocity": shape["stribeck_velocity"]}


@register_effect
class FCFriction(_SpoolFriction):
    name = "fc_friction"
    spool = "fc"
    enters = "the flow compensator spool's force balance (4): static, Coulomb and Stribeck friction"
    parameters = {"fc_static_friction": 0.0, "fc_coulomb_friction": 0.0}
    shape_slots = ("fc_stribeck_velocity",)


@register_effect
class PCFriction(_SpoolFriction):
    name = "pc_friction"
    spool = "pc"
    enters = "the pressure compensator spool's force balance (4): static, Coulomb and Stribeck friction"
    parameters = {"pc_static_friction": 0.0, "pc_coulomb_friction": 0.0}
    shape_slots = ("pc_stribeck_velocity",)


@register_effect
class SwashFriction(Effect):
    name = "swash_friction"
    enters = "the control piston's force balance with (6)/(7): Coulomb friction of the swash plate"
    source = "beyond the seed: its grey-box balance has no friction"
    parameters = {"swash_coulomb_friction": 0.0}


@register_effect
class CompensatorLeakage(Effect):
    name = "compensator_leakage"
    enters = "the control chamber's pressure build-up (1): laminar leakage from the outlet past worn lands"
    source = "seed 000 (3): annular leakage, here of worn FC/PC lands"
    parameters = {"compensator_leakage": 0.0}


# the oil's: the EP bench's effect on the same slots (air_fraction, air_polytropic_index)
register_effect(ep_effects.EntrainedAir)


@register_effect
class LSLineDelay(Effect):
    name = "ls_line_delay"
    enters = "the LS pressure at the FC's spring chamber: the line from the shuttle network as a first-order lag"
    source = "beyond the seed (its LS pressure is the highest port's, instantly)"
    parameters = {"ls_line_time_constant": 0.0}
