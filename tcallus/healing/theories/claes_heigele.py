r"""Claes & Heigele (1999): tissue from local strain and hydrostatic pressure.

Claes LE, Heigele CA. Magnitudes of local stress and strain along bony
surfaces predict the course and type of fracture healing. J Biomech
32:255-266 (1999). Thresholds as used in that model family (see
docs/model.md, "Regulation theories", for how sure each value is)::

    |eps| <= bone_strain_max  and  |p_c| <= pressure_limit      -> bone
                                   (intramembranous ossification)
    |eps| <= cartilage_strain_max  and  p_c > pressure_limit    -> cartilage
                                   (endochondral ossification, compressive)
    otherwise                                                   -> fibrous
                                   (connective tissue or fibrocartilage)

defaults 5 %, 15 %, 0.15 MPa. ``eps`` is the principal strain of largest
magnitude, ``max(|e1|, |e3|)`` (tensor strain, dimensionless), or with
``strain = "min_principal"`` the minimum principal strain e3 (as the
Checa-lineage lattice models read the rule); ``p_c`` the
compressive pressure (MPa, **positive in compression**): ``pressure =
"total"`` takes ``-sigma_h`` of the total (solid + fluid) stress, ``"pore"``
the pore pressure. Band limits are inclusive on the bone side (``|eps| ==
5 %`` with ``|p_c| <= 0.15 MPa`` is bone). The rule has no resorption band;
its bone is woven (``bone_tissue = "immature_bone"``) unless configured.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Mapping

import numpy as np

from tcallus.healing.tissues import CODE_DTYPE, TissueCode

from tcallus.config.registry import register_section
from tcallus.config.schema import ConfigError, Section, param, show

from .base import (BONE_TISSUES, PRESSURE_DEFINITIONS, PRESSURE_DOC, RuleResult, check_choice,
                   check_positive, compressive_pressure, pressure_stimulus)


#: ``strain`` -> the stimulus it reads: the principal strain of largest magnitude, or the
#: minimum (most compressive) principal strain as the Checa-lineage lattice models use
STRAINS = {"max_abs_principal": "max_abs_principal_strain", "min_principal": "eps_3"}


@dataclass(frozen=True)
class ClaesHeigeleParams:
    bone_strain_max: float = 0.05  #: |eps| at or below: bone (with |p_c| small), -
    cartilage_strain_max: float = 0.15  #: |eps| at or below: cartilage (with p_c large), -
    pressure_limit: float = 0.15  #: MPa; |p_c| at or below: bone; p_c above: cartilage
    pressure: str = "total"  #: "total" (-sigma_h of the total stress) or "pore"
    bone_tissue: str = "immature_bone"  #: code of the bone band
    strain: str = "max_abs_principal"  #: which principal strain (:data:`STRAINS`)

    def __post_init__(self):
        owner = "ClaesHeigeleParams"
        check_choice(owner, "strain", self.strain, tuple(STRAINS))
        check_positive(owner, bone_strain_max=self.bone_strain_max,
                       cartilage_strain_max=self.cartilage_strain_max,
                       pressure_limit=self.pressure_limit)
        if not self.bone_strain_max < self.cartilage_strain_max:
            raise ValueError(f"{owner}.cartilage_strain_max={self.cartilage_strain_max:g} must be > "
                             f"bone_strain_max={self.bone_strain_max:g}")
        check_choice(owner, "pressure", self.pressure, PRESSURE_DEFINITIONS)
        check_choice(owner, "bone_tissue", self.bone_tissue, tuple(BONE_TISSUES))


DEFAULT_PARAMS = ClaesHeigeleParams()


def classify(strain, p_c, params: ClaesHeigeleParams = DEFAULT_PARAMS) -> np.ndarray:
    """Tissue codes of principal strain magnitude ``strain`` (-) and compressive pressure
    ``p_c`` (MPa, compression positive)."""
    eps = np.abs(np.asarray(strain, dtype=float))
    p = np.asarray(p_c, dtype=float)
    if np.isnan(eps).any() or np.isnan(p).any():
        raise ValueError("claes-heigele: strain or pressure contains NaN")
    eps, p = np.broadcast_arrays(eps, p)
    out = np.full(eps.shape, int(TissueCode.FIBROUS), dtype=CODE_DTYPE)
    cart = (eps <= params.cartilage_strain_max) & (p > params.pressure_limit)
    bone = (eps <= params.bone_strain_max) & (np.abs(p) <= params.pressure_limit)
    out[cart] = int(TissueCode.CARTILAGE)
    out[bone] = int(BONE_TISSUES[params.bone_tissue])
    return out


class ClaesHeigeleRule:
    """Claes & Heigele (1999) (module docstring). Its inputs are saved with the day's
    fields already (``max_abs_principal_strain``, ``hydrostatic_pressure_mpa`` or
    ``pore_pressure_mpa``, or ``eps_3``): no diagnostic fields of its own."""

    name = "claes-heigele"

    def __init__(self, params: ClaesHeigeleParams = DEFAULT_PARAMS):
        self.params = params
        self.stimuli = (STRAINS[params.strain], pressure_stimulus(params.pressure))

    @classmethod
    def from_config(cls, section=None) -> "ClaesHeigeleRule":
        return cls(DEFAULT_PARAMS if section is None else section.params())

    def regulate(self, stimuli: Mapping[str, np.ndarray]) -> RuleResult:
        eps = np.asarray(stimuli[STRAINS[self.params.strain]], dtype=float)  # |.| in classify
        p = compressive_pressure(stimuli, self.params.pressure)
        return RuleResult(codes=classify(eps, p, self.params))

    def parameters_used(self) -> dict:
        return {"theory": self.name, **{f.name: getattr(self.params, f.name)
                                        for f in fields(self.params)}}


# configuration section ([regulation.claes_heigele]) --------------------------------------------
_CH = DEFAULT_PARAMS  #: the defaults of the section's keys


@register_section("regulation.claes_heigele")
@dataclass(frozen=True)
class ClaesHeigeleConfig(Section):
    """Claes & Heigele (1999): principal strain of largest magnitude and hydrostatic pressure.

    Bone (intramembranous) where |eps| <= bone_strain_max and |p_c| <=
    pressure_limit; cartilage (endochondral) where |eps| <= cartilage_strain_max
    and p_c > pressure_limit (compression); otherwise fibrous (connective
    tissue or fibrocartilage). p_c is positive in compression.
    """

    _prefix = "regulation.claes_heigele"

    bone_strain_max: float = param(_CH.bone_strain_max, "Largest principal strain magnitude of "
                                   "the intramembranous-bone band.", "strain, dimensionless",
                                   min=0.0, max=1.0, min_exclusive=True)
    cartilage_strain_max: float = param(_CH.cartilage_strain_max, "Largest principal strain "
                                        "magnitude of the endochondral (cartilage) band.",
                                        "strain, dimensionless", min=0.0, max=1.0,
                                        min_exclusive=True)
    pressure_limit: float = param(_CH.pressure_limit, "Pressure limit: |p_c| at or below it "
                                  "allows bone, compressive p_c above it gives cartilage.", "MPa",
                                  min=0.0, max=100.0, min_exclusive=True)
    pressure: str = param(_CH.pressure, PRESSURE_DOC, choices=PRESSURE_DEFINITIONS)
    bone_tissue: str = param(_CH.bone_tissue, "Tissue of the bone band (the rule has one).",
                             choices=tuple(BONE_TISSUES))
    strain: str = param(_CH.strain, "Which principal strain is the rule's 'local strain' "
                        "(its magnitude): max_abs_principal = max(|e1|, |e3|), min_principal "
                        "= e3 (as the Checa-lineage lattice models).", choices=tuple(STRAINS))

    def _cross_check(self) -> None:
        if not self.bone_strain_max < self.cartilage_strain_max:
            raise ConfigError(
                f"{self._prefix}.bone_strain_max = {show(self.bone_strain_max)}: must be < "
                f"{self._prefix}.cartilage_strain_max = {show(self.cartilage_strain_max)} "
                "(strain, dimensionless)")

    def params(self) -> ClaesHeigeleParams:
        return ClaesHeigeleParams(**{f.name: getattr(self, f.name) for f in fields(self)})
