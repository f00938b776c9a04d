"""The base class of an unmodelled-effect term, for every plant's registry (the EP
bench's is :mod:`hydraulics_sim.plants.ep_bench.effects`, the fixed pump line's in its ``model.py``).

An effect has a *size* (its ``parameters``, scaled together from their neutral values
by the gap diagnosis's fit) and may declare *shape* parameters (:class:`Shape`): how its
law bends, within physical bounds (a friction's static/Coulomb ratio and Stribeck curve,
a leakage's laminar/turbulent split, an air content's polytropic index). The diagnosis
fits size and shape together; :meth:`Effect.shaped` says how a shape sets the parameters.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar


@dataclass(frozen=True)
class Shape:
    """One shape parameter of an effect: its physical bounds [unit], searched in log
    when ``log``; what it does is the effect's :meth:`Effect.shaped`."""

    unit: str
    low: float
    high: float
    log: bool = False
    doc: str = ""

    def __post_init__(self) -> None:
        if not self.low < self.high or (self.log and self.low <= 0.0):
            raise ValueError(f"shape bounds [{self.low}, {self.high}] must rise (and be > 0 in log)")


class Effect:
    """Base class. ``parameters``: name -> neutral value (switches the effect off);
    ``enters``: where it acts (shown to users and in the gap report); ``shapes``: its
    shape parameters; ``shape_slots``: parameters outside ``parameters`` its shape sets
    (a Stribeck exponent: not scaled with the size)."""

    name: ClassVar[str]
    kind: ClassVar[str] = "model"
    enters: ClassVar[str]
    source: ClassVar[str]
    parameters: ClassVar[dict[str, float]]
    shapes: ClassVar[dict[str, Shape]] = {}
    shape_slots: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def neutral(cls) -> dict[str, float]:
        return dict(cls.parameters)

    @classmethod
    def shape_of(cls, reference: Mapping[str, float], slots: Mapping[str, float]) -> dict[str, float]:
        """The shape of the effect at ``reference`` (its parameters at the bench file's
        size) with the shape slots at ``slots``: the fit's starting shape."""
        return {}

    @classmethod
    def shaped(cls, reference: Mapping[str, float], shape: Mapping[str, float],
               slots: Mapping[str, float]) -> tuple[dict[str, float], dict[str, float]]:
        """The effect with ``shape``: (its parameters at scale 1, scaled with the size as
        ``reference`` is; the shape slots' values, not scaled). The size stays what
        ``reference`` has (e.g. a friction's Coulomb force), so that a scale keeps its
        meaning."""
        return dict(reference), {}


def registrar(registry: dict[str, type[Effect]], slots: Mapping[str, int], where: str):
    """A class decorator that adds a model effect to ``registry`` under its name, once its
    parameter and shape slots are all in ``slots`` (the plant's parameter names; ``where``
    names their layout file in the error)."""
    def register(cls: type[Effect]) -> type[Effect]:
        if cls.kind == "model":
            unknown = [k for k in (*cls.parameters, *cls.shape_slots) if k not in slots]
            if unknown:
                raise ValueError(f"effect {cls.name!r}: {unknown} are not model parameters ({where})")
        registry[cls.name] = cls
        return cls
    return register


def parse_effects(raw: Mapping, registry: Mapping[str, type[Effect]], source: str, plant: str,
                    effects: list[str] | None = None) -> tuple[dict[str, dict[str, float]], tuple[str, ...]]:
    """A bench file's ``effects`` (effect -> its parameters at scale 1) and the effects the
    sim has on (``enabled_effects``, or ``effects`` in their place), checked against the
    plant's ``registry``.

    Raises:
        ValueError: naming ``source`` and the effect or parameter that is not the plant's
        (``plant``: its name in the message)."""
    settings = {}
    for name, values in (raw.get("effects") or {}).items():
        if name not in registry or not isinstance(values, Mapping):
            raise ValueError(f"{source}: effects: {name!r} is not an effect of the {plant} "
                             f"({', '.join(registry)}) with its parameters")
        unknown = [k for k in values if k not in registry[name].parameters]
        if unknown:
            raise ValueError(f"{source}: effects: {name}: unknown parameters {unknown}")
        settings[name] = {k: float(v) for k, v in values.items()}
    enabled = tuple(raw.get("enabled_effects") or ()) if effects is None else tuple(effects)
    unknown = [e for e in enabled if e not in registry]
    if unknown:
        raise ValueError(f"{source}: enabled effects {unknown} are not effects of the {plant} "
                         f"({', '.join(registry)})")
    return settings, enabled
