"""Tissue material properties (Lacroix & Prendergast 2002, Table 1) and tissue codes.

Units: Young's modulus ``E`` in MPa, Poisson's ratio ``nu`` dimensionless,
permeability ``k`` in m^4/(N s) as printed in Table 1 (SI);
:attr:`Tissue.permeability_mm4` gives it in the solver units mm^4/(N s)
(1 m^4 = 1e12 mm^4, so k_mm = 1e12 k_SI).

Porosity is NOT given in the paper. The values used here are an assumption:
0.8 for every soft, callus and trabecular tissue (granulation, fibrous,
cartilage, marrow, immature and mature bone) and 0.04 for cortical bone, the
common choice of the later biphasic fracture-healing models of the
Prendergast / Huiskes groups (e.g. Isaksson et al., J Biomech 2006; not
re-checked against that source here). Override per tissue with
``dataclasses.replace``.

Tissue codes (:class:`TissueCode`) label each element's tissue type; the
mechano-regulation rule (:mod:`tcallus.healing.regulation`) produces the
differentiated codes FIBROUS ... RESORPTION.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, fields, replace
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np
from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

#: m^4/(N s) -> mm^4/(N s)
M4_TO_MM4 = 1e12

#: porosity assumed for soft, callus and trabecular tissues (not in the paper)
POROSITY_SOFT = 0.8
#: porosity assumed for cortical bone (not in the paper)
POROSITY_CORTICAL = 0.04

_POROSITY_NOTE = "porosity assumed (not in the paper)"


#: numpy dtype of per-element tissue-code arrays
CODE_DTYPE = np.int8


class TissueCode(enum.IntEnum):
    """Integer tissue-type codes stored per element."""

    GRANULATION = 0
    FIBROUS = 1
    CARTILAGE = 2
    IMMATURE_BONE = 3
    MATURE_BONE = 4
    RESORPTION = 5  #: S below the resorption limit; properties: see regulation
    MARROW = 6
    CORTICAL_BONE = 7


#: codes the mechano-regulation rule can produce, from the highest stimulus
#: band (fibrous) to the lowest (resorption)
DIFFERENTIATED_CODES = (
    TissueCode.FIBROUS,
    TissueCode.CARTILAGE,
    TissueCode.IMMATURE_BONE,
    TissueCode.MATURE_BONE,
    TissueCode.RESORPTION,
)


@dataclass(frozen=True)
class Tissue:
    """One tissue's biphasic properties (Table 1 + assumed porosity)."""

    name: str
    code: int
    E: float  #: Young's modulus of the drained solid, MPa
    nu: float  #: Poisson's ratio of the drained solid, -
    permeability: float  #: m^4/(N s) (SI, as in Table 1)
    porosity: float  #: fluid volume fraction, - (assumed, see module docstring)
    source: str  #: where the numbers come from

    def __post_init__(self):
        for fld, lo, hi in (("E", 0.0, float("inf")), ("permeability", 0.0, float("inf"))):
            v = getattr(self, fld)
            if not lo < v < hi:
                raise ValueError(f"Tissue {self.name}: {fld}={v} must be > 0")
        if not -1.0 < self.nu < 0.5:
            raise ValueError(f"Tissue {self.name}: nu={self.nu} must lie in (-1, 0.5)")
        if not 0.0 < self.porosity < 1.0:
            raise ValueError(f"Tissue {self.name}: porosity={self.porosity} must lie in (0, 1)")

    @property
    def permeability_mm4(self) -> float:
        """Permeability in mm^4/(N s) (= 1e12 x SI)."""
        return self.permeability * M4_TO_MM4


_T1 = "Lacroix & Prendergast 2002, Table 1"

GRANULATION = Tissue("granulation", TissueCode.GRANULATION, 1.0, 0.17, 1e-14, POROSITY_SOFT,
                     f"{_T1} (no source cited); {_POROSITY_NOTE}")
FIBROUS = Tissue("fibrous", TissueCode.FIBROUS, 2.0, 0.17, 1e-14, POROSITY_SOFT,
                 f"{_T1}: E, k from Hori & Lewis 1982; {_POROSITY_NOTE}")
CARTILAGE = Tissue("cartilage", TissueCode.CARTILAGE, 10.0, 0.17, 5e-15, POROSITY_SOFT,
                   f"{_T1}: E, k from Hori & Lewis 1982; {_POROSITY_NOTE}")
MARROW = Tissue("marrow", TissueCode.MARROW, 2.0, 0.17, 1e-14, POROSITY_SOFT,
                f"{_T1} (no source cited); {_POROSITY_NOTE}")
IMMATURE_BONE = Tissue("immature_bone", TissueCode.IMMATURE_BONE, 1000.0, 0.30, 1e-13,
                       POROSITY_SOFT, f"{_T1} (no source cited); {_POROSITY_NOTE}")
MATURE_BONE = Tissue("mature_bone", TissueCode.MATURE_BONE, 6000.0, 0.30, 3.7e-13, POROSITY_SOFT,
                     f"{_T1}: E from Claes & Heigele 1999, k from Ochoa & Hillberry 1992; "
                     f"{_POROSITY_NOTE}")
CORTICAL_BONE = Tissue("cortical_bone", TissueCode.CORTICAL_BONE, 20000.0, 0.30, 1e-17,
                       POROSITY_CORTICAL,
                       f"{_T1}: E from Ochoa & Hillberry 1992, k from Cowin 1999; "
                       f"{_POROSITY_NOTE}")

#: all Table 1 tissues by name (read-only)
TISSUES = MappingProxyType({t.name: t for t in (
    GRANULATION, FIBROUS, CARTILAGE, MARROW, IMMATURE_BONE, MATURE_BONE, CORTICAL_BONE)})

#: tissues by code; RESORPTION has no entry of its own (see regulation)
TISSUE_BY_CODE = MappingProxyType({int(t.code): t for t in TISSUES.values()})


def tissue(code_or_name) -> Tissue:
    """Look up a :class:`Tissue` by code or name (RESORPTION raises: it is not a tissue)."""
    if isinstance(code_or_name, str):
        try:
            return TISSUES[code_or_name]
        except KeyError:
            raise KeyError(f"unknown tissue {code_or_name!r}; "
                           f"known: {', '.join(TISSUES)}") from None
    code = int(code_or_name)
    if code not in TISSUE_BY_CODE:
        raise KeyError(f"tissue code {code} has no property set (RESORPTION="
                       f"{int(TissueCode.RESORPTION)} maps to the 'resorbed' tissue chosen "
                       "in regulation)")
    return TISSUE_BY_CODE[code]


class PropertyTable(NamedTuple):
    """Per-code lookup arrays indexed by :class:`TissueCode` (length ``max code + 1``)."""

    E: np.ndarray  #: Young's modulus, MPa
    nu: np.ndarray  #: Poisson's ratio, -
    k: np.ndarray  #: permeability in solver units, mm^4/(N s)
    porosity: np.ndarray  #: fluid volume fraction, -


def property_arrays(tissues: Mapping[str, Tissue] = TISSUES,
                   resorbed_as: str = "granulation") -> PropertyTable:
    """The tissue property table: ``tissues`` (name -> :class:`Tissue`, e.g. the
    config's ``[tissues.*]``; default Table 1) as arrays indexed by tissue code.

    The RESORPTION row holds the properties of ``tissues[resorbed_as]`` (the
    tissue a resorbed element takes, see :mod:`tcallus.healing.regulation`).
    This is the only place the table is laid out by code.
    """
    if resorbed_as not in tissues:
        raise ValueError(f"resorbed_as={resorbed_as!r}; allowed: {', '.join(tissues)}")
    n = max(int(c) for c in TissueCode) + 1
    E, nu, k, phi = (np.zeros(n) for _ in range(4))
    rows = [(int(t.code), t) for t in tissues.values()]
    rows.append((int(TissueCode.RESORPTION), tissues[resorbed_as]))
    for c, t in rows:
        E[c], nu[c], k[c], phi[c] = t.E, t.nu, t.permeability_mm4, t.porosity
    return PropertyTable(E, nu, k, phi)


# configuration sections ([tissues], [tissues.<tissue>]) ----------------------------------------
_GR = GRANULATION  #: the defaults of the section's keys


@dataclass(frozen=True)
class TissueParams(Section):
    """Biphasic properties of one tissue (paper Table 1; porosity assumed, not in the paper)."""

    _prefix = "tissues.<tissue>"

    E: float = param(_GR.E, "Young's modulus of the drained solid.", "MPa", min=0.0,
                     min_exclusive=True)
    nu: float = param(_GR.nu, "Poisson's ratio of the drained solid.", "dimensionless",
                      min=-1.0, max=0.5, min_exclusive=True, max_exclusive=True)
    permeability: float = param(_GR.permeability, "Permeability k, SI as printed in Table 1 "
                                "(the solver works in mm^4/(N s): 1e12 x this).", "m^4/(N s)",
                                min=0.0, min_exclusive=True)
    porosity: float = param(_GR.porosity, "Fluid volume fraction (assumed: 0.8 for soft and "
                            "trabecular tissues, 0.04 for cortical bone); at least 0.001, "
                            "since the interstitial velocity is the Darcy flux / porosity.",
                            "dimensionless", min=1e-3, max=1.0, max_exclusive=True)

    @classmethod
    def of(cls, name: str) -> "TissueParams":
        """Default (Table 1) properties of the tissue ``name``."""
        t = TISSUES[name]
        return cls(E=t.E, nu=t.nu, permeability=t.permeability, porosity=t.porosity)


@register_section("tissues")
@dataclass(frozen=True)
class TissuesConfig(Section):
    """Material properties of each tissue (Lacroix & Prendergast 2002, Table 1)."""

    _prefix = "tissues"

    def table(self) -> dict[str, Tissue]:
        """``name -> Tissue`` (:mod:`tcallus.healing.tissues`) with these properties."""
        out = {}
        for f in fields(self):
            p = getattr(self, f.name)
            out[f.name] = replace(TISSUES[f.name], E=p.E, nu=p.nu,
                                              permeability=p.permeability, porosity=p.porosity)
        return out


def _register_tissue(name: str) -> None:
    t = TISSUES[name]
    label = name.replace("_", " ")
    register_section(f"tissues.{name}", TissueParams, doc=f"{label.capitalize()}: {t.source}.",
                     factory=lambda: TissueParams.of(name))

for _name in TISSUES:
    _register_tissue(_name)
