"""Predicted cost of a run, checked before day 0.

Every input that sets a step count or a size is turned into a prediction
before any work starts, so that an absurd value stops at once with the key,
the predicted count or memory and a hint, instead of a run that hangs or
dies hours later:

* ``cells.diffusion`` (with ``model.level`` / ``model.element_size``): the
  explicit cell-diffusion step takes ``ceil(1 day / stable_dt)`` substeps a
  day (:func:`tcallus.healing.diffusion.stable_dt`); refused above
  :data:`MAX_DIFFUSION_SUBSTEPS_PER_DAY` substeps or
  :data:`MAX_DIFFUSION_UPDATES_PER_DAY` cell updates a day;
* ``model.level`` / ``model.element_size``: unknowns of the poroelastic
  system and the solver's predicted peak memory against this machine's
  available memory (the direct solver's: :meth:`AutoSolver.direct_mb
  <tcallus.linsolve.auto.AutoSolver.direct_mb>`, the nested-dissection fill;
  ~2 kB per unknown for the iterative solvers);
* ``model.max_days`` with the output settings: the run folder's predicted
  size against the free disk space;
* ``loading.ramp_steps`` x ``model.max_days`` with ``solver.name``: the
  compute time (a lower bound from :data:`SOLVER_COST`; in large strain,
  ``mechanics.kinematics = "large"``, with the Newton iterations, factorisations
  and assemblies of :data:`LARGE_STRAIN_COST`), refused beyond
  ``runtime.max_hours`` (72 h by default; 0 = no limit).

The checks use only the grid (cheap: milliseconds at level 3); no Taichi
field is allocated. Costs per unit measured on the 2-core development box
(see bench/README.md); they are bounds for refusing absurd inputs, not
timings.
"""
from __future__ import annotations

import logging
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..healing import geometry as geo
from ..healing.cells import diffusion_stable_dt as stable_dt

log = logging.getLogger(__name__)

#: explicit diffusion substeps per day beyond which a run is refused (D = 1e4
#: mm^2/day at level 0 needs ~1.8e5 and runs at ~2 s a day; the paper's D at
#: level 3 needs ~2.7e3)
MAX_DIFFUSION_SUBSTEPS_PER_DAY = 1_000_000
#: substeps x elements per day beyond which a run is refused (~5 ns per
#: element update on one core: 1e11 is ~10 minutes a day)
MAX_DIFFUSION_UPDATES_PER_DAY = 1e11
SECONDS_PER_ELEMENT_UPDATE = 5e-9
#: peak memory per unknown of the iterative solvers (bytes; conservative)
ITERATIVE_BYTES_PER_UNKNOWN = 2048
#: run-folder bytes per element per saved day at full precision (npz + vtu; a
#: 120-day level-0 run wrote 89 MB for 2,880 elements)
OUTPUT_BYTES_PER_ELEMENT_DAY = 300
#: a day's mechanics per solver at N0_UNKNOWNS unknowns (the level-0 tibia): (setup s
#: per day, s per ramp step, growth exponent in the unknowns); measured on the 2-core
#: box (bench/solver.py), rounded down: predictions are lower bounds
N0_UNKNOWNS = 7272
SOLVER_COST = {
    "direct": (0.05, 0.003, 1.0),
    "taichi-ldlt": (0.1, 0.005, 1.2),
    "mg-gmres": (0.05, 0.03, 1.0),
    "jacobi-cg": (0.0, 1.0, 2.0),  # matrix-free MINRES: ~2.5 s a cold solve at level 0
    "schur-cg": (0.0, 10.0, 1.5),  # ~30 s a step at level 0 measured
}
#: the same on the 3D voxel callus (model.dimension = 3) at N0_UNKNOWNS_3D unknowns (the
#: quarter at 1 mm; bench/healing_3d.py: ~2.0 s factorisation, ~0.056 s a solve on the
#: 2-core box), rounded down; mf-mg from bench/mf_mg_3d.py (healing days, session 12:
#: 17.9 s at 1 mm, 108 s at 0.5 mm, 321,782 unknowns; before the element-wise gather and
#: the smoothed prolongations it took 2-20x the direct day, bench/axial_3d.py)
N0_UNKNOWNS_3D = 42686
SOLVER_COST_3D = {
    "direct": (1.5, 0.04, 1.3),
    "mf-mg": (1.0, 1.2, 1.0),
    "jacobi-cg": (0.0, 20.0, 1.6),
}
#: grid dimension -> (the cost table, its reference unknowns)
COSTS_BY_DIMENSION = {2: (SOLVER_COST, N0_UNKNOWNS), 3: (SOLVER_COST_3D, N0_UNKNOWNS_3D)}
#: large strain (mechanics.kinematics = "large"), per ramp step of a day: (factorisations,
#: linear solves, assembly s per element and Newton iteration) by mechanics.newton; at
#: least LARGE_STRAIN_NEWTON_MIN Newton iterations a step. Measured on the level-0 callus
#: (bench/large_strain.py): full ~2 Newton iterations and ~2 factorisations a step, ~3
#: GMRES solves; modified (the default) 1.5-2.5 factorisations a day (the day's factor
#: kept across the ramp steps) and ~6.5 solves a step; residual + tangent ~3e-6 s per
#: element and iteration. Rounded down: lower bounds (a large-strain day measured 3-3.5x a
#: small-strain one at L0-L2).
LARGE_STRAIN_NEWTON_MIN = 2
LARGE_STRAIN_COST = {"full": (1.0, 2.0, 2e-6), "modified": (0.15, 6.0, 2e-6)}
#: share of the available memory / free disk a run may be predicted to use
MEMORY_SHARE = 0.9
DISK_SHARE = 0.95


@dataclass(frozen=True)
class Prediction:
    """What a run is predicted to cost (before day 0)."""

    elements: int
    unknowns: int
    diffusion_substeps_per_day: int
    diffusion_seconds_per_day: float
    linear_solves: int
    solver: str
    solver_memory_mb: float
    output_mb: float
    seconds: float  # predicted compute time of the whole run (a lower bound)

    def describe(self) -> str:
        return (f"{self.elements} elements, {self.unknowns} unknowns, "
                f"{self.diffusion_substeps_per_day} diffusion substeps/day "
                f"(~{self.diffusion_seconds_per_day:.2g} s/day), {self.linear_solves} linear "
                f"solves, {self.solver} solver ~{self.solver_memory_mb:.0f} MB, "
                f"run folder <= ~{self.output_mb:.0f} MB, >= ~{self.seconds:.3g} s of compute")


def available_memory_mb() -> float:
    """MemAvailable from /proc/meminfo (MB); total memory elsewhere, 16 GB if unknown."""
    try:
        with open("/proc/meminfo") as f:
            info = {ln.split(":")[0]: int(ln.split()[1]) for ln in f if ":" in ln}
        return info.get("MemAvailable", info.get("MemTotal", 16 << 20)) / 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 16384.0


def free_disk_mb(folder: Path) -> float:
    p = Path(folder).resolve()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free / 2**20
    except OSError:  # pragma: no cover
        return math.inf


def _solver_memory_mb(name: str, n: int, ndim: int = 2) -> tuple[str, float]:
    """(solver that will run, its predicted peak MB); ``auto`` decides as AutoSolver does."""
    from ..linsolve.auto import AutoSolver

    if name == "auto":
        name = AutoSolver().choose(n, ndim)
    if name in ("direct", "taichi-ldlt"):
        return name, AutoSolver.direct_mb(n, ndim)
    return name, ITERATIVE_BYTES_PER_UNKNOWN * n / 2**20


def cell_substeps_per_day(config, grid) -> tuple[int, float]:
    """(explicit substeps a day of the cell model, element sweeps a day).

    The diffusion model: ``ceil(1 / stable_dt(D))``. Proliferation and lineages
    (:mod:`tcallus.healing.reaction_diffusion`): the same bound with the reaction
    rates (``rate x dt_sub <= cells.reaction_step``); proliferation sub-cycles the
    growth factor within each substep (its own diffusion and decay bound), so its
    sweeps count the growth factor's substeps too; lineages sweep ~3x per
    substep (origin, diffusion, reaction). Sweeps are what the time estimate uses.
    """
    from ..healing.reaction_diffusion import growth_substeps, n_substeps

    c = config.cells
    D = float(config.diffusion_coefficient())

    def bound(Dx: float) -> float:
        return stable_dt(grid, Dx) if Dx > 0 else math.inf

    def capped(x: float) -> int:
        return int(min(x, 2**62)) if math.isfinite(x) else 2**62

    if c.model == "diffusion" and not c.moving_origin:
        if D <= 0:
            return 0, 0.0
        ratio = 1.0 / stable_dt(grid, D)
        n = capped(math.ceil(ratio)) if math.isfinite(ratio) else 2**62
        return n, float(n)
    if c.model == "lineages":
        L = c.lineages
        rate = max(L.msc_proliferation + L.msc_apoptosis + L.differentiation_rate,
                   L.fibroblast_proliferation + L.fibroblast_apoptosis + L.mismatch_apoptosis,
                   L.chondrocyte_proliferation + L.chondrocyte_apoptosis + L.mismatch_apoptosis,
                   L.osteoblast_proliferation + L.osteoblast_apoptosis + L.mismatch_apoptosis)
        n = n_substeps(1.0, bound(D), rate, c.reaction_step)
        return capped(n), 3.0 * n
    p, g = c.proliferation, c.growth_factor
    if c.model == "diffusion":  # moving origin: the proliferation kernels at zero rates
        rate, Dc, decay, prod = 0.0, 0.0, 0.0, 0.0
    else:
        rate = p.basal_rate + p.mitosis_rate + p.death_rate
        Dc, decay, prod = g.diffusion, g.decay, g.production
    n, m = growth_substeps(1.0, bound(D), rate, bound(Dc), decay, prod, Dc, c.reaction_step)
    return capped(n), 2.0 * n * (1 + m)


def _cell_model_hint(config) -> str:
    """The other keys that set the substeps of cells.model (empty for diffusion)."""
    c = config.cells
    if c.model == "proliferation":
        return (f"; with cells.model = \"proliferation\" also cells.reaction_step = "
                f"{c.reaction_step:g} with the [cells.proliferation] rates, and "
                f"cells.growth_factor.diffusion = {c.growth_factor.diffusion:g} mm^2/day and "
                f"cells.growth_factor.decay = {c.growth_factor.decay:g} 1/day")
    if c.model == "lineages":
        return (f"; with cells.model = \"lineages\" also cells.reaction_step = "
                f"{c.reaction_step:g} with the [cells.lineages] rates")
    return ""


def predict(config) -> Prediction:
    """The :class:`Prediction` of ``config`` (builds the grid only)."""
    from ..healing.discretisation import DIMENSIONS

    m = config.model
    grid = DIMENSIONS[m.dimension].geometry(config).grid
    elements = int(grid.n_elements)
    ndim = int(grid.ndim)
    # u and p per node of an active element (an upper bound: less the prescribed ones)
    unknowns = int((ndim + 1) * int(grid.active_nodes().sum()))
    substeps, sweeps = cell_substeps_per_day(config, grid)
    solver, mem = _solver_memory_mb(config.solver.name, unknowns, ndim)
    days = int(m.max_days) + 1
    every = max(1, int(getattr(config.output, "fields_every", 1) or 1))
    saved_days = min(days, math.ceil(days / every) + len(getattr(config.output, "map_days", ())) + 1)
    out_mb = OUTPUT_BYTES_PER_ELEMENT_DAY * elements * saved_days / 2**20
    costs, n0 = COSTS_BY_DIMENSION[ndim]
    setup, step, expo = costs.get(solver, costs["direct"])
    grow = (unknowns / n0) ** expo
    diffusion_s = sweeps * elements * SECONDS_PER_ELEMENT_UPDATE
    steps = int(config.loading.ramp_steps)
    # the analysis runs on the days that are multiples of model.mechanics_every
    mdays = math.ceil(days / max(1, int(getattr(m, "mechanics_every", 1))))
    solves = mdays * steps
    mech = getattr(config, "mechanics", None)
    if getattr(mech, "kinematics", "small") == "large":
        # large strain: Newton iterations per ramp step, each with its element assembly,
        # factorisations and GMRES solves (LARGE_STRAIN_COST, lower bounds)
        fact, sol, asm = LARGE_STRAIN_COST[getattr(mech, "newton", "full")]
        day_mech = grow * (setup * max(1.0, fact * steps) + step * sol * steps) \
            + asm * elements * LARGE_STRAIN_NEWTON_MIN * steps
        seconds = mdays * day_mech + days * diffusion_s
        solves = int(mdays * sol * steps)
    else:
        seconds = mdays * grow * (setup + step * steps) + days * diffusion_s
    return Prediction(elements=elements, unknowns=unknowns, diffusion_substeps_per_day=substeps,
                      diffusion_seconds_per_day=diffusion_s,
                      linear_solves=solves, solver=solver,
                      solver_memory_mb=mem, output_mb=out_mb, seconds=seconds)


def _spacing_keys(config) -> str:
    """The keys that set the grid spacing, with their values (for messages)."""
    m = config.model
    if m.dimension == 3:
        return f"model.voxel_size = {m.voxel_size:g} mm (model.dimension = 3)"
    return f"model.level = {m.level} (model.element_size = {m.element_size:g} mm)"


def check_run(config, folder: Path | None = None) -> Prediction:
    """Refuse (:class:`~tcallus.errors.InputError`) a run whose predicted cost is absurd.

    Returns the prediction (logged at INFO) when the run can go ahead.
    """
    p = predict(config)
    D = config.diffusion_coefficient()
    updates = p.diffusion_seconds_per_day / SECONDS_PER_ELEMENT_UPDATE
    if (p.diffusion_substeps_per_day > MAX_DIFFUSION_SUBSTEPS_PER_DAY
            or updates > MAX_DIFFUSION_UPDATES_PER_DAY):
        raise InputError(
            f"cells.diffusion = {D:g} mm^2/day: the explicit cell-diffusion step would take "
            f"{p.diffusion_substeps_per_day:.3g} substeps per day on this grid "
            f"({p.elements} elements at {_spacing_keys(config)}, "
            f"~{p.diffusion_seconds_per_day:.3g} s a day; limit "
            f"{MAX_DIFFUSION_SUBSTEPS_PER_DAY:.0e} substeps and "
            f"{MAX_DIFFUSION_UPDATES_PER_DAY:.0e} element updates a day); "
            "measured progenitor-cell diffusion coefficients are of order 0.1-10 mm^2/day "
            "(the paper: 2.37, 0.34 for all origins): lower cells.diffusion "
            "(0 = the paper's value) or "
            + ("raise model.voxel_size" if config.model.dimension == 3 else "model.level")
            + _cell_model_hint(config))
    if (config.model.dimension == 3 and config.loading.shear_force != 0.0
            and p.solver in ("mf-mg", "jacobi-cg")):
        raise InputError(f"loading.shear_force with {_spacing_keys(config)}: {p.unknowns} "
                         f"unknowns need the {p.solver} solver (the direct factor would not "
                         "fit), which does not take the guided end's shared unknown; raise "
                         "model.voxel_size")
    nail = getattr(config, "nail", None)
    if (nail is not None and nail.radius > 0 and nail.interface == "sliding"
            and p.solver != "direct"):
        raise InputError(f"nail.interface = 'sliding' with {_spacing_keys(config)}: "
                         f"{p.unknowns} unknowns need the {p.solver} solver (the direct "
                         "factor would not fit), which does not know the sliding unknowns; "
                         + ("raise model.voxel_size" if config.model.dimension == 3
                            else "lower model.level"))
    avail = available_memory_mb()
    if p.solver_memory_mb > MEMORY_SHARE * avail:
        if config.model.dimension == 3:
            hint = ("raise model.voxel_size, or use solver.name = \"mf-mg\" (memory linear in "
                    "the unknowns)" if p.solver == "direct" else "raise model.voxel_size")
        else:
            hint = ("use solver.name = \"mg-gmres\" (memory linear in the unknowns) or a lower "
                    "model.level" if p.solver in ("direct", "taichi-ldlt") else
                    "lower model.level or raise model.element_size")
        raise InputError(
            f"{_spacing_keys(config)}: {p.unknowns} unknowns; the {p.solver} solver "
            f"would need ~{p.solver_memory_mb:.0f} MB, this machine has {avail:.0f} MB "
            f"available; {hint}")
    limit = float(getattr(config.runtime, "max_hours", 0.0) or 0.0)
    if limit and p.seconds > 3600.0 * limit:
        raise InputError(
            f"runtime.max_hours = {limit:g}: this run is predicted to take at least "
            f"{p.seconds / 3600:.3g} hours ({p.linear_solves} linear solves with the {p.solver} "
            f"solver on {p.unknowns} unknowns: model.max_days = {config.model.max_days}, "
            f"loading.ramp_steps = {config.loading.ramp_steps}, "
            f"{_spacing_keys(config)}); use a faster solver.name (direct), fewer "
            "loading.ramp_steps or days, or raise runtime.max_hours (0 = no limit)")
    if folder is not None:
        free = free_disk_mb(folder)
        if p.output_mb > DISK_SHARE * free:
            raise InputError(
                f"model.max_days = {config.model.max_days}: the run folder {folder} would grow "
                f"to ~{p.output_mb:.0f} MB with the output settings, and {free:.0f} MB are free "
                "there; raise output.fields_every, set output.vtk = false, or choose another "
                "--out")
        if p.output_mb > 0.5 * free:
            log.warning("the run folder may take ~%.0f MB of the %.0f MB free", p.output_mb, free)
    log.info("predicted cost: %s", p.describe())
    return p
