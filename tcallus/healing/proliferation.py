"""Cells that proliferate and die: the paper's eq. (4) as a cell model (``cells.model = "proliferation"``).

Lacroix & Prendergast (2002, section 4), after Sherratt et al. (1992)::

    dn/dt = D lap(n) + n s(c) - k n                               (4)

with here the logistic (saturating) mitosis ``s(c) n (1 - n/n_max)`` so that
``n <= n_max``, ``s(c) = s_0 + s_1 c / (K + c)``, and the mitosis-inducing
growth factor ``c``::

    dc/dt = D_c lap(c) - d c + p n / n_max

released by the fracture haematoma (``c = c_0`` in the callus on day 0) and
produced by the cells. Cells and growth factor live on the cell domain (callus
and marrow), no flux into cortex or void; the origin layer holds ``n = n_max``
as in the diffusion model (and may move, :mod:`tcallus.healing.moving_origin`).
Numerics: :class:`tcallus.healing.reaction_diffusion.ProliferationSolver`.

State arrays: ``cells`` (unit of n_max) and ``growth_factor`` (unit of the
reference concentration). Parameters: ``[cells]``, ``[cells.proliferation]``,
``[cells.growth_factor]`` (units and sources in their sections at the end of this module).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from . import geometry as geo
from .moving_origin import last_codes, origin_source
from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

CALLUS = (geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS)


class ProliferationCells:
    """Eq. (4) with a growth factor (module docstring). Rates 1/day, D mm^2/day."""

    name = "proliferation"
    state_names = ("cells", "growth_factor")

    def __init__(self, geometry, origin: str, *, D: float, n_max: float = 1.0,
                 basal_rate: float = 0.0, mitosis_rate: float = 0.0,
                 half_saturation: float = 0.1, death_rate: float = 0.0,
                 gf_diffusion: float = 0.0, gf_decay: float = 0.0, gf_production: float = 0.0,
                 gf_initial: float = 0.0, moving_origin: bool = False,
                 reaction_step: float = 0.1, name: str | None = None):
        from .reaction_diffusion import ProliferationSolver  # Taichi: not at config import

        if name is not None:
            self.name = name
        self.geometry = geometry
        self.origin = origin
        self.domain = np.asarray(geometry.cell_domain, dtype=bool)
        self.n_max = float(n_max)
        self.D = float(D)
        self.rates = dict(s0=float(basal_rate), s1=float(mitosis_rate),
                          K=float(half_saturation), k=float(death_rate),
                          D_c=float(gf_diffusion), decay=float(gf_decay),
                          production=float(gf_production))
        self.gf_initial = float(gf_initial)
        self.moving_origin = bool(moving_origin)
        self.instant = origin == "instant"
        self._source = self._fixed_source()
        self._solver = ProliferationSolver(geometry.grid, self.domain, self._source,
                                           n_max=self.n_max, reaction_step=reaction_step)

    @classmethod
    def from_config(cls, config, geometry, **over) -> "ProliferationCells":
        c = config.cells
        p, g = c.proliferation, c.growth_factor
        kw = dict(D=config.diffusion_coefficient(), n_max=c.n_max,
                  basal_rate=p.basal_rate, mitosis_rate=p.mitosis_rate,
                  half_saturation=p.half_saturation, death_rate=p.death_rate,
                  gf_diffusion=g.diffusion, gf_decay=g.decay, gf_production=g.production,
                  gf_initial=g.initial, moving_origin=c.moving_origin,
                  reaction_step=c.reaction_step)
        kw.update(over)
        return cls(geometry, config.model.origin, **kw)

    def _fixed_source(self) -> np.ndarray:
        if self.instant:
            return np.zeros_like(self.domain)
        return np.asarray(self.geometry.origin_masks[self.origin], dtype=bool)

    def source(self, arrays: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """The origin mask of the day (fixed, or moved by the last tissue codes)."""
        if not self.moving_origin or self.instant or arrays is None:
            return self._source
        return origin_source(self.geometry, self.origin, last_codes(arrays))

    def initial_arrays(self) -> dict[str, np.ndarray]:
        mask = self.domain if self.instant else self._source
        callus = np.isin(self.geometry.region, CALLUS)
        return {"cells": np.where(mask, self.n_max, 0.0),
                "growth_factor": np.where(callus & self.domain, self.gf_initial, 0.0)}

    def step(self, arrays: Mapping[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
        if self.moving_origin and not self.instant:
            src = self.source(arrays)
            if not np.array_equal(src, self._solver.source):
                self._solver.set_masks(self.domain, src)
        D = 0.0 if self.instant else self.D
        n, c = self._solver.step(arrays["cells"], arrays["growth_factor"], dt, D=D, **self.rates)
        return {"cells": n, "growth_factor": c}

    def cell_fraction(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.clip(arrays["cells"] / self.n_max, 0.0, 1.0)

    def substeps_per_day(self) -> tuple[int, int]:
        """(cell substeps, growth-factor substeps per cell substep) of one day."""
        r = self.rates
        return self._solver.substeps(1.0, 0.0 if self.instant else self.D, r["s0"] + r["s1"],
                                     r["k"], r["D_c"], r["decay"], r["production"])

    def parameters_used(self) -> dict:
        r = self.rates
        out = {"model": self.name, "n_max": self.n_max, "moving_origin": self.moving_origin,
               "mitosis": "logistic s(c) n (1 - n/n_max), s = s0 + s1 c/(K + c)",
               "basal_rate_per_day": r["s0"], "mitosis_rate_per_day": r["s1"],
               "half_saturation": r["K"], "death_rate_per_day": r["k"],
               "growth_factor": {"diffusion_mm2_per_day": r["D_c"], "decay_per_day": r["decay"],
                                 "production_per_day": r["production"],
                                 "initial": self.gf_initial},
               "substeps_per_day": list(self.substeps_per_day()),
               "reaction_step": self._solver.reaction_step}
        if not self.instant:
            out["diffusion_mm2_per_day"] = self.D
        return out


def steady_profile_1d(x: np.ndarray, a: float, D_c: float, decay: float, P: float) -> np.ndarray:
    """Steady growth factor on x >= 0 (no flux at 0), production P on [0, a), decay, D_c.

    ``c = P/d (1 - e^{-a/l} cosh(x/l))`` for x < a, ``P/d sinh(a/l) e^{-x/l}``
    beyond, ``l = sqrt(D_c/d)``: the verification reference.
    """
    lam = math.sqrt(D_c / decay)
    x = np.asarray(x, dtype=float)
    inner = P / decay * (1.0 - np.exp(-a / lam) * np.cosh(x / lam))
    outer = P / decay * np.sinh(a / lam) * np.exp(-x / lam)
    return np.where(x < a, inner, outer)


def steady_profile_axisym(r: np.ndarray, a: float, D_c: float, decay: float,
                          P: float) -> np.ndarray:
    """Steady growth factor around the axis (unbounded in r), production P in r < a.

    ``c = P/d (1 - (a/l) K1(a/l) I0(r/l))`` for r < a and ``P/d (a/l) I1(a/l)
    K0(r/l)`` beyond, ``l = sqrt(D_c/d)`` (modified Bessel functions; continuous
    with its flux at r = a by the Wronskian I0 K1 + I1 K0 = 1/x).
    """
    from scipy.special import i0, i1, k0, k1

    lam = math.sqrt(D_c / decay)
    x, ra = a / lam, np.asarray(r, dtype=float) / lam
    inner = P / decay * (1.0 - x * k1(x) * i0(ra))
    outer = P / decay * x * i1(x) * k0(np.maximum(ra, 1e-300))
    return np.where(ra < x, inner, outer)


# configuration sections ([cells.proliferation], [cells.growth_factor]) -------------------------
@register_section("cells.proliferation")
@dataclass(frozen=True)
class ProliferationConfig(Section):
    """Mitosis and death of the cells (paper eq. 4, cells.model = "proliferation").

    dn/dt = D lap n + s(c) n (1 - n/n_max) - k n, s(c) = basal_rate + mitosis_rate
    c / (half_saturation + c): logistic mitosis (saturating at n_max) driven by
    the growth factor c of [cells.growth_factor]. The paper's eq. 4 (after
    Sherratt et al. 1992) leaves the form of s(c) open; the logistic saturation
    and the Michaelis-Menten dependence are this code's choice. Rates: Isaksson
    et al. 2008 (MSC proliferation 0.6/day; read in public code citing the
    paper, not in the paper itself). s = k = 0 is the diffusion model.
    """

    _prefix = "cells.proliferation"

    mitosis_rate: float = param(0.6, "Growth-factor-driven mitosis rate s_1 (per cell, at "
                                "c >> half_saturation); Isaksson et al. 2008 MSC proliferation "
                                "0.6/day (unconfirmed in the paper).", "1/day", min=0.0, max=10.0)
    basal_rate: float = param(0.0, "Mitosis rate s_0 without growth factor.", "1/day",
                              min=0.0, max=10.0)
    half_saturation: float = param(0.1, "Growth factor c at which the driven mitosis is half "
                                   "its maximum (Bailon-Plaza & van der Meulen 2001 use K = 0.1 "
                                   "in their dimensionless units; unconfirmed).",
                                   "growth factor, in units of its reference concentration",
                                   min=1e-6, max=1e3)
    death_rate: float = param(0.05, "Death or removal rate k of the cells (Isaksson et al. 2008: "
                              "fibroblast apoptosis 0.05/day; unconfirmed).", "1/day",
                              min=0.0, max=10.0)


@register_section("cells.growth_factor")
@dataclass(frozen=True)
class GrowthFactorConfig(Section):
    """Mitosis-inducing growth factor c (cells.model = "proliferation").

    dc/dt = D_c lap c - decay c + production n/n_max, no flux into cortex or void,
    c = initial in the callus (the fracture haematoma) on day 0, 0 elsewhere.
    c is in units of a reference concentration (the haematoma's, by default 1).
    Values: orders of magnitude only; Bailon-Plaza & van der Meulen 2001 give
    dimensionless ones (diffusion 0.005, decay 100, production 50-500) whose
    scales were not confirmed here.
    """

    _prefix = "cells.growth_factor"

    diffusion: float = param(0.5, "Diffusion coefficient D_c of the growth factor (a protein "
                             "of ~30 kDa in tissue: ~1e-7 cm^2/s ~ 1 mm^2/day; assumed).",
                             "mm^2/day", min=0.0, max=100.0)
    decay: float = param(0.5, "Decay rate of the growth factor (half-life ~1.4 days; assumed).",
                         "1/day", min=0.0, max=100.0)
    production: float = param(0.5, "Production by the cells, per n_max of cell density "
                              "(assumed: steady state c = production/decay = 1 with cells "
                              "everywhere).", "reference concentration/day", min=0.0, max=100.0)
    initial: float = param(1.0, "Growth factor released by the fracture haematoma: c in the "
                           "callus on day 0.", "reference concentration", min=0.0, max=1e3)
