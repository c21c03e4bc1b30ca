r"""Carter et al. (1998), as used by Isaksson et al. (2006): hydrostatic stress and
maximum principal strain.

Carter DR, Beaupre GS, Giori NJ, Helms JA. Mechanobiology of skeletal
regeneration. Clin Orthop 355S:S41-S55 (1998); Isaksson H, Wilson W, van
Donkelaar CC, Huiskes R, Ito K. Comparison of biophysical stimuli for
mechano-regulation of tissue differentiation during fracture healing. J
Biomech 39:1507-1516 (2006). Bands (defaults 0.2 MPa and 5 %)::

    p_c > pressure_limit                               -> cartilage
    p_c <= pressure_limit and e1 > tensile_strain_limit -> fibrous
    p_c <= pressure_limit and e1 <= tensile_strain_limit -> bone

``p_c`` is the compressive pressure (MPa, **positive in compression**; the
paper's "compressive hydrostatic stress"), ``-sigma_h`` of the total stress
(``pressure = "total"``) or the pore pressure (``"pore"``); ``e1`` the maximum
principal strain (tensor strain, tension positive). No resorption band; the
bone band is woven bone unless ``bone_tissue = "mature_bone"``.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Mapping

import numpy as np

from tcallus.healing.tissues import CODE_DTYPE, TissueCode

from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

from .base import (BONE_TISSUES, PRESSURE_DEFINITIONS, PRESSURE_DOC, RuleResult, check_choice,
                   check_positive, compressive_pressure, pressure_stimulus)


@dataclass(frozen=True)
class CarterParams:
    pressure_limit: float = 0.2  #: MPa; p_c above: cartilage
    tensile_strain_limit: float = 0.05  #: e1 above (and p_c at or below the limit): fibrous, -
    pressure: str = "total"  #: "total" (-sigma_h of the total stress) or "pore"
    bone_tissue: str = "immature_bone"  #: code of the bone band

    def __post_init__(self):
        owner = "CarterParams"
        check_positive(owner, pressure_limit=self.pressure_limit,
                       tensile_strain_limit=self.tensile_strain_limit)
        check_choice(owner, "pressure", self.pressure, PRESSURE_DEFINITIONS)
        check_choice(owner, "bone_tissue", self.bone_tissue, tuple(BONE_TISSUES))


DEFAULT_PARAMS = CarterParams()


def classify(e1, p_c, params: CarterParams = DEFAULT_PARAMS) -> np.ndarray:
    """Tissue codes of maximum principal strain ``e1`` (-) and compressive pressure ``p_c``
    (MPa, compression positive)."""
    e = np.asarray(e1, dtype=float)
    p = np.asarray(p_c, dtype=float)
    if np.isnan(e).any() or np.isnan(p).any():
        raise ValueError("carter: strain or pressure contains NaN")
    e, p = np.broadcast_arrays(e, p)
    out = np.full(e.shape, int(BONE_TISSUES[params.bone_tissue]), dtype=CODE_DTYPE)
    out[e > params.tensile_strain_limit] = int(TissueCode.FIBROUS)
    out[p > params.pressure_limit] = int(TissueCode.CARTILAGE)
    return out


class CarterRule:
    """Carter et al. (1998) as in Isaksson et al. (2006) (module docstring). Its inputs
    are saved with the day's fields already (``eps_1``, ``hydrostatic_pressure_mpa`` or
    ``pore_pressure_mpa``): no diagnostic fields of its own."""

    name = "carter"

    def __init__(self, params: CarterParams = DEFAULT_PARAMS):
        self.params = params
        self.stimuli = ("eps_1", pressure_stimulus(params.pressure))

    @classmethod
    def from_config(cls, section=None) -> "CarterRule":
        return cls(DEFAULT_PARAMS if section is None else section.params())

    def regulate(self, stimuli: Mapping[str, np.ndarray]) -> RuleResult:
        e1 = np.asarray(stimuli["eps_1"], dtype=float)
        p = compressive_pressure(stimuli, self.params.pressure)
        return RuleResult(codes=classify(e1, p, self.params))

    def parameters_used(self) -> dict:
        return {"theory": self.name, **{f.name: getattr(self.params, f.name)
                                        for f in fields(self.params)}}


# configuration section ([regulation.carter]) ---------------------------------------------------
_CA = DEFAULT_PARAMS  #: the defaults of the section's keys


@register_section("regulation.carter")
@dataclass(frozen=True)
class CarterConfig(Section):
    """Carter et al. (1998) as used by Isaksson et al. (2006): hydrostatic stress and
    maximum principal strain.

    Cartilage where p_c > pressure_limit (compression); otherwise fibrous where
    eps_1 > tensile_strain_limit, bone where not. p_c is positive in compression.
    """

    _prefix = "regulation.carter"

    pressure_limit: float = param(_CA.pressure_limit, "Compressive pressure above which "
                                  "cartilage forms.", "MPa", min=0.0, max=100.0,
                                  min_exclusive=True)
    tensile_strain_limit: float = param(_CA.tensile_strain_limit, "Maximum principal strain "
                                        "above which fibrous tissue forms (below the pressure "
                                        "limit).", "strain, dimensionless", min=0.0, max=1.0,
                                        min_exclusive=True)
    pressure: str = param(_CA.pressure, PRESSURE_DOC, choices=PRESSURE_DEFINITIONS)
    bone_tissue: str = param(_CA.bone_tissue, "Tissue of the bone band (the rule has one).",
                             choices=tuple(BONE_TISSUES))

    def params(self) -> CarterParams:
        return CarterParams(**{f.name: getattr(self, f.name) for f in fields(self)})
