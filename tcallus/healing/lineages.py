"""Lineage-specific cells (``cells.model = "lineages"``), after Isaksson et al. (2008) and
Checa & Prendergast (2009).

Four densities per element, in the unit of ``n_max``: mesenchymal stem cells
(``msc``) and the differentiated ``fibroblasts``, ``chondrocytes`` and
``osteoblasts``. MSCs spread by diffusion from the origin layer (the
coefficient of the diffusion model; at the origin they are topped up to
``n_max`` minus the differentiated cells there), every lineage divides
(logistic in the total density ``N``: mitosis ``s_L n_L (1 - N/n_max)``) and
dies (``k_L n_L``, plus ``k_x n_L`` where the rule names another lineage:
cells out of their mechanical niche), and MSCs differentiate at ``delta`` (1/day) into the
lineage the mechano-regulation rule chose for the element the previous day
(the last row of ``history.codes``): fibrous tissue -> fibroblasts, cartilage
-> chondrocytes, immature or mature bone -> osteoblasts, resorption (or no day
yet) -> none. Only callus elements differentiate; MSCs in the marrow divide
and die. Numerics: :class:`tcallus.healing.reaction_diffusion.LineageSolver`.

Tissue fractions follow the differentiated cells: fibrous = fibroblasts /
n_max, cartilage = chondrocytes / n_max, bone = osteoblasts / n_max (split into
immature and mature bone by the share of the history's days in each, all
immature when neither), granulation tissue the rest (the MSCs live in
granulation tissue); the rule of mixtures (paper eq. 2) then mixes the
tissues' properties by these fractions (:meth:`LineageCells.tissue_fractions`).

Left out (the literature's models hold more than this grid can): matrix
production per cell and its own density (Isaksson et al. 2008 track matrix
volume fractions from cell-specific synthesis rates), migration of
fibroblasts, the lattice-level random walk and maturation delay of Checa &
Prendergast 2009 (cells mature in 6 days on a 0.1 mm lattice), angiogenesis
and the oxygen dependence, and transdifferentiation between differentiated
lineages.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from . import geometry as geo
from .moving_origin import last_codes, origin_source
from .materials import FRACTION_NAMES
from .tissues import TissueCode
from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

CALLUS = (geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS)
LINEAGE_NAMES = ("fibroblasts", "chondrocytes", "osteoblasts")
#: tissue code of the rule -> differentiation target (0 none, 1..3 = LINEAGE_NAMES)
TARGET_OF_CODE = {int(TissueCode.FIBROUS): 1, int(TissueCode.CARTILAGE): 2,
                  int(TissueCode.IMMATURE_BONE): 3, int(TissueCode.MATURE_BONE): 3}
RATE_KEYS = ("msc_proliferation", "msc_apoptosis", "differentiation_rate",
             "fibroblast_proliferation", "fibroblast_apoptosis", "chondrocyte_proliferation",
             "chondrocyte_apoptosis", "osteoblast_proliferation", "osteoblast_apoptosis",
             "mismatch_apoptosis")


class LineageCells:
    """MSCs, fibroblasts, chondrocytes, osteoblasts (module docstring)."""

    name = "lineages"
    state_names = ("msc",) + LINEAGE_NAMES

    def __init__(self, geometry, origin: str, *, D: float, rates: Mapping[str, float],
                 n_max: float = 1.0, moving_origin: bool = False, reaction_step: float = 0.1):
        from .reaction_diffusion import LineageSolver  # Taichi: not at config import

        self.geometry = geometry
        self.origin = origin
        self.instant = origin == "instant"
        self.domain = np.asarray(geometry.cell_domain, dtype=bool)
        self.callus = np.isin(geometry.region, CALLUS)
        self.D = 0.0 if self.instant else float(D)
        self.n_max = float(n_max)
        missing = set(RATE_KEYS) - set(rates)
        if missing:
            raise ValueError(f"lineage rates missing: {', '.join(sorted(missing))}")
        self.rates = {k: float(rates[k]) for k in RATE_KEYS}
        self.moving_origin = bool(moving_origin)
        self._source = (np.zeros_like(self.domain) if self.instant
                        else np.asarray(geometry.origin_masks[origin], dtype=bool))
        self._solver = LineageSolver(geometry.grid, self.domain, self._source, n_max=self.n_max,
                                     reaction_step=reaction_step)
        self.balance_log: list[dict] = []

    @classmethod
    def from_config(cls, config, geometry, **over) -> "LineageCells":
        c = config.cells
        kw = dict(D=config.diffusion_coefficient(),
                  rates={k: getattr(c.lineages, k) for k in RATE_KEYS}, n_max=c.n_max,
                  moving_origin=c.moving_origin, reaction_step=c.reaction_step)
        kw.update(over)
        return cls(geometry, config.model.origin, **kw)

    # state -----------------------------------------------------------------
    def initial_arrays(self) -> dict[str, np.ndarray]:
        mask = self.domain if self.instant else self._source
        out = {"msc": np.where(mask, self.n_max, 0.0)}
        out.update({k: np.zeros(self.domain.shape) for k in LINEAGE_NAMES})
        return out

    def target(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
        """Differentiation target per element (0 none, 1..3) from the last tissue codes."""
        codes = last_codes(arrays)
        t = np.zeros(self.domain.shape, dtype=np.int32)
        if codes is None:
            return t
        codes = np.asarray(codes).reshape(self.domain.shape)
        for code, lin in TARGET_OF_CODE.items():
            t[codes == code] = lin
        return np.where(self.callus, t, 0)

    def step(self, arrays: Mapping[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
        if self.moving_origin and not self.instant:
            src = origin_source(self.geometry, self.origin, last_codes(arrays))
            if not np.array_equal(src, self._solver.source):
                self._solver.set_masks(self.domain, src)
        m, lin = self._solver.step(arrays["msc"], [arrays[k] for k in LINEAGE_NAMES],
                                   self.target(arrays), dt, D=self.D,
                                   rates=[self.rates[k] for k in RATE_KEYS])
        self.balance_log.append(dict(self._solver.last_balance))
        return {"msc": m, **dict(zip(LINEAGE_NAMES, lin))}

    def total(self, arrays: Mapping[str, np.ndarray]) -> float:
        """Cell number: sum of all four densities x ring volume / 2 pi (mm^3 x n_max)."""
        return self._solver.total(arrays["msc"], [arrays[k] for k in LINEAGE_NAMES])

    # what the loop reads -----------------------------------------------------
    def cell_fraction(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
        N = arrays["msc"] + sum(arrays[k] for k in LINEAGE_NAMES)
        return np.clip(N / self.n_max, 0.0, 1.0)

    def tissue_fractions(self, arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Volume fractions (keys FRACTION_NAMES, element shape) following the cells; sum 1."""
        shape = self.domain.shape
        fib, cho, ost = (np.clip(arrays[k] / self.n_max, 0.0, None) for k in LINEAGE_NAMES)
        tot = fib + cho + ost
        scale = np.where(tot > 1.0, 1.0 / np.maximum(tot, 1e-300), 1.0)
        fib, cho, ost = fib * scale, cho * scale, ost * scale
        count = int(arrays["history.count"])
        mature_share = np.zeros(shape)
        if count:
            codes = arrays["history.codes"][:count]
            imm = (codes == int(TissueCode.IMMATURE_BONE)).sum(axis=0).reshape(shape)
            mat = (codes == int(TissueCode.MATURE_BONE)).sum(axis=0).reshape(shape)
            mature_share = np.where(imm + mat > 0, mat / np.maximum(imm + mat, 1), 0.0)
        out = {name: np.zeros(shape) for name in FRACTION_NAMES}
        out["fibrous"] = fib
        out["cartilage"] = cho
        out["immature_bone"] = ost * (1.0 - mature_share)
        out["mature_bone"] = ost * mature_share
        out["granulation"] = np.clip(1.0 - (fib + cho + ost), 0.0, 1.0)
        return out

    def substeps_per_day(self) -> int:
        return self._solver.substeps(1.0, self.D, [self.rates[k] for k in RATE_KEYS])

    def parameters_used(self) -> dict:
        out = {"model": self.name, "n_max": self.n_max, "moving_origin": self.moving_origin,
               "rates_per_day": dict(self.rates), "substeps_per_day": self.substeps_per_day(),
               "reaction_step": self._solver.reaction_step}
        if not self.instant:
            out["diffusion_mm2_per_day"] = self.D
        return out


# configuration section ([cells.lineages]) ------------------------------------------------------
@register_section("cells.lineages")
@dataclass(frozen=True)
class LineagesConfig(Section):
    """Lineage-specific cells (cells.model = "lineages"; Isaksson et al. 2008, Checa &
    Prendergast 2009).

    MSCs diffuse from the origin (coefficient of cells.diffusion), proliferate,
    die, and differentiate at differentiation_rate into the lineage of the
    regulation rule's tissue of the previous day (fibrous -> fibroblasts,
    cartilage -> chondrocytes, immature or mature bone -> osteoblasts,
    resorption -> none); differentiated cells proliferate and die, and do not
    move; where the rule names another lineage they die faster (mismatch_apoptosis).
    Mitosis is logistic in the total density (all four share n_max).
    Rates: Isaksson et al. 2008 as read in public code citing the paper
    (unconfirmed in the paper); the MSC apoptosis rate is assumed.
    """

    _prefix = "cells.lineages"

    msc_proliferation: float = param(0.6, "MSC mitosis rate (Isaksson et al. 2008).", "1/day",
                                     min=0.0, max=10.0)
    msc_apoptosis: float = param(0.05, "MSC death rate (assumed as the fibroblasts').", "1/day",
                                 min=0.0, max=10.0)
    differentiation_rate: float = param(0.3, "Share of the MSCs differentiating per day where "
                                        "the rule names a lineage (Checa & Prendergast 2009 "
                                        "lattice model: 30 % a day; unconfirmed).", "1/day",
                                        min=0.0, max=10.0)
    fibroblast_proliferation: float = param(0.55, "Fibroblast mitosis rate (Isaksson et al. "
                                            "2008).", "1/day", min=0.0, max=10.0)
    fibroblast_apoptosis: float = param(0.05, "Fibroblast death rate (Isaksson et al. 2008).",
                                        "1/day", min=0.0, max=10.0)
    chondrocyte_proliferation: float = param(0.2, "Chondrocyte mitosis rate (Isaksson et al. "
                                             "2008).", "1/day", min=0.0, max=10.0)
    chondrocyte_apoptosis: float = param(0.1, "Chondrocyte death rate (Isaksson et al. 2008).",
                                         "1/day", min=0.0, max=10.0)
    osteoblast_proliferation: float = param(0.3, "Osteoblast mitosis rate (Isaksson et al. "
                                            "2008).", "1/day", min=0.0, max=10.0)
    osteoblast_apoptosis: float = param(0.16, "Osteoblast death rate (Isaksson et al. 2008).",
                                        "1/day", min=0.0, max=10.0)
    mismatch_apoptosis: float = param(
        0.3, "Extra death rate of a differentiated lineage where the rule's tissue of the "
        "previous day belongs to another lineage (cells outside their mechanical niche; "
        "Isaksson et al. 2008 regulate apoptosis by the stimulus, their functions were not "
        "read: the value is assumed, equal to differentiation_rate; 0 = the rates alone).",
        "1/day", min=0.0, max=10.0)
