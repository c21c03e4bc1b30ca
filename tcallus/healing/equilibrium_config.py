"""The ``[equilibrium]`` configuration section: when the daily loop stops early
because the callus has settled.
"""
from __future__ import annotations

from dataclasses import dataclass

from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

__all__ = ["EquilibriumConfig"]


@register_section("equilibrium")
@dataclass(frozen=True)
class EquilibriumConfig(Section):
    """Early stop when the callus has settled."""

    _prefix = "equilibrium"

    enabled: bool = param(True, "Stop before model.max_days once the changes over the window "
                          "are below both tolerances.")
    window_days: int = param(5, "Length of the window over which changes are measured.", "days",
                             min=1)
    ifs_tol: float = param(1e-4, "Maximum change of the interfragmentary strain over the window.",
                           "strain, dimensionless", min=0.0)
    fraction_tol: float = param(1e-3, "Maximum change of any region-averaged tissue fraction over "
                                "the window.", "volume fraction, dimensionless", min=0.0)
    min_days: int = param(10, "Never stop before this day.", "days", min=0)
