r"""Mechano-regulation of tissue differentiation: the rule seam and the
Prendergast et al. (1997) rule.

Rules
-----
A *regulation rule* maps the day's element stimuli to the tissue each element
differentiates into. It is any object with (:class:`RegulationRule`)::

    name      str, e.g. "prendergast"
    stimuli   tuple of the stimulus names it reads (see tcallus.healing.stimuli)
    regulate(stimuli) -> RuleResult
    parameters_used() -> dict (recorded in summary.json)

``stimuli`` is a mapping of named per-element numpy arrays (all of one shape,
whatever the grid's dimension) with units (``stimuli.units[name]``); the rule
returns per-element tissue codes (:class:`~tcallus.healing.tissues.TissueCode`,
FIBROUS ... RESORPTION) of the same shape, plus optional diagnostic fields
written with the day's output. Rules are chosen by name,
``regulation.theory`` (:data:`THEORIES`), each with its parameters in its own
config section ``[regulation.<theory>]``; :func:`rule_from_config` builds one.
Built-in theories: ``prendergast`` (here), ``claes-heigele``, ``carter`` and
``deviatoric`` (:mod:`tcallus.healing.theories`); a user's own function with
``regulation.theory = "python:MODULE:FUNCTION"``
(:mod:`tcallus.healing.theories.user`). The seam's types
(:class:`RuleResult`, :class:`RegulationRule`) live in
:mod:`tcallus.healing.theories.base` and are re-exported here. A rule that
predicts tissue fractions or rates instead of one code per element (the
fuzzy-logic rule of the Ulm group, not implemented: its published rule base
was not available) would add a ``fractions`` member to :class:`RuleResult`
with the matching update of the tissue history; today the loop takes codes.

Prendergast (1997)
------------------
Stimulus (limits quantified by Huiskes et al. 1997, as used by Lacroix &
Prendergast 2002, section 2.1)::

    S = gamma / a + v / b,   a = 0.0375 (octahedral shear strain, -),
                             b = 3 um/s (interstitial fluid velocity)

Bands (upper limits inclusive)::

    S > 3            fibrous tissue
    1     < S <= 3      cartilage
    0.267 < S <= 1      immature (woven) bone
    0.01  < S <= 0.267  mature bone
    S <= 0.01        resorption

Material update (rule of mixtures, paper eq. 2), temporal smoothing, the
property set of a resorbed element and the tissue fractions:
:mod:`tcallus.healing.materials`.

Units: E in MPa, k in mm^4/(N s) (solver units; Table 1 values x 1e12),
fluid velocity in um/s (multiply mm/s by 1e3).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from tcallus.healing.theories.base import RegulationRule, RuleOutputError, RuleResult, five_bands
from tcallus.healing.theories.carter import CarterRule
from tcallus.healing.theories.claes_heigele import ClaesHeigeleRule
from tcallus.healing.theories.deviatoric import DeviatoricRule
from tcallus.healing.theories.user import UserRule, is_user_spec

from tcallus.healing.stimuli import DEFAULT_VELOCITY
from tcallus.poro.stimuli import velocity_stimulus


@dataclass(frozen=True)
class RegulationParams:
    """Constants of the Prendergast (1997) rule; defaults from Huiskes et al. (1997)."""

    a: float = 0.0375  #: octahedral shear strain normaliser, -
    b_um_per_s: float = 3.0  #: fluid velocity normaliser, um/s
    resorption_max: float = 0.01  #: S <= this: resorption
    mature_bone_max: float = 0.267  #: resorption_max < S <= this: mature bone
    immature_bone_max: float = 1.0  #: mature_bone_max < S <= this: immature bone
    cartilage_max: float = 3.0  #: immature_bone_max < S <= this: cartilage; above: fibrous

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"RegulationParams.{f.name}={v!r} must be a finite number > 0")
        order = ("resorption_max", "mature_bone_max", "immature_bone_max", "cartilage_max")
        for lo_name, hi_name in zip(order[:-1], order[1:]):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            if not lo < hi:
                raise ValueError(
                    f"RegulationParams.{hi_name}={hi:g} must be > {lo_name}={lo:g} (thresholds "
                    "must increase: " + " < ".join(order) + ")")

    @property
    def thresholds(self) -> tuple[float, float, float, float]:
        """(resorption_max, mature_bone_max, immature_bone_max, cartilage_max)."""
        return (self.resorption_max, self.mature_bone_max, self.immature_bone_max,
                self.cartilage_max)


DEFAULT_PARAMS = RegulationParams()


def stimulus(gamma, v_um_s, params: RegulationParams = DEFAULT_PARAMS) -> np.ndarray:
    """S = gamma / a + v / b (dimensionless).

    gamma : octahedral shear strain (-), >= 0.
    v_um_s : interstitial fluid velocity magnitude (um/s), >= 0.
    """
    g = np.asarray(gamma, dtype=float)
    v = np.asarray(v_um_s, dtype=float)
    for name, x in (("gamma", g), ("v_um_s", v)):
        if not np.all(x >= 0):  # also catches NaN
            raise ValueError(f"stimulus: {name} must be finite and >= 0 (a magnitude)")
    return g / params.a + v / params.b_um_per_s


def classify(S, params: RegulationParams = DEFAULT_PARAMS) -> np.ndarray:
    """Tissue code (:class:`TissueCode`, dtype :data:`CODE_DTYPE`) of each stimulus value.

    Upper band limits are inclusive: S == 3 is cartilage, S == 0.01 resorption.
    """
    return five_bands(S, params.thresholds, "classify: stimulus")


def regulate(gamma, v_um_s, params: RegulationParams = DEFAULT_PARAMS) -> np.ndarray:
    """``classify(stimulus(gamma, v_um_s, params), params)``."""
    return classify(stimulus(gamma, v_um_s, params), params)


# --------------------------------------------------------------------------
# the rule seam: interface, the Prendergast rule, the registry
# --------------------------------------------------------------------------
class PrendergastRule:
    """S = gamma/a + v/b and its five bands (Prendergast et al. 1997; module docstring).

    Diagnostic field: ``stimulus`` (S, dimensionless).
    """

    name = "prendergast"
    stimuli = ("octahedral_shear_strain", "fluid_velocity_um_s")
    #: the fluid velocity v it reads (tcallus.poro.stimuli.VELOCITY_DEFINITIONS)
    velocity = "interstitial"

    def __init__(self, params: RegulationParams = DEFAULT_PARAMS, velocity: str = "interstitial"):
        self.params = params
        velocity_stimulus(velocity)  # ValueError naming the allowed ones
        self.velocity = velocity

    @classmethod
    def from_config(cls, section=None) -> "PrendergastRule":
        """From the ``[regulation.prendergast]`` section (its ``params()``); None: defaults."""
        return cls(DEFAULT_PARAMS if section is None else section.params())

    def regulate(self, stimuli: Mapping[str, np.ndarray]) -> RuleResult:
        S = stimulus(stimuli["octahedral_shear_strain"], stimuli["fluid_velocity_um_s"],
                     self.params)
        return RuleResult(codes=classify(S, self.params), fields={"stimulus": S})

    def parameters_used(self) -> dict:
        return {"theory": self.name, **{f.name: getattr(self.params, f.name)
                                        for f in fields(self.params)}}


#: ``regulation.theory`` -> factory(the theory's config section, or None for the
#: defaults) -> rule. The section of theory ``t`` is ``[regulation.<theory_section(t)>]``.
#: Besides these, ``regulation.theory = "python:MODULE:FUNCTION"`` (or
#: ``"python:/path/file.py:FUNCTION"``) runs a user's function
#: (:mod:`tcallus.healing.theories.user`).
THEORIES: Mapping[str, Callable[[Any], RegulationRule]] = MappingProxyType({
    "prendergast": PrendergastRule.from_config,
    "claes-heigele": ClaesHeigeleRule.from_config,
    "carter": CarterRule.from_config,
    "deviatoric": DeviatoricRule.from_config,
})


def theory_section(theory: str) -> str:
    """Attribute / TOML table name of a theory's parameter section (``-`` becomes ``_``)."""
    return theory.replace("-", "_")


def make_rule(theory: str, section=None) -> RegulationRule:
    """The rule named ``theory`` with the parameters of ``section`` (None: its defaults);
    a ``python:`` spec gives a :class:`~tcallus.healing.theories.user.UserRule`."""
    if is_user_spec(theory):
        return UserRule(theory)
    if theory not in THEORIES:
        raise ValueError(f"unknown regulation theory {theory!r}; allowed: {', '.join(THEORIES)}"
                         " or python:MODULE:FUNCTION / python:FILE.py:FUNCTION / entry:NAME")
    return THEORIES[theory](section)


def rule_from_config(regulation) -> RegulationRule:
    """The rule of a ``[regulation]`` config section: ``regulation.theory`` with the
    parameters of its own section, reading the fluid velocity ``regulation.velocity``
    (its ``velocity``, :func:`tcallus.healing.stimuli.rule_velocity`)."""
    theory = regulation.theory
    if is_user_spec(theory):
        rule = UserRule(theory)
    else:
        rule = make_rule(theory, getattr(regulation, theory_section(theory), None))
    if regulation.velocity != getattr(rule, "velocity", DEFAULT_VELOCITY):
        velocity_stimulus(regulation.velocity)
        rule.velocity = regulation.velocity
    return rule
