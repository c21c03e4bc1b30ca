"""Cell models: the biology step of the daily loop, with its own named state arrays.

A *cell model* is any object with (:class:`CellModel`)::

    name            str, e.g. "diffusion" (cells.model)
    state_names     names of its per-element state arrays, e.g. ("cells",)
    initial_arrays() -> {name: array}     its state at day 0
    step(arrays, dt) -> {name: array}     its state after dt days (new arrays)
    cell_fraction(arrays) -> array        f = n / n_max in [0, 1] per element
    parameters_used() -> dict             recorded in summary.json

and optionally ``tissue_fractions(arrays) -> {name: array}`` (keys
:data:`~tcallus.healing.materials.FRACTION_NAMES`, element shape, summing
to 1): a model with it (lineages) sets the tissue fractions, and through the
rule of mixtures the materials, from its own cells instead of from the tissue
history times ``cell_fraction``. Models without it keep the paper's path.

``arrays`` is the whole healing state (:class:`~tcallus.healing.simulation.HealingState`
``.arrays``, read only): a model may read arrays of other parts of the state
(the tissue history, ``history.*``), e.g. to let differentiated cells follow
the tissue of the last days. ``cell_fraction`` is what the rule of mixtures
(paper eq. 2) and the tissue fractions use. Arrays have the element grid's
shape; the interface does not depend on the grid's dimension (a model's
constructor may). The daily loop stores the returned arrays in the state, and
the checkpoint saves and restores them by name.

Models are chosen by ``cells.model`` (:data:`CELL_MODELS`: name ->
factory(config, geometry)); :func:`make_cell_model` builds one.

The paper's model (``"diffusion"``, :class:`DiffusionCells`): progenitor cells
spread by diffusion from the origin layer, held at ``n = n_max`` there
(paper eq. 3, numerics in :mod:`tcallus.healing.diffusion`), with the
diffusion coefficient of :func:`diffusion_coefficient`. Origins
(:data:`ORIGINS`): the boundary layers of :mod:`tcallus.healing.geometry`
(paper Fig. 5), or ``"instant"``: cells everywhere from day 0 at ``n_max``,
and nothing spreads. Study origins (:data:`STUDY_ORIGINS`, not the paper's):
``"internal"``, cells held at ``n_max`` in the internal callus and the gap from
day 0, and nothing spreads (D = 0): the test of the medullary route
(docs/model.md, "The marrow origin").

Further models: ``"proliferation"`` (paper eq. 4, mitosis and death with a
growth factor; :mod:`tcallus.healing.proliferation`) and ``"lineages"``
(MSCs, fibroblasts, chondrocytes, osteoblasts; :mod:`tcallus.healing.lineages`);
``cells.moving_origin`` lets the soft-tissue origin follow the callus
(:mod:`tcallus.healing.moving_origin`; for ``"diffusion"`` through the
proliferation kernels with zero rates).

Units: days, mm^2/day; densities in the unit of ``n_max`` (normally 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping, Protocol

import numpy as np

from .geometry import HELD_ORIGIN_REGIONS, ORIGIN_LAYERS
from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

#: cell origins: the boundary layers of paper Fig. 5 (soft tissue, periosteum,
#: marrow, all three) and "instant" (cells everywhere at day 0, n = n_max)
ORIGINS = tuple(ORIGIN_LAYERS) + ("instant",)
#: study origins, not the paper's (not among the reproduced scenarios): regions held at
#: n_max from day 0 with nothing spreading; "internal" = the internal callus and the gap
STUDY_ORIGINS = tuple(HELD_ORIGIN_REGIONS)
#: the allowed values of model.origin
ALLOWED_ORIGINS = ORIGINS + STUDY_ORIGINS
#: origins from which nothing spreads (D = 0)
NON_SPREADING_ORIGINS = ("instant",) + STUDY_ORIGINS
#: the paper's diffusion coefficients (mm^2/day), section 2.3: one origin, all three
PAPER_DIFFUSION_SINGLE = 2.37
PAPER_DIFFUSION_ALL = 0.34


def diffusion_coefficient(origin: str, configured: float = 0.0) -> float:
    """Cell diffusion coefficient D (mm^2/day) the diffusion model uses.

    ``configured`` (``cells.diffusion``) if > 0; otherwise the paper's value
    for ``origin``: 2.37 for a single origin, 0.34 for "all". 0 for "instant"
    and the study origins ("internal"), whatever is configured: the cells are
    where they are from day 0, nothing spreads.
    """
    if origin not in ALLOWED_ORIGINS:
        raise ValueError(f"origin={origin!r}; allowed: {', '.join(ALLOWED_ORIGINS)}")
    if origin in NON_SPREADING_ORIGINS:
        return 0.0
    if configured > 0:
        return float(configured)
    return PAPER_DIFFUSION_ALL if origin == "all" else PAPER_DIFFUSION_SINGLE


class CellModel(Protocol):
    """The biology step (see the module docstring)."""

    name: str
    state_names: tuple[str, ...]

    def initial_arrays(self) -> dict[str, np.ndarray]: ...

    def step(self, arrays: Mapping[str, np.ndarray], dt: float) -> dict[str, np.ndarray]: ...

    def cell_fraction(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray: ...

    def parameters_used(self) -> dict: ...


class DiffusionCells:
    """Progenitor cells by diffusion from an origin layer (paper eq. 3); state ``cells``.

    ``domain``: elements where cells live (callus and marrow); ``source``: the
    origin layer (or held region, D = 0), held at ``n_max``; ``None`` for the
    "instant" origin (cells at ``n_max`` on the whole domain from day 0, no
    spreading). ``D`` in mm^2/day.
    """

    name = "diffusion"
    state_names = ("cells",)

    def __init__(self, grid, domain: np.ndarray, source: np.ndarray | None, *, D: float,
                 n_max: float = 1.0):
        if not (n_max > 0 and math.isfinite(n_max)):
            raise ValueError(f"n_max={n_max} must be finite and > 0")
        self.domain = np.asarray(domain, dtype=bool)
        self.source = None if source is None else np.asarray(source, dtype=bool)
        self.D = float(D)
        self.n_max = float(n_max)
        self._solver = None
        if self.source is not None:
            self._solver = cell_diffusion(grid, self.domain, self.source, n_max=self.n_max)

    @classmethod
    def from_config(cls, config, geometry) -> "DiffusionCells":
        """``model.origin``, ``cells.diffusion`` and ``cells.n_max`` on a callus model."""
        origin = config.model.origin
        D = diffusion_coefficient(origin, config.cells.diffusion)
        source = None if origin == "instant" else geometry.origin_masks[origin]
        return cls(geometry.grid, geometry.cell_domain, source, D=D, n_max=config.cells.n_max)

    def initial_arrays(self) -> dict[str, np.ndarray]:
        mask = self.domain if self.source is None else self.source
        return {"cells": np.where(mask, self.n_max, 0.0)}

    def step(self, arrays: Mapping[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
        if self._solver is None:  # instant: nothing spreads
            return {"cells": arrays["cells"]}
        return {"cells": self._solver.step(arrays["cells"], self.D, dt)}

    def cell_fraction(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.clip(arrays["cells"] / self.n_max, 0.0, 1.0)

    def parameters_used(self) -> dict:
        out = {"model": self.name, "n_max": self.n_max}
        if self._solver is not None:
            out["diffusion_mm2_per_day"] = self.D
        return out


def cell_diffusion(grid, domain, source, *, n_max: float):
    """The finite-volume diffusion solver of ``grid``: the axisymmetric one
    (:class:`tcallus.healing.diffusion.CellDiffusion`) or, on a 3D structured grid, the
    voxel one (:class:`tcallus.healing.diffusion3d.CellDiffusion3D`)."""
    # imported here: this module is imported by the config, which must not load Taichi
    from ..grids.structured import StructuredGrid

    if isinstance(grid, StructuredGrid):
        from .diffusion3d import CellDiffusion3D as solver
    else:
        from .diffusion import CellDiffusion as solver
    return solver(grid, domain, source, n_max=n_max)


def diffusion_stable_dt(grid, D: float) -> float:
    """The largest explicit substep (days) of :func:`cell_diffusion` on ``grid`` for ``D``
    (mm^2/day), without allocating a solver (the preflight's bound)."""
    from ..grids.structured import StructuredGrid

    if isinstance(grid, StructuredGrid):
        from .diffusion import SAFETY
        from .diffusion3d import face_coefficients

        gmax = float(face_coefficients(grid, grid.active)[0].sum(-1).max())
        return math.inf if D == 0.0 or gmax == 0.0 else SAFETY / (D * gmax)
    from .diffusion import stable_dt

    return stable_dt(grid, D)


def _diffusion(config, geometry) -> CellModel:
    """The paper's model; with ``cells.moving_origin`` the proliferation kernels at
    s = k = 0 and no growth factor (equal to diffusion, with the moving source)."""
    if not config.cells.moving_origin:
        return DiffusionCells.from_config(config, geometry)
    from .proliferation import ProliferationCells

    return ProliferationCells.from_config(
        config, geometry, basal_rate=0.0, mitosis_rate=0.0, death_rate=0.0, gf_diffusion=0.0,
        gf_decay=0.0, gf_production=0.0, gf_initial=0.0, name="diffusion")


def _proliferation(config, geometry) -> CellModel:
    """Eq. (4): :class:`tcallus.healing.proliferation.ProliferationCells`."""
    from .proliferation import ProliferationCells

    return ProliferationCells.from_config(config, geometry)


def _lineages(config, geometry) -> CellModel:
    """MSCs and three lineages: :class:`tcallus.healing.lineages.LineageCells`."""
    from .lineages import LineageCells

    return LineageCells.from_config(config, geometry)


#: ``cells.model`` -> factory(config, geometry) -> cell model
CELL_MODELS: Mapping[str, Callable[..., CellModel]] = MappingProxyType({
    "diffusion": _diffusion,
    "proliferation": _proliferation,
    "lineages": _lineages,
})


def make_cell_model(config, geometry) -> CellModel:
    """The cell model ``config.cells.model`` on ``geometry`` (a callus model)."""
    name = config.cells.model
    if name not in CELL_MODELS:
        raise ValueError(f"unknown cell model {name!r}; allowed: {', '.join(CELL_MODELS)}")
    return CELL_MODELS[name](config, geometry)


# configuration section ([cells]) ---------------------------------------------------------------
@register_section("cells")
@dataclass(frozen=True)
class CellsConfig(Section):
    """Progenitor cells: the cell model and its parameters (paper eq. 3; eq. 4 and the
    lineages in the sub-sections)."""

    _prefix = "cells"

    model: str = param("diffusion", "Cell model (tcallus.healing.cells): diffusion = the paper's "
                       "spreading by diffusion from the origin (eq. 3); proliferation = eq. 4 "
                       "(mitosis driven by a growth factor, death); lineages = MSCs, "
                       "fibroblasts, chondrocytes and osteoblasts (Isaksson et al. 2008).",
                       choices=tuple(CELL_MODELS))
    moving_origin: bool = param(False, "Let the soft-tissue cell origin follow the callus as it "
                                "resorbs: each day the source is the layer of non-resorbed "
                                "callus elements facing the surrounding soft tissue (void, or "
                                "resorbed callus connected to it); docs/model.md. Periosteal "
                                "and marrow origins stay fixed.")
    reaction_step: float = param(0.1, "Largest (per-cell rate x substep) of the reaction terms "
                                 "(proliferation, lineages): bounds the splitting error and keeps "
                                 "the lineage densities positive.", "dimensionless", min=0.001,
                                 max=0.5)
    diffusion: float = param(0.0, "Cell diffusion coefficient D; 0 selects the paper's value "
                             f"for the origin ({PAPER_DIFFUSION_SINGLE} for a single origin, "
                             f"{PAPER_DIFFUSION_ALL} for 'all'); unused for 'instant' and 'internal'.",
                             "mm^2/day", min=0.0)
    n_max: float = param(1.0, "Maximum cell density (the source value); densities are "
                         "normalised by it.", "cells, normalised", min=0.0, min_exclusive=True)
