"""The base class of an unmodelled-effect term, for every plant's registry (the EP
bench's is :mod:`hydraulics_sim.effects`, the fixed pump line's in its ``model.py``)."""
from __future__ import annotations

from typing import ClassVar


class Effect:
    """Base class. ``parameters``: name -> neutral value (switches the effect off);
    ``enters``: where it acts (shown to users and in the gap report)."""

    name: ClassVar[str]
    kind: ClassVar[str] = "model"
    enters: ClassVar[str]
    source: ClassVar[str]
    parameters: ClassVar[dict[str, float]]

    @classmethod
    def neutral(cls) -> dict[str, float]:
        return dict(cls.parameters)
