"""The ``auto`` solver: ``direct`` while its factor fits in memory, ``mg-gmres`` beyond."""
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

    def choose(self, n: int) -> str:
        """'direct' or 'mg-gmres' for a system of n unknowns."""
        if self.threshold is not None:
            return "mg-gmres" if n >= self.threshold else "direct"
        return "direct" if self.direct_mb(n) <= self.memory_fraction * _mem_total_mb() else "mg-gmres"

    @classmethod
    def direct_mb(cls, n: int) -> float:
        """Predicted peak memory (MB) of the direct solver for n unknowns."""
        entries = cls.DIRECT_ENTRIES_PER_DOF_LOG * n * np.log2(max(n, 2))
        return cls.DIRECT_OVERHEAD * 8.0 * entries / 2 ** 20

    def _setup(self, system):
        name = self.choose(system.n)
        if self.inner is None or self.inner.name != name:
            if self.inner is not None:
                self.inner.close()
            if name == "mg-gmres":
                from .multigrid.gmres import MultigridGMRES

                self.inner = MultigridGMRES(**self._mg_options)
            else:
                from .direct.solver import DirectSolver

                self.inner = DirectSolver(processes=self.processes)
            log.info("solver auto: direct predicted %.0f MB for %d unknowns",
                     self.direct_mb(system.n), system.n)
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
