"""The daily healing loop of Lacroix & Prendergast (2002), paper Fig. 2.

Day 0 analyses the initial callus (granulation tissue everywhere, cells only
on the origin layer, or everywhere for ``instant``) and applies the first
differentiation. Each day d >= 1 then

1. spreads progenitor cells for one day, dn/dt = D lap(n) (eq. 3);
2. sets element properties by the rule of mixtures (eq. 2) between
   granulation tissue and the differentiated tissue, whose properties are
   averaged over the last ``smoothing_days`` days (temporal smoothing);
3. runs the poroelastic analysis of the 500 N ramp over 0.5 s;
4. takes the stimuli at peak load (octahedral shear strain gamma, fluid
   velocity v) and classifies S = gamma/a + v/b into a tissue for the day.

Only callus elements (gap, internal and external callus) differentiate;
cortex and marrow keep their properties, and cells spread through callus and
marrow. The loop reports each finished day to observers (writers, progress,
plots); the physics here does no I/O.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Iterable, Protocol

import numpy as np
from scipy import ndimage

from ..linsolve.base import SolverError
from ..linsolve.registry import solver_from_config
from ..poro.assembly import ElementMaterials
from ..poro.dofs import BoundaryConditions
from ..poro.ramp import PoroelasticModel, ramp_history
from . import geometry as geo
from .diffusion import CellDiffusion
from .regulation import FRACTION_NAMES, RegulationParams, TissueHistory, classify, mix, stimulus
from .tissues import M4_TO_MM4, TissueCode

log = logging.getLogger(__name__)

#: the paper's diffusion coefficients (mm^2/day)
D_SINGLE_ORIGIN = 2.37
D_ALL_ORIGINS = 0.34
ORIGINS = ("soft_tissue", "periosteum", "marrow", "all", "instant")
REGULATED_REGIONS = (geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS)
#: regions reported in the history (name -> region codes)
REPORT_REGIONS = {
    "gap": (geo.GAP,),
    "internal": (geo.INTERNAL_CALLUS,),
    "external": (geo.EXTERNAL_CALLUS,),
    "callus": REGULATED_REGIONS,
}
TISSUE_TABLE_NAMES = ("granulation", "fibrous", "cartilage", "marrow", "immature_bone",
                      "mature_bone", "cortical_bone")


class SimulationError(RuntimeError):
    """A day could not be computed (names the day, region and cause)."""


def diffusion_coefficient(config) -> float:
    """D in mm^2/day: the configured value, or the paper's for the origin."""
    if config.cells.diffusion > 0:
        return float(config.cells.diffusion)
    return D_ALL_ORIGINS if config.model.origin == "all" else D_SINGLE_ORIGIN


def tissue_table(config, resorbed_as: str):
    """Per-code (E MPa, nu, k mm^4/(N s), porosity) arrays from the config."""
    n = max(int(c) for c in TissueCode) + 1
    E, nu, k, phi = (np.zeros(n) for _ in range(4))
    for name in TISSUE_TABLE_NAMES:
        t = getattr(config.tissues, name)
        c = int(TissueCode[name.upper()])
        E[c], nu[c], k[c], phi[c] = t.E, t.nu, t.permeability * M4_TO_MM4, t.porosity
    r = int(TissueCode[resorbed_as.upper()])
    c = int(TissueCode.RESORPTION)
    E[c], nu[c], k[c], phi[c] = E[r], nu[r], k[r], phi[r]
    return E, nu, k, phi


@dataclass
class HealingState:
    """Everything needed to continue a run after ``day`` (checkpointable)."""

    day: int
    cells: np.ndarray              # (nr, nz) progenitor-cell density
    history: TissueHistory         # differentiated tissues of the last days
    ifs_log: list = field(default_factory=list)
    fraction_log: list = field(default_factory=list)
    bridged_day: int | None = None


@dataclass
class DayResult:
    day: int
    ifs: float                     # interfragmentary strain (compression positive)
    row: dict                      # history.csv row
    fields: dict                   # per-element and nodal arrays of the day
    settled: bool = False
    state: "HealingState | None" = None  # the state after this day


class Observer(Protocol):
    def on_day(self, sim: "HealingSimulation", result: DayResult) -> None: ...


class HealingSimulation:
    """One healing scenario on one grid; see module docstring."""

    def __init__(self, config):
        self.config = config
        m, g = config.model, config.geometry
        self.geometry = geo.build_callus_model(
            geo.CallusDimensions(**config.geometry_dims_dict()), h=m.element_size, level=m.level,
            far_field_factor=m.far_field_factor, drained=tuple(g.drained_faces))
        gm = self.geometry
        self.grid = gm.grid
        self.region = gm.region
        self.regulated = np.isin(gm.region, REGULATED_REGIONS)
        self.origin = m.origin
        self.D = diffusion_coefficient(config)
        r = config.regulation
        self.reg_params = RegulationParams(
            a=r.a, b_um_per_s=r.b, resorption_max=r.mature_bone_above,
            mature_bone_max=r.immature_bone_above, immature_bone_max=r.cartilage_above,
            cartilage_max=r.fibrous_above)
        self.table = tissue_table(config, r.resorbed_tissue)
        L = config.loading
        bc = BoundaryConditions(fix_ur=gm.axis_nodes, fix_uz=gm.symmetry_nodes,
                                drained=gm.drained_nodes, load_mode=L.load_mode,
                                load_nodes=gm.load_nodes, load_faces=gm.load_faces)
        self.times, self.forces = ramp_history(L.peak_force, L.ramp_time, L.ramp_steps)
        self.poro = PoroelasticModel(self.grid, bc, self._materials(self.initial_state()),
                                     solver=solver_from_config(config.solver),
                                     stab_factor=config.solver.stabilisation)
        src = np.zeros_like(self.regulated) if self.origin == "instant" else gm.origin_masks[self.origin]
        self.cells = CellDiffusion(self.grid, gm.cell_domain, src, n_max=config.cells.n_max)
        self.volumes = self.grid.element_volumes()
        self._bone_codes = (int(TissueCode.IMMATURE_BONE), int(TissueCode.MATURE_BONE))

    # state ---------------------------------------------------------------
    def initial_state(self) -> HealingState:
        gm = self.geometry
        nmax = self.config.cells.n_max
        if self.origin == "instant":
            n = np.where(gm.cell_domain, nmax, 0.0)
        else:
            n = np.where(gm.origin_masks[self.origin], nmax, 0.0)
        hist = TissueHistory(self.grid.n_elements, self.config.regulation.smoothing_days,
                             resorbed_as=self.config.regulation.resorbed_tissue,
                             table=self.table[:3])
        return HealingState(day=-1, cells=n, history=hist)

    # properties ------------------------------------------------------------
    def _materials(self, state: HealingState) -> ElementMaterials:
        """Element properties: fixed tissues by region, rule of mixtures in the callus."""
        E, nu, k, phi = self.table
        reg = self.region
        base = np.full(reg.shape, int(TissueCode.GRANULATION))
        base[reg == geo.CORTEX] = int(TissueCode.CORTICAL_BONE)
        base[reg == geo.MARROW] = int(TissueCode.MARROW)
        Ee, nue, ke, phie = E[base], nu[base], k[base], phi[base]
        f = np.clip(state.cells / self.config.cells.n_max, 0.0, 1.0)
        mode = self.config.regulation.permeability_mixing
        Et, nut, kt = (a.reshape(reg.shape) for a in state.history.mean_properties(mode))
        g = int(TissueCode.GRANULATION)
        R = self.regulated
        Ee = np.where(R, mix(E[g], Et, f), Ee)
        nue = np.where(R, mix(nu[g], nut, f), nue)
        ke = np.where(R, mix(k[g], kt, f, mode), ke)
        return ElementMaterials(E=Ee, nu=nue, perm=ke, porosity=phie)

    # one day -----------------------------------------------------------------
    def advance(self, state: HealingState) -> DayResult:
        """Compute day ``state.day + 1`` in place and return its results."""
        day = state.day + 1
        t0 = time.perf_counter()
        if day > 0 and self.origin != "instant":
            state.cells = self.cells.step(state.cells, self.D, 1.0)
        mats = self._materials(state)
        self.poro.set_materials(mats)
        try:
            res = self.poro.run(self.times, self.forces)
        except SolverError as exc:
            raise SimulationError(f"day {day}: poroelastic solve failed: {exc}") from exc
        t_fe = time.perf_counter() - t0
        st = self.poro.stimuli(res.x, velocity=self.config.regulation.velocity)
        self._check_finite(day, res.x, st)
        gamma = st["octahedral_shear_strain"].reshape(self.region.shape)
        vel = st["fluid_velocity_um_s"].reshape(self.region.shape)
        S = stimulus(gamma, vel, self.reg_params)
        codes = classify(S, self.reg_params)
        codes = np.where(self.regulated, codes, int(TissueCode.RESORPTION))  # unused outside callus
        # record only differentiated codes in the callus; outside it the rows are ignored
        state.history.push(codes.ravel())
        state.day = day
        ur, uz, p = self.poro.nodal(res.x)
        ifs = -self.geometry.interfragmentary_strain(uz)
        fr = state.history.tissue_fractions(
            np.clip(state.cells / self.config.cells.n_max, 0.0, 1.0).ravel())
        fr = {k: np.where(self.regulated, v.reshape(self.region.shape), 0.0) for k, v in fr.items()}
        row = self._history_row(day, ifs, fr, gamma, vel, S, state, res, time.perf_counter() - t0, t_fe)
        state.ifs_log.append(ifs)
        state.fraction_log.append(np.array([row[f"{r}_{t}"] for r in REPORT_REGIONS
                                            for t in FRACTION_NAMES]))
        if state.bridged_day is None and self.bridged(fr):
            state.bridged_day = day
        row["bridged"] = int(state.bridged_day is not None)
        fields = {
            "cells": state.cells.copy(), "E": mats.E.reshape(self.region.shape),
            "nu": mats.nu.reshape(self.region.shape),
            "permeability_mm4": mats.perm.reshape(self.region.shape),
            "porosity": mats.porosity.reshape(self.region.shape),
            "stimulus": S, "tissue_code": codes,
            **{f"fraction_{k}": v for k, v in fr.items()},
            **{k: v.reshape(self.region.shape) for k, v in st.items()},
            "u_r": ur, "u_z": uz, "p": p,
        }
        return DayResult(day=day, ifs=ifs, row=row, fields=fields, settled=self.settled(state),
                         state=state)

    def _check_finite(self, day, x, st):
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"day {day}: non-finite displacement/pressure in the solution")
        g = st["octahedral_shear_strain"].reshape(self.region.shape)
        limit = self.config.solver.strain_limit
        bad = ~np.isfinite(g) | (g > limit)
        if bad.any():
            # report the worst element
            i, j = np.unravel_index(np.argmax(np.where(bad, np.nan_to_num(g, nan=np.inf), -1.0)), g.shape)
            name = geo.REGION_NAMES.get(int(self.region[i, j]), "?").replace("_", " ")
            rc, zc = (c[i, j] for c in self.grid.element_centres())
            raise SimulationError(
                f"day {day}: octahedral shear strain {g[i, j]:.3g} in the {name} (element "
                f"({int(i)}, {int(j)}) at r = {rc:.2f} mm, z = {zc:.2f} mm) exceeds solver.strain_limit "
                f"= {limit:g}: strain explosion, the small-strain model is invalid there (check "
                "tissue moduli and the load)")

    def _history_row(self, day, ifs, fr, gamma, vel, S, state, res, seconds, t_fe) -> dict:
        row = {"day": day, "ifs": ifs}
        V = self.volumes
        for rname, codes in REPORT_REGIONS.items():
            m = np.isin(self.region, codes)
            w = V[m] / V[m].sum()
            for t in FRACTION_NAMES:
                row[f"{rname}_{t}"] = float(np.sum(fr[t][m] * w))
            row[f"{rname}_gamma_mean"] = float(np.sum(gamma[m] * w))
            row[f"{rname}_gamma_max"] = float(gamma[m].max())
            row[f"{rname}_velocity_mean_um_s"] = float(np.sum(vel[m] * w))
            row[f"{rname}_velocity_max_um_s"] = float(vel[m].max())
        for pname, e in self.geometry.probes.items():
            row[f"probe_{pname}_gamma"] = float(gamma.ravel()[e])
            row[f"probe_{pname}_velocity_um_s"] = float(vel.ravel()[e])
            row[f"probe_{pname}_stimulus"] = float(S.ravel()[e])
        row["cells_mean"] = float(np.sum(state.cells[self.geometry.cell_domain] * V[self.geometry.cell_domain])
                                  / V[self.geometry.cell_domain].sum() / self.config.cells.n_max)
        row["solver_iterations"] = int(np.sum(res.iterations))
        row["newton_iterations"] = int(np.sum(res.newton_iterations))
        row["seconds_fe"] = t_fe
        row["seconds"] = seconds
        return row

    # healing measures --------------------------------------------------------
    def bridged(self, fr: dict) -> bool:
        """A connected path of bone elements joins the cortex to the fracture plane.

        Bone element: immature + mature bone fraction >= 0.5. Path: 4-connected
        through bone callus elements, starting next to the cortex and reaching
        the symmetry plane z = 0 (first row of elements).
        """
        bone = self.regulated & ((fr["immature_bone"] + fr["mature_bone"]) >= 0.5)
        lab, nlab = ndimage.label(bone | (self.region == geo.CORTEX))
        if nlab == 0:
            return False
        cortex_labels = set(np.unique(lab[self.region == geo.CORTEX])) - {0}
        bottom_labels = set(np.unique(lab[:, 0][bone[:, 0]])) - {0}
        return bool(cortex_labels & bottom_labels)

    def settled(self, state: HealingState) -> bool:
        """IFS and region tissue fractions changed less than the tolerances
        over the last ``window_days`` days (and day >= min_days)."""
        eq = self.config.equilibrium
        w = eq.window_days
        if not eq.enabled or state.day < max(eq.min_days, w) or len(state.ifs_log) <= w:
            return False
        ifs = np.asarray(state.ifs_log[-(w + 1):])
        fr = np.asarray(state.fraction_log[-(w + 1):])
        return bool(np.ptp(ifs) <= eq.ifs_tol and np.max(np.ptp(fr, axis=0)) <= eq.fraction_tol)

    # the loop ------------------------------------------------------------------
    def run(self, observers: Iterable[Observer] = (), state: HealingState | None = None,
            max_days: int | None = None) -> HealingState:
        """Run days until equilibrium or ``max_days`` (day 0 counts as the initial analysis)."""
        state = self.initial_state() if state is None else state
        last = self.config.model.max_days if max_days is None else max_days
        observers = list(observers)
        while state.day < last:
            r = self.advance(state)
            for ob in observers:
                ob.on_day(self, r)
            if r.settled:
                log.info("equilibrium reached on day %d (IFS %.4g)", r.day, r.ifs)
                break
        return state
