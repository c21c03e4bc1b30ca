r"""Deviatoric (octahedral shear) strain alone, as tested by Isaksson et al. (2006).

Isaksson et al. (2006, J Biomech 39:1507) ran Prendergast's rule with the
fluid-velocity term removed. Their limits were not retrieved here; the
defaults are Prendergast's bands on ``S = gamma / a`` with ``a = 0.0375``
(Huiskes et al. 1997) written as octahedral shear strain limits (upper
limits inclusive)::

    gamma > 0.1125                       fibrous        (S > 3)
    0.0375    < gamma <= 0.1125          cartilage      (1 < S <= 3)
    0.0100125 < gamma <= 0.0375          immature bone  (0.267 < S <= 1)
    0.000375  < gamma <= 0.0100125       mature bone    (0.01 < S <= 0.267)
    gamma <= 0.000375                    resorption

``gamma`` is the octahedral shear strain (2/3) sqrt((e1-e2)^2 + (e2-e3)^2 +
(e3-e1)^2) of the tensor principal strains.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Mapping

import numpy as np

from .base import RuleResult, check_positive, five_bands
from tcallus.config.registry import register_section
from tcallus.config.schema import Section, check_order, param

_A = 0.0375


@dataclass(frozen=True)
class DeviatoricParams:
    """Octahedral shear strain limits (dimensionless); see the module docstring."""

    resorption_max: float = 0.01 * _A
    mature_bone_max: float = 0.267 * _A
    immature_bone_max: float = 1.0 * _A
    cartilage_max: float = 3.0 * _A

    def __post_init__(self):
        names = [f.name for f in fields(self)]
        check_positive("DeviatoricParams", **{n: getattr(self, n) for n in names})
        for lo, hi in zip(names[:-1], names[1:]):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"DeviatoricParams.{hi}={getattr(self, hi):g} must be > "
                                 f"{lo}={getattr(self, lo):g} (limits must increase)")

    @property
    def thresholds(self) -> tuple[float, float, float, float]:
        return (self.resorption_max, self.mature_bone_max, self.immature_bone_max,
                self.cartilage_max)


DEFAULT_PARAMS = DeviatoricParams()

def classify(gamma, params: DeviatoricParams = DEFAULT_PARAMS) -> np.ndarray:
    """Tissue code of each octahedral shear strain (upper limits inclusive)."""
    return five_bands(gamma, params.thresholds, "deviatoric: octahedral shear strain")


class DeviatoricRule:
    """Octahedral shear strain alone (module docstring)."""

    name = "deviatoric"
    stimuli = ("octahedral_shear_strain",)

    def __init__(self, params: DeviatoricParams = DEFAULT_PARAMS):
        self.params = params

    @classmethod
    def from_config(cls, section=None) -> "DeviatoricRule":
        return cls(DEFAULT_PARAMS if section is None else section.params())

    def regulate(self, stimuli: Mapping[str, np.ndarray]) -> RuleResult:
        g = np.asarray(stimuli["octahedral_shear_strain"], dtype=float)
        return RuleResult(codes=classify(g, self.params))

    def parameters_used(self) -> dict:
        return {"theory": self.name, **{f.name: getattr(self.params, f.name)
                                        for f in fields(self.params)}}


# configuration section ([regulation.deviatoric]) -----------------------------------------------
_DV = DEFAULT_PARAMS  #: the defaults of the section's keys


@register_section("regulation.deviatoric")
@dataclass(frozen=True)
class DeviatoricConfig(Section):
    """Octahedral shear strain alone (Isaksson et al. 2006); defaults: Prendergast's
    bands times a = 0.0375 (the paper's own limits were not retrieved).

    Bands (upper limits inclusive): gamma > cartilage_max fibrous, >
    immature_bone_max cartilage, > mature_bone_max immature bone, >
    resorption_max mature bone, otherwise resorption.
    """

    _prefix = "regulation.deviatoric"

    resorption_max: float = param(_DV.resorption_max, "Octahedral shear strain at or below "
                                  "which bone resorbs (0.01 x 0.0375).",
                                  "octahedral shear strain, dimensionless", min=0.0, max=1.0,
                                  min_exclusive=True)
    mature_bone_max: float = param(_DV.mature_bone_max, "Upper limit of mature bone "
                                   "(0.267 x 0.0375).", "octahedral shear strain, dimensionless",
                                   min=0.0, max=1.0, min_exclusive=True)
    immature_bone_max: float = param(_DV.immature_bone_max, "Upper limit of immature bone "
                                     "(1 x 0.0375).", "octahedral shear strain, dimensionless",
                                     min=0.0, max=1.0, min_exclusive=True)
    cartilage_max: float = param(_DV.cartilage_max, "Upper limit of cartilage (3 x 0.0375); "
                                 "above: fibrous.", "octahedral shear strain, dimensionless",
                                 min=0.0, max=1.0, min_exclusive=True)

    _ORDER = ("resorption_max", "mature_bone_max", "immature_bone_max", "cartilage_max")

    def _cross_check(self) -> None:
        check_order(self, self._ORDER, decreasing=False, what="limits",
                    unit="octahedral shear strain, dimensionless")

    def params(self) -> DeviatoricParams:
        return DeviatoricParams(**{k: getattr(self, k) for k in self._ORDER})
