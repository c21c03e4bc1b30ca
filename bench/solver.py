"""Benchmark: one day's poroelastic analysis of the callus, per solver and mesh level.

One day = the paper's load, a 500 N ramp over 0.5 s in 10 backward-Euler steps
on the cortical shaft end, on the callus model of :func:`bench.common.setup`
(heterogeneous day-0-like materials). For every refinement level and solver it
times assembly, solver setup (factorisation / preconditioner) and the 10 step
solves, and measures peak memory and the accuracy of the states.

Baseline, in the same run and on the very matrix tcallus assembles: scipy
``splu`` (SuperLU, default options: COLAMD, partial pivoting) factorised once
and reused for the 10 steps: the honest baseline of a direct solve.

Solvers (``--solvers``): ``direct`` (the default: multifrontal signed
Cholesky on the grid's nested-dissection tree, :mod:`tcallus.linsolve.direct.multifrontal`,
subtrees on worker processes), ``direct-superlu`` (SuperLU in the same
order, unpivoted), ``mg-gmres`` (GMRES + geometric multigrid, Taichi
kernels), ``auto``, ``taichi-ldlt``, ``jacobi-cg`` (the design's Jacobi-preconditioned
Krylov solve: matrix-free MINRES on the element operator, on the device), ``schur-cg``
(the ``jacobi-cg`` of earlier releases: CG on the Schur complement with inner Jacobi-PCG;
both skipped where they would exceed ``--max-seconds``), and the
optional peers, each a ``not installed`` row when its library does not
import: ``pypardiso`` (MKL PARDISO, ``pip install pypardiso``), ``mumps``
(MUMPS through python-mumps or pymumps; both build from source against a
system libdmumps) and ``pyamg-gmres`` (scipy GMRES with mg-gmres's
block-triangular preconditioner, the two blocks by pyamg smoothed
aggregation: the library-multigrid peer of ``mg-gmres``, ``pip install
pyamg``). A second scipy variant, ``splu`` in symmetric mode (minimum degree on
A + A^T, no pivoting, which suits the quasi-definite step matrix), is listed
too. The reference of the ``err ref`` column is the scipy state improved by
iterative refinement with the same factor (untimed).

``--warm-start`` adds the study of mg-gmres's initial guesses (zero, the
previous state, the extrapolated state, the extrapolation projected on the
day's earlier solutions) on the same matrices.

``OPENBLAS_NUM_THREADS=1`` is set at the top of this file (multi-threaded
OpenBLAS made scipy slower on the project's 2-vCPU machine). It asserts
nothing.

Usage::

    python bench/solver.py --levels 0 1 2 3 --max-seconds 600 --json out/bench_solver.json
    python bench/solver.py --levels 2 --solvers direct mg-gmres --threads 1
    python bench/solver.py --levels 0 1 2 --solvers mg-gmres pyamg-gmres --warm-start
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import atexit  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

import numpy as np  # noqa: E402
import scipy  # noqa: E402

from bench.memory import PeakMemory, peak_rss_of, rss_mb as _rss_mb, available_mb as _available_mb  # noqa: E402
from bench.common import PEAK_FORCE_N, RAMP_STEPS, RAMP_TIME_S, Case, setup, rel_diff, splu_day  # noqa: E402,F401
from tcallus.linsolve.base import LinearSolver as StepSolver, SolverError  # noqa: E402

DEFAULT_SOLVERS = ("direct", "direct-superlu", "mg-gmres", "pyamg-gmres", "pypardiso", "mumps",
                   "taichi-ldlt", "jacobi-cg", "schur-cg", "mf-mg")
#: optional peers: solver name -> what installs its library
PEERS = {"pypardiso": "pip install pypardiso", "pyamg-gmres": "pip install pyamg",
         "mumps": "pip install python-mumps (or pymumps), which builds against a system "
                  "libdmumps (e.g. apt-get install libmumps-seq-dev)"}
WARM = ("zero", "previous", "extrapolated", "projected")
#: assumed growth of a case's time per refinement level (4x unknowns) when
#: fewer than two earlier levels were measured
DEFAULT_GROWTH = 8.0


class BudgetExceeded(RuntimeError):
    pass



# -------------------------------------------------------------------- solvers
class PardisoPeer(StepSolver):
    """Intel MKL PARDISO through pypardiso (``pip install pypardiso``), the
    strongest direct solver on PyPI, as a step solver: real symmetric
    indefinite (mtype -2, upper triangle), factorised once per day; solves call
    PARDISO's phase 33 directly (pypardiso's ``solve`` re-hashes the matrix on
    every call, ~0.2 s at L2). MKL threads: MKL's default (all cores)."""

    name = "pypardiso"

    def __init__(self):
        import pypardiso  # noqa: F401  (ImportError -> "not installed")

        super().__init__()

    def _setup(self, system):
        import scipy.sparse as sp
        from pypardiso import PyPardisoSolver

        self._Au = sp.triu(system.matrix(), format="csr")
        self._ps = PyPardisoSolver(mtype=-2)
        self._ps.factorize(self._Au)

    def _solve(self, rhs, x0):
        self._ps.set_phase(33)
        return self._ps._call_pardiso(self._Au, np.ascontiguousarray(rhs)), 0


class MumpsPeer(StepSolver):
    """MUMPS (sequential, symmetric indefinite SYM = 2, AMD ordering: the
    settings of the issue's measurement) as a step solver, factorised once per
    day, through python-mumps (``mumps.Context``) or pymumps
    (``mumps.DMumpsContext``), whichever imports; the lower triangle is passed.
    Neither binding has a wheel: both build against a system libdmumps."""

    name = "mumps"

    def __init__(self):
        import mumps  # ImportError -> "not installed"

        super().__init__()
        self._mumps = mumps
        self._ctx = None

    def _setup(self, system):
        import scipy.sparse as sp

        L = sp.tril(system.matrix(), format="coo")
        m = self._mumps
        if hasattr(m, "Context"):  # python-mumps
            self._ctx = m.Context()
            self._ctx.set_matrix(L.tocsr(), symmetric=True)
            self._ctx.analyze(ordering="amd")
            self._ctx.factor()
        else:  # pymumps
            self._ctx = m.DMumpsContext(sym=2, par=1)
            self._ctx.set_silent()
            self._ctx.set_icntl(7, 0)  # AMD
            self._ctx.set_centralized_sparse(L)
            self._ctx.run(job=4)  # analysis + factorisation

    def _solve(self, rhs, x0):
        if hasattr(self._mumps, "Context"):
            return np.asarray(self._ctx.solve(np.ascontiguousarray(rhs))), 0
        x = np.array(rhs, dtype=np.float64)
        self._ctx.set_rhs(x)  # solved in place
        self._ctx.run(job=3)
        return x, 0


class PyamgGMRES(StepSolver):
    """The library-multigrid peer of ``mg-gmres``: scipy's restarted GMRES
    (restart 50), preconditioned by the same block upper triangular ``P``
    (tcallus.linsolve.multigrid's docstring: y_p = -S^-1 r_p, y_u = K^-1 (r_u + Q
    y_p), S^ = C + M_p / K_dr from ``schur_approximation``), K^-1 and S^-1 each
    one V-cycle of pyamg smoothed aggregation (set up once per day). Near
    nullspace of K: the axisymmetric displacement block's rigid-body mode
    (axial translation, u_z = 1, the tied platen unknown included) and the
    constant u_r (SA's per-component default, so the u_r unknowns get a
    coarse space too); S^: the constants. ``rtol``: scipy's |b - A x| / |b|;
    1e-8 gave err ref 1e-8 at L0 and 4e-9 at L1 (mg-gmres's default: 1e-7)."""

    name = "pyamg-gmres"

    def __init__(self, rtol: float = 1e-8, restart: int = 50, maxiter: int = 20):
        import pyamg  # noqa: F401  (ImportError -> "not installed")

        super().__init__()
        self.rtol, self.restart, self.maxiter = rtol, restart, maxiter

    def _setup(self, system):
        import pyamg
        import scipy.sparse.linalg as spla

        nu_ = system.n_u
        ur, uz = system.hints.node_dofs[:, 0], system.hints.node_dofs[:, 1]
        B = np.zeros((nu_, 2))
        B[ur[ur >= 0], 0] = 1.0
        B[uz[uz >= 0], 1] = 1.0
        K = system.K.tocsr()
        S = system.schur_approximation()
        self._mu = pyamg.smoothed_aggregation_solver(K, B=B, symmetry="symmetric",
                                                     max_coarse=400)
        self._mp = pyamg.smoothed_aggregation_solver(S, symmetry="symmetric", max_coarse=400)
        self._Q = system.Q.tocsr()
        self._A = system.matrix().tocsr()
        ku, kp = self._mu.aspreconditioner(cycle="V"), self._mp.aspreconditioner(cycle="V")
        Q = self._Q

        def prec(r):
            yp = -kp.matvec(r[nu_:])
            return np.concatenate([ku.matvec(r[:nu_] + Q @ yp), yp])

        self._M = spla.LinearOperator(self._A.shape, matvec=prec, dtype=np.float64)

    def _solve(self, rhs, x0):
        import scipy.sparse.linalg as spla

        its = [0]

        def count(_):
            its[0] += 1

        x, info = spla.gmres(self._A, rhs, x0=x0, rtol=self.rtol, restart=self.restart,
                             maxiter=self.maxiter, M=self._M, callback=count,
                             callback_type="pr_norm")
        if info != 0:
            raise SolverError(f"pyamg-gmres: no convergence to rtol {self.rtol:g} in "
                              f"{its[0]} iterations (info {info})")
        return x, its[0]


PEER_CLASSES = {"pypardiso": PardisoPeer, "mumps": MumpsPeer, "pyamg-gmres": PyamgGMRES}


def make(name: str):
    """A fresh solver by name: tcallus's (make_solver), ``direct-superlu`` (the
    direct solver's SuperLU method), ``pypardiso`` (peer), ``taichi-ldlt``."""
    from tcallus.linsolve.direct.solver import DirectSolver
    from tcallus.linsolve.registry import make_solver

    if name == "direct-superlu":
        return DirectSolver(method="superlu")
    if name in PEER_CLASSES:
        return PEER_CLASSES[name]()
    try:
        return make_solver(name)
    except ValueError:
        if name == "taichi-ldlt":
            from tcallus.linsolve.direct.taichi_ldlt import TaichiLDLTSolver

            return TaichiLDLTSolver()
        raise


def with_deadline(solver, deadline: float):
    """Make ``solver`` raise BudgetExceeded once time.perf_counter() > deadline:
    before each step solve and, for the Schur CG, before each inner K solve."""
    def check():
        if time.perf_counter() > deadline:
            raise BudgetExceeded()

    inner_solve = solver._solve

    def _solve(rhs, x0):
        check()
        return inner_solve(rhs, x0)

    solver._solve = _solve
    if hasattr(solver, "_k_solve"):
        inner_k = solver._k_solve

        def _k_solve(b, x0=None):
            check()
            return inner_k(b, x0)

        solver._k_solve = _k_solve
    return solver



# ---------------------------------------------------------------------- cases
def scipy_baseline(case: Case, trace: bool, refine_steps: int = 4, repeat: int = 1) -> dict:
    """splu (default and symmetric mode) on tcallus's assembled step matrix;
    the refined reference states; the system for the solver cases' sizes."""
    from tcallus.poro.assembly import PoroSystem
    from tcallus.poro.dofs import traction_load_vector
    from tcallus.poro.ramp import ramp_history

    system = PoroSystem(case.grid, case.bc)
    system.set_materials(case.materials)
    unit = traction_load_vector(case.grid, case.bc, system.dofs, 1.0)
    times, forces = ramp_history(PEAK_FORCE_N, RAMP_TIME_S, RAMP_STEPS)
    dt = float(times[0])  # equal steps: one matrix for the day
    out = {"n": system.n, "n_u": system.dofs.n_u, "nnz": None}
    variants = {
        "scipy-splu": {},
        "scipy-splu-sym": dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                               options=dict(SymmetricMode=True)),
    }
    for name, kw in variants.items():
        timings = []
        for k in range(repeat):  # the median of ``repeat`` days; memory of the first
            gc.collect()
            with PeakMemory(trace) as m:
                lu, A, states, t_fac, t_sol = splu_day(system, dt, unit, forces, **kw)
            if k == 0:
                mem = m
            timings.append((t_fac + t_sol, t_fac, t_sol))
            if k < repeat - 1:
                del lu, A
        timings.sort()
        total, su, so = timings[len(timings) // 2]
        out[name] = {"setup_s": su, "solve_s": so, "total_s": total,
                     "rss_mb": mem.rss_mb, "py_mb": mem.py_mb, "states": states,
                     "lu_nnz": int(lu.L.nnz + lu.U.nnz)}
        out["nnz"] = int(A.nnz)
        if name == "scipy-splu":
            # reference: the same ramp with iterative refinement at every step
            x = np.zeros(system.n)
            ref = []
            for F in forces:
                b = system.rhs(F * unit, x)
                x = lu.solve(b)
                for _ in range(refine_steps):
                    x = x + lu.solve(b - A @ x)
                ref.append(x)
            out["ref"] = ref
        del lu, A
    return out


def not_installed_row(name: str, exc: ImportError) -> dict:
    """The row of an optional peer whose library does not import."""
    return {"status": "not installed",
            "note": f"{exc} ({PEERS.get(name, 'an optional library')} to include this peer)"}


def run_solver(case: Case, name: str, budget: float, trace: bool) -> tuple[dict, list]:
    """One day with tcallus's PoroelasticModel and solver ``name``; an optional
    peer whose library is missing gives a ``not installed`` row."""
    from tcallus.poro.ramp import PoroelasticModel, ramp_history

    times, forces = ramp_history(PEAK_FORCE_N, RAMP_TIME_S, RAMP_STEPS)
    try:
        solver = make(name)
    except ImportError as exc:
        return not_installed_row(name, exc), []
    row = {"status": "ok"}
    states = []
    gc.collect()
    mem = None
    t0 = time.perf_counter()
    r0 = _rss_mb()
    try:
        solver = with_deadline(solver, t0 + budget)
        model = PoroelasticModel(case.grid, case.bc, case.materials, solver=solver)
        t1 = time.perf_counter()
        row["assembly_mb"] = _rss_mb() - r0
        row["dofs"] = model.system.n
        # memory of the solver's day: the step matrix, analysis, factor or
        # hierarchy and vectors, after the assembly every solver shares (the
        # scipy baseline is measured the same way: from the assembled system)
        with PeakMemory(trace) as mem:
            res = model.run(times, forces, record=lambda t, x: x.copy())
        states = res.records
        row["iterations"] = [int(i) for i in res.iterations]
    except BudgetExceeded:
        t1 = locals().get("t1", time.perf_counter())
        row["status"] = "skipped (budget)"
        row["note"] = (f"aborted after {time.perf_counter() - t0:.0f} s > --max-seconds "
                       f"{budget:g}, {solver.stats['solves']}/{RAMP_STEPS} steps done")
    except (SolverError, MemoryError, RuntimeError) as exc:
        t1 = locals().get("t1", time.perf_counter())
        row["status"] = "failed"
        row["note"] = f"{type(exc).__name__}: {exc}"
    t2 = time.perf_counter()
    st = solver.stats
    assembly = t1 - t0
    row.update(assembly_s=assembly, solver_setup_s=st["setup_s"],
               setup_s=assembly + st["setup_s"], solve_s=(t2 - t1) - st["setup_s"],
               total_s=t2 - t0, rss_mb=mem.rss_mb if mem else None,
               py_mb=mem.py_mb if mem else None)
    if "analysis_s" in st:
        row["analysis_s"] = st["analysis_s"]
    if "workers_start_s" in st:  # the direct solver's worker processes (once per run)
        row["workers_start_s"] = st["workers_start_s"]
    inner = getattr(solver, "inner", None) or solver
    pids = inner.worker_pids() if hasattr(inner, "worker_pids") else []
    if pids:
        row["workers_mb"] = sum(peak_rss_of(pid) for pid in pids)
    if getattr(solver, "factor_bytes", 0):
        row["factor_mb"] = solver.factor_bytes / 2 ** 20
    if name == "taichi-ldlt" and getattr(solver, "timings", None):
        row["ldlt"] = {k: (float(v) if isinstance(v, (float, np.floating)) else int(v))
                       for k, v in solver.timings.items()}
        row["refinements"] = int(solver.stats.get("refinements", 0))
    if hasattr(solver, "last_outer"):
        row["outer_last_step"] = int(solver.last_outer)
    return row, states


def warm_start_study(case: Case, ref) -> dict:
    """mg-gmres's iterations per step for the initial guesses of :data:`WARM` on
    the same matrices: ``zero``, ``previous`` (x_n), ``extrapolated`` (x_n +
    (x_n - x_{n-1}) dt_n / dt_{n-1}, what PoroelasticModel.run passes) and
    ``projected`` (the extrapolation corrected by the minimal-residual
    combination of the day's earlier solutions: mg-gmres's default).
    ``ref``: reference states for the ``diff`` (None: not computed)."""
    from tcallus.poro.assembly import PoroSystem
    from tcallus.poro.dofs import traction_load_vector
    from tcallus.linsolve.multigrid.gmres import MultigridGMRES
    from tcallus.poro.ramp import ramp_history

    system = PoroSystem(case.grid, case.bc)
    system.set_materials(case.materials)
    unit = traction_load_vector(case.grid, case.bc, system.dofs, 1.0)
    times, forces = ramp_history(PEAK_FORCE_N, RAMP_TIME_S, RAMP_STEPS)
    out = {}
    for mode in WARM:
        solver = MultigridGMRES(warm_start="project" if mode == "projected" else "given")
        x, x_prev, t_old, dt_prev = np.zeros(system.n), None, 0.0, None
        its, r0, states = [], [], []
        t0 = time.perf_counter()
        for t, F in zip(times, forces):
            dt = t - t_old
            solver.prepare(system, dt)
            rhs = system.rhs(F * unit, x)
            if mode == "zero":
                guess = np.zeros(system.n)
            elif mode == "previous" or x_prev is None:
                guess = x
            else:
                guess = x + (x - x_prev) * (dt / dt_prev)
            x_new = solver.solve(rhs, guess)
            its.append(int(solver.last_iterations))
            r0.append(float(solver.last_initial_residual))
            states.append(x_new)
            x_prev, x, dt_prev, t_old = x, x_new, dt, t
        out[mode] = dict(its=its, total=int(sum(its)), initial_residual=r0,
                         solve_s=solver.stats["solve_s"], setup_s=solver.stats["setup_s"],
                         seconds=time.perf_counter() - t0,
                         diff=rel_diff(states, ref, system.dofs.n_u) if ref else None)
    return out


#: solvers whose Taichi kernels compile (or load from the offline cache) on their first day
TAICHI_SOLVERS = ("direct", "mg-gmres", "auto", "taichi-ldlt", "mf-mg")


def warmup(solvers) -> float:
    """One day of each Taichi solver in ``solvers`` on a coarse model, so that
    kernel compilation or cache loading stays out of the timed cases."""
    t0 = time.perf_counter()
    coarse = setup(0, h=2.0)
    for name in solvers:
        if name in TAICHI_SOLVERS:
            run_solver(coarse, name, float("inf"), False)
    return time.perf_counter() - t0


# ------------------------------------------------------------- compile times
def compile_times(case: Case, solvers) -> dict:
    """First call vs second call of each Taichi kernel family on the level-0
    model. With the offline cache on, a "first call" loads the kernel from the
    cache if it is there (use --cold-cache for true compile times)."""
    from tcallus.poro.assembly import PoroSystem
    from tcallus.linsolve.cg.schur_cg import TaichiJacobiPCG
    from tcallus.runtime import current_arch

    out = {}
    system = PoroSystem(case.grid, case.bc)
    t = []
    for _ in range(2):
        t0 = time.perf_counter()
        system.set_materials(case.materials)
        t.append(time.perf_counter() - t0)
    out["element_matrices (set_materials)"] = t
    x = np.zeros(system.n)
    t = []
    for _ in range(2):
        t0 = time.perf_counter()
        system.centroid_fields(x)
        t.append(time.perf_counter() - t0)
    out["element_centroid_fields"] = t
    if "schur-cg" in solvers:
        fused = current_arch() in (None, "cpu")
        pcg = TaichiJacobiPCG(system.K, fused)
        b = np.ones(system.dofs.n_u)
        t = []
        for _ in range(2):
            t0 = time.perf_counter()
            try:
                pcg.solve(b, None, 1e-30, 1)  # one iteration: the call is ~all compile/launch
            except Exception:  # noqa: BLE001 - "did not converge" is expected
                pass
            t.append(time.perf_counter() - t0)
        out["pcg_fused" if fused else "pcg (residual_init, spmv_dot, update_*)"] = t
    if "taichi-ldlt" in solvers and current_arch() in (None, "cpu"):
        import taichi as ti

        from tcallus.linsolve.direct.taichi_ldlt import _fill_triplets

        rows = ti.ndarray(ti.i32, 4)
        cols = ti.ndarray(ti.i32, 4)
        vals = ti.ndarray(ti.f64, 4)
        rows.from_numpy(np.arange(4, dtype=np.int32))
        cols.from_numpy(np.arange(4, dtype=np.int32))
        vals.from_numpy(np.ones(4))
        t = []
        for _ in range(2):
            builder = ti.linalg.SparseMatrixBuilder(4, 4, max_num_triplets=4, dtype=ti.f64)
            t0 = time.perf_counter()
            _fill_triplets(builder, rows, cols, vals)
            t.append(time.perf_counter() - t0)
            del builder
        out["taichi-ldlt _fill_triplets"] = t
    return {k: {"first_s": v[0], "second_s": v[1], "compile_s": v[0] - v[1]} for k, v in out.items()}


# --------------------------------------------------------------------- report
COLS = [
    ("level", "L", "{:d}"), ("elements", "elements", "{:d}"), ("dofs", "dofs", "{:d}"),
    ("solver", "solver", "{}"), ("setup_s", "setup s", "{:.3f}"),
    ("assembly_s", "(assembly)", "{:.3f}"), ("analysis_s", "(analysis)", "{:.3f}"),
    ("workers_start_s", "(workers start)", "{:.3f}"),
    ("solve_s", "solve s", "{:.3f}"),
    ("total_s", "total s", "{:.3f}"), ("scipy_s", "scipy s", "{:.3f}"),
    ("ratio", "scipy/tc", "{:.2f}"), ("its_per_step", "its/step", "{:.1f}"),
    ("rss_mb", "peak RSS MB", "{:.0f}"), ("mem_ratio", "RSS/splu", "{:.2f}"),
    ("workers_mb", "workers' peak RSS MB", "{:.0f}"),
    ("factor_mb", "factor MB", "{:.0f}"), ("py_mb", "py MB", "{:.0f}"),
    ("diff_scipy", "diff scipy", "{:.1e}"), ("err_ref", "err ref", "{:.1e}"),
    ("status", "status", "{}"),
]


def _fmt(v, f):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    try:
        return f.format(v)
    except (ValueError, TypeError):
        return str(v)


def print_table(rows):
    head = [c[1] for c in COLS]
    body = [[_fmt(r.get(k), f) for k, _, f in COLS] for r in rows]
    w = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    print("  ".join(h.rjust(w[i]) for i, h in enumerate(head)))
    for b in body:
        print("  ".join(x.rjust(w[i]) for i, x in enumerate(b)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--solvers", nargs="+", default=list(DEFAULT_SOLVERS))
    ap.add_argument("--max-seconds", type=float, default=300.0,
                    help="budget per (level, solver) case: a case predicted to exceed it from the "
                         "earlier levels is not started, a running one is aborted between solves "
                         "(default 300)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="days per case (scipy baselines too); the median day is reported")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None, help="write the rows (and metadata) to this file")
    ap.add_argument("--tracemalloc", choices=("auto", "on", "off"), default="off",
                    help="tracemalloc (py MB column) per case; 'off' (default): it slows "
                         "Python-level loops (schur-cg's Schur loop by ~70 %%, the multifrontal "
                         "front loop several times) and the peak RSS column is exact without it; "
                         "'auto': on except for schur-cg")
    ap.add_argument("--cold-cache", action="store_true",
                    help="use an empty Taichi offline cache, so first calls compile")
    ap.add_argument("--no-scipy", action="store_true", help="skip the scipy baselines")
    ap.add_argument("--warm-start", action="store_true",
                    help="also the study of mg-gmres's initial guesses (zero, previous, "
                         "extrapolated, projected) per level")
    args = ap.parse_args(argv)

    if args.cold_cache:
        cold = tempfile.mkdtemp(prefix="tcallus-ti-cache-")
        os.environ["TCALLUS_TI_CACHE"] = cold
        atexit.register(shutil.rmtree, cold, ignore_errors=True)
    import taichi as ti

    import tcallus.runtime as rt

    rt.init(args.arch, threads=args.threads)
    trace = args.tracemalloc != "off"

    def trace_for(name):
        return args.tracemalloc == "on" or (args.tracemalloc == "auto" and name != "schur-cg")
    meta = {
        "command": " ".join([sys.executable] + sys.argv),
        "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
        "taichi": ".".join(map(str, ti.__version__)), "arch": args.arch, "threads": args.threads,
        "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        "ti_cache": rt.default_cache_dir(), "cold_cache": args.cold_cache,
        "load": f"{PEAK_FORCE_N:g} N ramp over {RAMP_TIME_S:g} s, {RAMP_STEPS} backward-Euler steps",
        "max_seconds": args.max_seconds, "loadavg_start": os.getloadavg(),
    }
    print(f"# bench/solver.py  taichi {meta['taichi']} arch={args.arch} threads={args.threads}  "
          f"OPENBLAS_NUM_THREADS={meta['OPENBLAS_NUM_THREADS']}  {meta['load']}")

    comp = compile_times(setup(0), args.solvers)
    print(f"\n## Taichi kernels: first vs second call (s), offline cache "
          f"{'EMPTY (cold)' if args.cold_cache else 'as configured: ' + meta['ti_cache']}")
    for k, v in comp.items():
        print(f"  {k:45s} first {v['first_s']:.3f}  second {v['second_s']:.4f}  "
              f"compile/load {v['compile_s']:.3f}")

    t_warm = warmup(args.solvers)
    print(f"\n# solver kernels warmed up (compile or offline-cache load, coarse model) in "
          f"{t_warm:.1f} s", flush=True)
    rows = []
    warm: dict[int, dict] = {}  # level -> the warm-start study
    history: dict[str, list] = {}  # solver -> [(level, total_s, rss_mb)]
    for level in args.levels:
        case = setup(level)
        print(f"\n## level {level}: {case.n_elements} elements", flush=True)
        base = None
        if not args.no_scipy:
            base = scipy_baseline(case, trace, repeat=args.repeat)
            for name in ("scipy-splu", "scipy-splu-sym"):
                b = base[name]
                rows.append(dict(level=level, elements=case.n_elements, dofs=base["n"], solver=name,
                                 setup_s=b["setup_s"], assembly_s=None, solve_s=b["solve_s"],
                                 total_s=b["total_s"], scipy_s=base["scipy-splu"]["total_s"],
                                 ratio=base["scipy-splu"]["total_s"] / b["total_s"],
                                 its_per_step=0.0, rss_mb=b["rss_mb"], py_mb=b["py_mb"],
                                 diff_scipy=rel_diff(b["states"], base["scipy-splu"]["states"],
                                                     base["n_u"]),
                                 err_ref=rel_diff(b["states"], base["ref"], base["n_u"]),
                                 status="baseline", lu_nnz=b["lu_nnz"], nnz=base["nnz"]))
                print(f"  {name}: factor {b['setup_s']:.3f} s, 10 solves {b['solve_s']:.3f} s, "
                      f"peak RSS +{b['rss_mb']:.0f} MB", flush=True)
        for name in args.solvers:
            row = dict(level=level, elements=case.n_elements,
                       dofs=base["n"] if base else None, solver=name)
            hist = history.setdefault(name, [])
            pred = None
            if hist:
                growth = DEFAULT_GROWTH
                if len(hist) >= 2 and hist[-2][1] > 0:
                    growth = max(2.0, (hist[-1][1] / hist[-2][1]) ** (1.0 / (hist[-1][0] - hist[-2][0])))
                pred = hist[-1][1] * growth ** (level - hist[-1][0])
                pred_mem = hist[-1][2] * 6.0 ** (level - hist[-1][0])
            if hist and hist[-1][3] != "ok":
                row.update(status=hist[-1][3], note=f"not run: {hist[-1][3]} at level {hist[-1][0]}")
            elif pred is not None and pred > args.max_seconds:
                row.update(status="skipped (budget)",
                           note=f"predicted {pred:.0f} s > --max-seconds {args.max_seconds:g}")
            elif pred is not None and pred_mem > 0.8 * _available_mb():
                row.update(status="skipped (memory)",
                           note=f"predicted {pred_mem:.0f} MB > 80 % of available memory")
            else:
                r, states = run_solver(case, name, args.max_seconds, trace_for(name))
                if r["status"] == "ok" and args.repeat > 1:  # keep the median day
                    runs = [(r, states)]
                    for _ in range(args.repeat - 1):
                        runs.append(run_solver(case, name, args.max_seconds, trace_for(name)))
                    first_rss = r["rss_mb"]  # later days reuse memory the allocator kept
                    runs.sort(key=lambda rs: rs[0]["total_s"])
                    r, states = runs[len(runs) // 2]
                    r["rss_mb"] = first_rss
                    r["repeats_total_s"] = [x[0]["total_s"] for x in runs]
                    del runs
                row.update(r)
                if r["status"] == "ok":
                    its = r.get("iterations", [])
                    row["its_per_step"] = float(np.mean(its)) if its else 0.0
                    if base is not None:
                        row["scipy_s"] = base["scipy-splu"]["total_s"]
                        row["ratio"] = row["scipy_s"] / (r["total_s"] - r["assembly_s"])
                        row["diff_scipy"] = rel_diff(states, base["scipy-splu"]["states"], base["n_u"])
                        if base["scipy-splu"]["rss_mb"] > 0:
                            row["mem_ratio"] = r["rss_mb"] / base["scipy-splu"]["rss_mb"]
                        row["err_ref"] = rel_diff(states, base["ref"], base["n_u"])
                hist.append((level, r.get("total_s", 0.0), r.get("rss_mb") or 0.0, r["status"]))
                del states
            if "total_s" not in row and row["status"].startswith("skipped"):
                hist.append((level, pred or 0.0, 0.0, row["status"]))
            rows.append(row)
            print(f"  {name}: {row['status']}"
                  + (f", total {row['total_s']:.2f} s" if "total_s" in row else "")
                  + (f" ({row['note']})" if row.get("note") else ""), flush=True)
        if args.warm_start:
            warm[level] = warm_start_study(case, base["ref"] if base else None)
            for mode, w in warm[level].items():
                print(f"  warm start {mode:12s} its {w['its']} total {w['total']}  "
                      f"solve {w['solve_s']:.2f} s", flush=True)
        del base, case
        gc.collect()

    print("\n## Results: setup = assembly + solver setup (factorisation / preconditioner); "
          "solve = the 10 step solves; scipy s = scipy splu (default options) factorised once + "
          "10 solves on tcallus's own matrix; scipy/tc = scipy s / (tcallus solver setup + "
          "solve), assembly excluded (>1: tcallus faster). 'direct' = the default: multifrontal "
          "signed Cholesky on the nested-dissection tree; 'direct-superlu' = SuperLU in the same "
          "order, unpivoted; 'pypardiso' = MKL PARDISO (peer, when installed). (workers start) = "
          "start of the direct solver's worker processes, once per run, inside setup; workers' "
          "peak RSS = their VmHWM, interpreter included, not in peak RSS. peak RSS = peak resident "
          "memory growth of the solver's day (step matrix, analysis, factor / hierarchy, "
          "vectors), measured from the assembled system for every row incl. scipy, py = tracemalloc peak ('-': off). diff scipy / err ref = "
          "max over the 10 states and the u, p blocks of |x - y|_inf / |y|_inf against scipy "
          "splu / the refined reference. OPENBLAS_NUM_THREADS=1.")
    print_table(rows)
    ld = [r for r in rows if r.get("ldlt")]
    if ld:
        print("\n## taichi-ldlt factorisation vs scipy splu (s)")
        print("  (ldlt: matrix = scipy blocks -> lower-triangle COO ndarrays + CSR copy, fill = "
              "Taichi kernel into SparseMatrixBuilder, build = Eigen triplets -> CSC, factor = "
              "SimplicialLDLT analyse + factorise, probe = accuracy check; splu columns include "
              "system.matrix().tocsc())")
        print("   L      dofs  ldlt matrix  fill+build  factor   probe  probe bwd err"
              "  splu factor  splu-sym factor  direct setup")
        for r in ld:
            t = r["ldlt"]

            def pick(name, key):
                x = next((x for x in rows if x["level"] == r["level"] and x["solver"] == name), {})
                return _fmt(x.get(key), "{:.3f}")

            print(f"  {r['level']:2d}  {t['n']:8d}  {t['matrix_s']:11.3f}  "
                  f"{t['fill_s'] + t['build_s']:10.3f}  {t['factor_s']:6.3f}  "
                  f"{t.get('probe_s', float('nan')):6.3f}  "
                  f"{t.get('probe_backward_error', float('nan')):13.1e}  "
                  f"{pick('scipy-splu', 'setup_s'):>11s}  {pick('scipy-splu-sym', 'setup_s'):>15s}  "
                  f"{pick('direct', 'solver_setup_s'):>12s}")
    notes = [r for r in rows if r.get("note")]
    if notes:
        print("\n## Notes")
        for r in notes:
            print(f"  L{r['level']} {r['solver']}: {r['note']}")
    if warm:
        print("\n## Warm start: mg-gmres iterations per day by initial guess (saving vs zero; "
              "diff = max |x - x_ref|_inf / |x_ref|_inf against the refined scipy reference)")
        for lev, ws in warm.items():
            z = ws["zero"]["total"]
            print(f"  L{lev}: " + ", ".join(
                f"{m} {w['total']} ({100 * (1 - w['total'] / z):.0f} %"
                + (f", diff {w['diff']:.1e})" if w["diff"] is not None else ")")
                for m, w in ws.items()))
    meta["loadavg_end"] = os.getloadavg()
    print(f"\nload average (1, 5, 15 min) at start {meta['loadavg_start']}, at end "
          f"{meta['loadavg_end']} (2 vCPUs: above ~1 other processes were competing)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "compile": comp, "rows": rows, "warm_start": warm}, f,
                      indent=1, default=float)
        print(f"\nwrote {args.json}")
    return rows


if __name__ == "__main__":
    main()
