"""The ``auto`` solver: ``direct`` while its factor fits in memory, then the multigrid
solver of the grid's dimension (``mg-gmres`` in 2D, ``mf-mg`` in 3D)."""
from __future__ import annotations

import logging

import numpy as np

from .base import LinearSolver

log = logging.getLogger(__name__)


def _mem_total_mb() -> float:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 16384.0


class AutoSolver(LinearSolver):
    """The fastest solver that fits: ``direct`` (factorised once per day) while
    its predicted peak memory stays below ``memory_fraction`` of the machine's
    memory, ``mg-gmres`` beyond (or from ``threshold`` unknowns when given).
    ``processes``: the direct solver's processes (``solver.processes``; 0 =
    automatic, :meth:`~tcallus.linsolve.direct.solver.DirectSolver.tree_processes`).

    Measured by bench/solver.py on the 2-core development machine (one day,
    10-step ramp, callus model): the multifrontal direct solver's day is ~3x
    faster than mg-gmres at every level L0..L3 (7k..456k unknowns), so on
    time alone there is no crossover up to L3. Its factor holds about
    11 n log2(n) values for n unknowns (nested dissection of a 2-D grid:
    168 per unknown at L2, ~200 at L3), so mg-gmres, whose memory grows
    linearly, takes over where a factorisation would no longer fit.
    """

    name = "auto"
    #: factor values per unknown and log2(unknowns), fitted at L2-L3
    DIRECT_ENTRIES_PER_DOF_LOG = 11.0
    #: 3D grids: factor values per unknown^(4/3) (nested dissection of a 3D grid), fitted on
    #: the hexahedral boxes of bench/hex_box.py: 7.9M values at 15,262 unknowns (20.9), 24.7M
    #: at 35,326 (21.3)
    DIRECT_ENTRIES_3D = 21.3
    #: peak memory over the factor's (the step matrix, transient fronts), measured at L2-L3
    DIRECT_OVERHEAD = 1.5

    def __init__(self, threshold: int | None = None, memory_fraction: float = 0.4,
                 processes: int = 0, **mg_options):
        super().__init__()
        if not 0 < memory_fraction <= 1:
            raise ValueError(f"memory_fraction={memory_fraction} must be in (0, 1]")
        self.threshold = None if threshold is None else int(threshold)
        self.memory_fraction = float(memory_fraction)
        self._mg_options = mg_options
        self.processes = int(processes)
        self.inner: LinearSolver | None = None

    def choose(self, n: int, ndim: int = 2) -> str:
        """'direct', or beyond it the multigrid solver of the dimension ('mg-gmres' in
        2D, 'mf-mg' in 3D), for a system of n unknowns on an ``ndim``-D grid. The
        bench says direct is the fastest wherever it fits (bench/README.md: 2.5-4x
        mg-gmres and mf-mg at L0-L3 in 2D, 2.2-2.6x mf-mg on the 3D callus up to 43k
        unknowns), so the rule is its memory."""
        beyond = "mf-mg" if ndim == 3 else "mg-gmres"
        if self.threshold is not None:
            return beyond if n >= self.threshold else "direct"
        fits = self.direct_mb(n, ndim) <= self.memory_fraction * _mem_total_mb()
        return "direct" if fits else beyond

    @classmethod
    def direct_mb(cls, n: int, ndim: int = 2) -> float:
        """Predicted peak memory (MB) of the direct solver for n unknowns on an
        ``ndim``-D grid."""
        if ndim == 3:
            entries = cls.DIRECT_ENTRIES_3D * float(n) ** (4.0 / 3.0)
        else:
            entries = cls.DIRECT_ENTRIES_PER_DOF_LOG * n * np.log2(max(n, 2))
        return cls.DIRECT_OVERHEAD * 8.0 * entries / 2 ** 20

    def _setup(self, system):
        ndim = len(system.hints.axes) if system.hints is not None else 2
        name = self.choose(system.n, ndim)
        if self.inner is None or self.inner.name != name:
            if self.inner is not None:
                self.inner.close()
            if name == "mg-gmres":
                from .multigrid.gmres import MultigridGMRES

                self.inner = MultigridGMRES(**self._mg_options)
            elif name == "mf-mg":
                from .matfree.mf_mg import MatrixFreeMG

                self.inner = MatrixFreeMG(**self._mg_options)
            else:
                from .direct.solver import DirectSolver

                self.inner = DirectSolver(processes=self.processes)
            log.info("solver auto: direct predicted %.0f MB for %d unknowns",
                     self.direct_mb(system.n, ndim), system.n)
            log.info("solver auto: %s for %d unknowns", name, system.n)
        self.inner.prepare(system)

    def _precondition(self, rhs, single):
        return self.inner._precondition(rhs, single)

    def _solve(self, rhs, x0):
        x, its = self.inner._solve(rhs, x0)
        self.last_initial_residual = getattr(self.inner, "last_initial_residual", float("nan"))
        return x, its


    def close(self) -> None:
        if self.inner is not None:
            self.inner.close()
