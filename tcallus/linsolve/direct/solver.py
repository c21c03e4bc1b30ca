"""The ``direct`` solver: sparse direct factorisation of the full step matrix.

The step matrix [[K, -Q], [-Q^T, -C]] is symmetric quasi-definite, so it is
factorised without pivoting in the grid's nested-dissection order
(:mod:`.multifrontal`, signed Cholesky on dense fronts; SuperLU as option and
fallback), once per step system (once per day with a constant tangent), and
the factor is reused for every ramp step.
"""
from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse.linalg as spla

from ...runtime import on_cpu
from ..base import LinearSolver, SolverError

log = logging.getLogger(__name__)


class DirectSolver(LinearSolver):
    """Sparse direct solve of the step matrix, factorised once per step system
    (:attr:`~tcallus.linsolve.base.StepSystem.key`) and reused for every ramp
    step of the day.

    ``method="multifrontal"`` (default): signed-Cholesky ``A = L J L^T`` with
    dense fronts on the grid's nested-dissection tree
    (:mod:`tcallus.linsolve.direct.multifrontal`): no pivoting (the matrix is symmetric
    quasi-definite), one triangle stored, dense work in BLAS-3. Independent
    subtrees go to ``processes`` processes (:mod:`tcallus.linsolve.direct.mf_team`: this one
    and worker processes sharing the factor in shared memory; threads gained
    nothing, the per-front Python work holds the GIL): ``processes``
    (``solver.processes``; :meth:`tree_processes`), unless ``--processes N``
    overrides it; 0 or None: all cores from :attr:`TEAM_MIN_UNKNOWNS` unknowns
    up, else one. Measured
    on the 2-core machine at L2: factorisation 1.6x, 10 solves 1.4x on 2
    processes; the factor is bitwise that of one process. If the workers
    cannot start or die, the solver goes on in one process (logged).
    ``method="superlu"``: SuperLU (scipy) in the same nested-dissection order
    without pivoting; stores L and U.

    Every solve checks its residual and refines iteratively; above
    ``check_rtol`` after refinement, or when a front is not definite, the
    solver falls back to ``ordering="colamd"``: SuperLU with COLAMD and
    partial pivoting (logged).
    """

    name = "direct"
    ORDERINGS = ("nested-dissection", "colamd")
    METHODS = ("multifrontal", "superlu")

    def __init__(self, ordering: str = "nested-dissection", check_rtol: float = 1e-8,
                 method: str = "multifrontal", processes: int | None = None):
        super().__init__()
        if ordering not in self.ORDERINGS:
            raise ValueError(f"ordering={ordering!r}; allowed: {', '.join(self.ORDERINGS)}")
        if method not in self.METHODS:
            raise ValueError(f"method={method!r}; allowed: {', '.join(self.METHODS)}")
        if processes is not None and int(processes) < 0:
            raise ValueError(f"processes={processes} must be >= 0 (0 = automatic)")
        self.ordering = ordering
        self.method = method
        self.processes = int(processes) if processes else None
        self.check_rtol = check_rtol
        self._perm_key = None
        self._symbolic = None
        self._symbolic_key = None
        self._mf = None
        self._lu = None
        self._perm = None
        self._team = None
        self._team_failed = False
        self._team_closer = None
        #: the compiled substitution with the single-precision factor, and whose it is
        self._subst = None
        self._loaded_of: dict = {}

    #: below this many unknowns the tree is factorised in one process by default
    #: (L0, 7k unknowns: the processes' start ~0.7 s and per-solve hand-offs ~1 ms
    #: outweigh the gain; L1, 29k: 1.3x per day on 2 processes)
    TEAM_MIN_UNKNOWNS = 20_000
    #: the solves go through the team from this many unknowns (L1: ~1.0x, L2: 1.3-1.4x)
    TEAM_SOLVE_MIN_UNKNOWNS = 50_000
    #: ... or from this many factor entries: a solve streams the factor, and a 3D factor
    #: is dense for its unknowns (the 3D callus at 1 mm: 42,686 unknowns, 34 M entries,
    #: a solve 31-36 ms on the team against 41-48 ms compiled in this process, whose
    #: float64 row-layout copy of the factor, 272 MB, is then not made either; 2D L1:
    #: 4.2 M entries, 12 ms on the team against 9-10 ms compiled)
    TEAM_SOLVE_MIN_FACTOR_ENTRIES = 10_000_000
    #: the solves of a factor held in this process below TEAM_SOLVE_MIN_UNKNOWNS by the
    #: compiled substitution in float64 (:mod:`.substitution`; CPU backend; it keeps a
    #: float64 row-layout copy of the factor) instead of the Python + BLAS front loop:
    #: the same arithmetic in another order (results agree to round-off, the residual
    #: check is unchanged); False: the Python solve (bench/substitution.py)
    compiled_solves = True

    def tree_processes(self, n: int) -> int:
        """Processes that factorise the tree: the command line's ``--processes``
        (:func:`tcallus.runtime.solver_processes`), else ``processes`` if given
        (``solver.processes``), else all cores of the process for systems of at
        least :attr:`TEAM_MIN_UNKNOWNS` unknowns, else one."""
        from ...runtime import available_cores, solver_processes

        req = solver_processes(self.processes or 0)
        if req is not None:
            return req
        return available_cores() if n >= self.TEAM_MIN_UNKNOWNS else 1

    def close(self) -> None:
        """Stop the worker processes, if any (also done at exit)."""
        if self._team_closer is not None:
            self._team_closer()
        self._team = self._team_closer = None

    @property
    def active_method(self) -> str | None:
        """What factorised the current matrix: ``multifrontal``, ``superlu`` (nested
        dissection, unpivoted) or ``colamd`` (SuperLU, partial pivoting)."""
        if self._mf is not None:
            return "multifrontal"
        if self._lu is not None:
            return "superlu" if self._perm is not None else "colamd"
        return None

    @property
    def factor_bytes(self) -> int:
        """Memory held by the current factor (bytes; SuperLU: values + indices of L and U)."""
        if self._mf is not None:
            return self._mf.nbytes
        if self._lu is not None:
            return int(12 * (self._lu.nnz))
        return 0

    def _setup(self, system):
        self._A = system.matrix()
        self._mf = self._lu = None
        if self.ordering == "nested-dissection":
            try:
                if self.method == "multifrontal":
                    self._factor_multifrontal(system)
                else:
                    self._factor_superlu_nd(system)
                return
            except (RuntimeError, ValueError) as exc:
                log.warning("direct: %s factorisation failed (%s); falling back to SuperLU with "
                            "COLAMD and partial pivoting", self.method, exc)
        self._factor_colamd()

    def _factor_multifrontal(self, system):
        from .multifrontal import MultifrontalFactor, Symbolic

        if (self._symbolic is None or self._symbolic_key != system.structure
                or not self._symbolic.matches(self._A)):
            t0 = time.perf_counter()
            self._symbolic = Symbolic(_hints(system), system.n_u, self._A)
            self._symbolic_key = system.structure
            self.stats["analysis_s"] = self.stats.get("analysis_s", 0.0) + time.perf_counter() - t0
        self._perm = None
        procs = self.tree_processes(self._A.shape[0])
        team = self._team_for(self._symbolic, procs)
        if team is not None:
            from .mf_team import TeamError

            try:
                self._mf = MultifrontalFactor(self._symbolic, self._A, team=team)
                if not self._team_solves():
                    self._mf.team = None  # solves in this process, on the shared factor
                return
            except TeamError as exc:
                log.warning("direct: the worker processes failed (%s); factorising in one "
                            "process from now on", exc)
                self.close()
                self._team_failed = True
        self._mf = MultifrontalFactor(self._symbolic, self._A, threads=1 if team else procs)

    def _team_solves(self) -> bool:
        """Whether the solves of a team's factor go through the team
        (:attr:`TEAM_SOLVE_MIN_UNKNOWNS`, :attr:`TEAM_SOLVE_MIN_FACTOR_ENTRIES`)."""
        return (self._A.shape[0] >= self.TEAM_SOLVE_MIN_UNKNOWNS
                or self._symbolic.factor_entries >= self.TEAM_SOLVE_MIN_FACTOR_ENTRIES)

    def _team_for(self, symbolic, procs: int):
        """The worker-process team of this tree (started once), or None."""
        if procs < 2 or self._team_failed:
            return None
        if self._team is not None and self._team.symbolic is symbolic \
                and self._team.n_procs == procs:
            return self._team
        self.close()
        import weakref

        from .mf_team import SubtreeTeam

        t0 = time.perf_counter()
        try:
            team = SubtreeTeam(symbolic, procs)
        except Exception as exc:  # no /dev/shm room, no subprocesses, no local socket
            log.warning("direct: could not start %d worker processes (%s); factorising in "
                        "one process", procs, exc)
            self._team_failed = True
            return None
        self._team = team
        self._team_closer = weakref.finalize(self, team.close)
        # once per run, like the symbolic analysis
        self.stats["workers_start_s"] = self.stats.get("workers_start_s", 0.0) \
            + time.perf_counter() - t0
        return team

    def worker_pids(self) -> list[int]:
        """Process ids of the worker processes (empty: one process)."""
        return [p.pid for p in self._team.procs] if self._team is not None else []

    def _factor_superlu_nd(self, system):
        from .ordering import dof_nested_dissection

        if self._perm_key != system.structure or self._perm is None:
            self._perm = dof_nested_dissection(_hints(system), system.n)
            self._perm_key = system.structure
        Ap = self._A[self._perm][:, self._perm].tocsc()
        self._lu = spla.splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                             options=dict(SymmetricMode=True))

    def _factor_colamd(self):
        self._mf = None
        self._perm = None
        self._perm_key = None
        try:
            self._lu = spla.splu(self._A.tocsc(), permc_spec="COLAMD")
        except RuntimeError as exc:  # singular
            raise SolverError(f"direct: factorisation failed ({exc}); "
                              "check boundary conditions and materials") from exc

    def _apply(self, rhs):
        if self._mf is not None:
            if self._mf.team is not None:
                from .mf_team import TeamError

                try:
                    return self._mf.solve(rhs)
                except TeamError as exc:  # a worker died: same factor, one process
                    log.warning("direct: the worker processes failed (%s); solving in one "
                                "process from now on", exc)
                    self._mf.team = None
                    self._team_failed = True
                    self.close()
            # below the team-solve size: the float64 row layout (one more copy of the
            # factor) stays small next to the factor itself
            if (self.compiled_solves and self._A.shape[0] < self.TEAM_SOLVE_MIN_UNKNOWNS
                    and on_cpu()):
                return self._compiled_solve(rhs, "double")
            return self._mf.solve(rhs)
        if self._perm is None:
            return self._lu.solve(rhs)
        x = np.empty_like(rhs)
        x[self._perm] = self._lu.solve(rhs[self._perm])
        return x

    def _precondition(self, rhs, single):
        """The factor's solve without the residual check and refinement (the Krylov
        method checks its own residual). ``single`` with the multifrontal factor on
        the CPU: the factor rounded to float32 (copied once per factorisation) and
        the compiled substitution (:mod:`.substitution`): measured at L2 about half
        the time of the Python solve in double, relative error ~1e-7."""
        if self._mf is not None and single:
            # on a GPU backend the serial substitution loops and the host-to-device
            # copy of the factor per call would cost more than they save
            if on_cpu():
                return self._compiled_solve(rhs, "single")
        return self._apply(rhs)

    def _compiled_solve(self, rhs, precision: str):
        """The compiled substitution (:mod:`.substitution`) with the current factor in
        ``precision``; the factor's layouts are made once per factorisation."""
        from .substitution import Substitution

        sym = self._symbolic
        if self._subst is None or self._subst.symbolic is not sym:
            # one task: on the 2-vCPU machine 2 and 8 tasks ran no faster (19.4 ms at L2
            # with 1, 2 and 8; the substitution is bound by memory traffic)
            self._subst = Substitution(sym, n_tasks=1)
            self._loaded_of = {}
        if self._loaded_of.get(precision) is not self._mf:  # a new factorisation
            self._subst.load(self._mf.buf, precision)
            self._loaded_of[precision] = self._mf
        return self._subst.solve(rhs, precision)

    def _solve(self, rhs, x0):
        bn = np.linalg.norm(rhs)
        if bn == 0.0:
            return np.zeros_like(rhs), 0
        x = self._apply(rhs)
        res = np.linalg.norm(self._A @ x - rhs) / bn
        for _ in range(2):  # iterative refinement, rarely needed
            if res <= self.check_rtol:
                break
            x = x + self._apply(rhs - self._A @ x)
            res = np.linalg.norm(self._A @ x - rhs) / bn
        if not res <= self.check_rtol and self.ordering != "colamd":
            log.warning("direct: residual %.2e after the unpivoted factorisation; "
                        "re-factorising with COLAMD and partial pivoting", res)
            self.ordering = "colamd"
            self._factor_colamd()
            x = self._lu.solve(rhs)
            res = np.linalg.norm(self._A @ x - rhs) / bn
        if not res <= max(self.check_rtol, 1e-6):
            raise SolverError(f"direct: relative residual {res:.2e} > 1e-6 (ill-conditioned "
                              "system: check for extreme material contrasts)")
        return x, 0


def _hints(system):
    if system.hints is None:
        raise ValueError("the nested-dissection ordering needs the step system's grid hints")
    return system.hints
