"""The configuration sections of the mechano-regulation: ``[regulation]`` (the
rule and the tissue-property update) and ``[regulation.prendergast]`` (the
parameters of :class:`~tcallus.healing.regulation.PrendergastRule`).

The other theories declare their sections in their own modules
(:mod:`tcallus.healing.theories`); all register with
:func:`tcallus.config.registry.register_section`.
"""
from __future__ import annotations

from dataclasses import dataclass

from tcallus.config.registry import register_section
from tcallus.config.schema import ConfigError, Section, check_order, param, show, suggest
from tcallus.healing.materials import PERM_MIXING
from tcallus.healing.regulation import DEFAULT_PARAMS, THEORIES, RegulationParams
from tcallus.healing.theories import user as _user_rule
from tcallus.poro.stimuli import VELOCITY_DEFINITIONS

__all__ = ["PrendergastConfig", "RegulationConfig"]

_REG = DEFAULT_PARAMS  #: the defaults of the section's keys


@register_section("regulation.prendergast")
@dataclass(frozen=True)
class PrendergastConfig(Section):
    """Prendergast et al. (1997) rule S = gamma/a + v/b, limits of Huiskes et al. (1997).

    Bands: S > fibrous_above fibrous tissue, > cartilage_above cartilage,
    > immature_bone_above immature bone, > mature_bone_above mature bone,
    otherwise resorption.
    """

    _prefix = "regulation.prendergast"

    a: float = param(_REG.a, "Normaliser of the maximum octahedral shear strain gamma.",
                     "octahedral shear strain, dimensionless", min=0.0, min_exclusive=True)
    b: float = param(_REG.b_um_per_s, "Normaliser of the interstitial fluid velocity v.", "um/s",
                     min=0.0, min_exclusive=True)
    fibrous_above: float = param(_REG.cartilage_max, "S above this: fibrous tissue.",
                                 "stimulus S, dimensionless", min=0.0, min_exclusive=True)
    cartilage_above: float = param(_REG.immature_bone_max,
                                   "S above this (up to fibrous_above): cartilage.",
                                   "stimulus S, dimensionless", min=0.0, min_exclusive=True)
    immature_bone_above: float = param(_REG.mature_bone_max,
                                       "S above this (up to cartilage_above): immature bone.",
                                       "stimulus S, dimensionless", min=0.0, min_exclusive=True)
    mature_bone_above: float = param(_REG.resorption_max,
                                     "S above this (up to immature_bone_above): mature bone; "
                                     "at or below: resorption.",
                                     "stimulus S, dimensionless", min=0.0, min_exclusive=True)

    _ORDER = ("fibrous_above", "cartilage_above", "immature_bone_above", "mature_bone_above")

    def _cross_check(self) -> None:
        check_order(self, self._ORDER, decreasing=True, what="thresholds",
                    unit="stimulus S, dimensionless")

    def thresholds(self) -> tuple[float, float, float, float]:
        """(fibrous_above, cartilage_above, immature_bone_above, mature_bone_above)."""
        return tuple(getattr(self, k) for k in self._ORDER)

    def params(self) -> RegulationParams:
        """The equivalent :class:`~tcallus.healing.regulation.RegulationParams`."""
        return RegulationParams(
            a=self.a, b_um_per_s=self.b, resorption_max=self.mature_bone_above,
            mature_bone_max=self.immature_bone_above, immature_bone_max=self.cartilage_above,
            cartilage_max=self.fibrous_above)


@register_section("regulation")
@dataclass(frozen=True)
class RegulationConfig(Section):
    """Mechano-regulation: the rule (theory) and the tissue-property update.

    Each theory's parameters are in its own section [regulation.<theory>].
    """

    _prefix = "regulation"

    theory: str = param("prendergast", "Mechano-regulation rule (tcallus.healing.regulation): "
                        "prendergast = S = gamma/a + v/b of Prendergast et al. 1997, as in the "
                        "paper; claes-heigele = principal strain and hydrostatic pressure (Claes "
                        "& Heigele 1999); carter = hydrostatic stress and maximum principal "
                        "strain (Carter et al. 1998, as in Isaksson et al. 2006); deviatoric = "
                        "octahedral shear strain alone (Isaksson et al. 2006); or a user's "
                        "function, python:MODULE:FUNCTION or python:/path/file.py:FUNCTION, or "
                        "an installed entry point entry:NAME (group tcallus.regulation; "
                        "tcallus.healing.theories.user). Each built-in theory's parameters are "
                        "in [regulation.<theory>] (claes-heigele: [regulation.claes_heigele]).",
                        examples=tuple(THEORIES))
    smoothing_days: int = param(10, "Temporal smoothing window: the differentiated-tissue "
                                "properties are averaged over this many past days.", "days",
                                min=1)
    permeability_mixing: str = param("linear", "Rule of mixtures for the permeability between "
                                     "granulation and differentiated tissue: linear (paper eq. 2)"
                                     " or log-linear.", choices=PERM_MIXING)
    velocity: str = param("interstitial", "Fluid velocity in the stimulus: interstitial "
                          "(Darcy flux / porosity) or the Darcy flux itself.",
                          choices=tuple(VELOCITY_DEFINITIONS))
    resorbed_tissue: str = param("granulation", "Tissue whose properties a resorbed element "
                                 "takes for that day.", choices=("granulation", "marrow"))

    def _cross_check(self) -> None:
        t = self.theory
        if _user_rule.is_user_spec(t):
            try:  # resolve now: a missing file, module or function is bad input, before day 0
                _user_rule.load_function(t)
            except _user_rule.RuleSpecError as exc:
                raise ConfigError(f"{self._prefix}.theory = {show(t)}: {exc}") from None
        elif t not in THEORIES:
            raise ConfigError(f"{self._prefix}.theory = {show(t)}: not one of "
                              f"{', '.join(THEORIES)}, or {_user_rule.FORMS}"
                              f"{suggest(t, THEORIES)}")
