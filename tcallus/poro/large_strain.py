"""Total-Lagrangian large-strain biphasic formulation (a :class:`Formulation`).

Unknowns [u | p] (solid displacement mm, pore pressure MPa) on the reference
configuration (R, Z), axisymmetric and torsionless, dV0 = 2 pi R dR dZ. Over
a backward-Euler step of ``dt`` (s) from the accepted state x_n to the total
axial force F (N) the residual is::

    R_u(x) = F f_1 - int B^T (F S(E) - J p F^-T) dV0                      (N)
    R_p(x) = int N (J - J_n) dV0 + dt int Grad N . K0 Grad p dV0
             + L (p - p_n)                                               (mm^3)

with F = I + Grad u (hoop stretch 1 + u_r/R), E = (F^T F - I)/2, S the
second Piola-Kirchhoff stress of the drained solid
(:mod:`tcallus.poro.hyperelastic`: St Venant-Kirchhoff or FEBio's
neo-Hookean), incompressible constituents (Biot alpha = 1, no storage),
K0 = J F^-1 k F^-T Table 1's constant spatial permeability k pulled back,
L the stabilisation of the small-strain model (Aguilar et al. 2008,
beta = f h^2 / H_A on the reference grid, on the pressure increment, so it
vanishes at steady state) and f_1 the load vector of a 1 N dead load
(:func:`~tcallus.poro.dofs.traction_load_vector`: a uniform nominal traction
on the reference area). At u = 0 the tangent is entry for entry the
small-strain matrix [[K, -Q], [-Q^T, -C]] (same quadrature, same
stabilisation, same scaling), so a small load gives the small-strain answer.

Tangent (the sign convention of the small-strain system, whose mass
residual is R_p = g + Q^T u + C p): Newton solves A dx = R with
A = -dR/dx = [[K_T, -Q_T], [-Q_T^T - G, -(H_T + L)]], with K_T the
material + geometric + pressure stiffness, Q_T = int B^T J F^-T N dV0 (the
same matrix in both coupling blocks) and G = dt d/du (int Grad N . K0 Grad p)
the only non-symmetric term. The symmetric part (G dropped) is handed to the
linear solver (a symmetric LDL^T, its symbolic analysis reused: the pattern
is the small-strain one), and the exact Newton system is solved by GMRES
right-preconditioned with that factorisation (:func:`preconditioned_gmres`),
so Newton keeps its quadratic rate. The factorisation's solves inside GMRES run in
single precision by default (``preconditioner_precision``: the factor rounded to
float32 and applied by compiled kernels, :mod:`tcallus.linsolve.direct.substitution`;
GMRES itself stays in double, on the exact tangent). ``newton="full"`` refactorises the
symmetric part every iteration; ``"modified"`` factorises at the day's first
iteration and keeps that factorisation as the preconditioner of the later
iterations and ramp steps (GMRES still solves the current exact tangent),
refactorising once a GMRES solve needs more than ``refactor_iterations`` (7)
(``per_step=True``: a fresh factorisation at each ramp step's start, the
default before the day-to-day predictor made the steps' Newton start close
enough for the day-long factor to pay). Each step starts from the ramp
driver's extrapolation corrected by the same step's extrapolation error of the
day before (:meth:`LargeStrain.initial_iterate`).

A non-positive J at any Gauss point raises :class:`NonPositiveJacobian`
(a :class:`~tcallus.linsolve.base.SolverError` naming the element, its r and
z), which the ramp driver answers by cutting the step.
"""
from __future__ import annotations

import itertools
import logging
import time

import numpy as np
import scipy.sparse as sp

from ..linsolve.base import SolverError, StepSystem
from . import gather_kernels as gk
from . import large_strain_kernels as lsk
from . import large_strain_reference as lsr
from .assembly import GatherPlan, PoroSystem
from .formulation import Formulation, Residual
from .hyperelastic import SOLIDS, cauchy

log = logging.getLogger(__name__)

NEWTON_METHODS = ("full", "modified")
#: "gather": the element kernel with register accumulation, then the CSR data and the
#: residual vectors summed by the deterministic gather kernels
#: (:mod:`~tcallus.poro.gather_kernels`, bitwise the bincount of the same element
#: arrays); "reference": the kernel before it (:mod:`~tcallus.poro.large_strain_reference`)
#: with the bincount scatter (:class:`~tcallus.poro.assembly._Scatter`), for tests and
#: ``bench/large_strain_assembly.py``
ASSEMBLY_METHODS = ("gather", "reference")
STIMULUS_STRAINS = ("green-lagrange", "logarithmic")
#: precisions of the factor's solves inside GMRES (the factor is computed in double)
PRECISIONS = ("single", "double")
_LAWS = {"svk": lsk.LAW_SVK, "neo-hookean": lsk.LAW_NEO_HOOKEAN}
_VERSIONS = itertools.count(1)
#: GMRES iterations per Newton iteration with the current tangent's own factorisation
#: (measured 2-3 on the callus at 500 N)
FRESH_FACTOR_ITERATIONS = 3
#: the default ``refactor_iterations``: with one factorisation kept across the ramp
#: steps of a day (``per_step=False``, the default), the next iteration refactorises
#: once a GMRES solve needed more than this. Measured with the double-precision solves
#: (bench/large_strain.py, L1 / L2 x a small-strain day): 4: 5.26 / -, 5: 5.21 / 6.49,
#: 6: 5.76 / -, 10: 7.28 / -, by the cost of a single solve: 6.68 / 6.25, by the summed
#: extra cost: 5.67 / 6.62; with the single-precision solves (cheaper iterations, days
#: 5-14 interleaved): 5: 3.22 / 3.23 / 3.33 (L0 / L1 / L2), 7: 3.15 / 3.10 / 3.17,
#: 9: - / - / 3.39
DAY_REFACTOR_ITERATIONS = 7
#: at most this many remembered ramp steps (x and its start, 2 vectors each) for the
#: day-to-day predictor, the least recently solved dropped first
MEMORY_STEPS = 32
#: GMRES tolerance eta_k = FORCING x (the Newton relative residual r_k), at most
#: FORCING_MAX, at least krylov_rtol: r_k+1 <= C r_k^2 + eta_k r_k stays quadratic
FORCING = 0.1
FORCING_MAX = 1e-2
#: with Newton's tolerance known, eta_k <= FINISH x tolerance / r_k as well: the
#: Krylov error eta_k r_k of the next iterate stays a tenth of the tolerance
FINISH = 0.1


class NonPositiveJacobian(SolverError):
    """J = det F <= 0 at a Gauss point (the element is inverted)."""


def preconditioned_gmres(apply_A, apply_M, b: np.ndarray, weights: np.ndarray,
                         rtol: float = 1e-10, restart: int = 30, max_iterations: int = 200
                         ) -> tuple[np.ndarray, int]:
    """x with A x = b by right-preconditioned restarted GMRES (M ~ A^-1 is ``apply_M``),
    minimising the weighted residual |W (b - A x)| (``weights``: the diagonal of W,
    e.g. 1 / the block scales), to |W r| <= rtol |W b| (Givens rotations, modified
    Gram-Schmidt). Returns (x, iterations); :class:`SolverError` if it does not
    converge."""
    x = np.zeros(b.size)
    bn = float(np.linalg.norm(weights * b))
    if bn == 0.0:
        return x, 0
    its = 0
    r = weights * b
    beta = bn
    while its < max_iterations:
        m = min(restart, max_iterations - its)
        V = [r / beta]
        Z = []
        Hh = np.zeros((m + 1, m))
        cs, sn = np.zeros(m), np.zeros(m)
        g = np.zeros(m + 1)
        g[0] = beta
        k_done = 0
        for k in range(m):
            z = apply_M(V[k] / weights)
            Z.append(z)
            wv = weights * apply_A(z)
            for i in range(k + 1):
                Hh[i, k] = float(V[i] @ wv)
                wv -= Hh[i, k] * V[i]
            hn = float(np.linalg.norm(wv))
            for i in range(k):  # previous rotations on the new column
                t = cs[i] * Hh[i, k] + sn[i] * Hh[i + 1, k]
                Hh[i + 1, k] = -sn[i] * Hh[i, k] + cs[i] * Hh[i + 1, k]
                Hh[i, k] = t
            d = float(np.hypot(Hh[k, k], hn))
            cs[k], sn[k] = (Hh[k, k] / d, hn / d) if d > 0 else (1.0, 0.0)
            Hh[k, k] = d
            g[k + 1] = -sn[k] * g[k]
            g[k] = cs[k] * g[k]
            its += 1
            k_done = k + 1
            if abs(g[k + 1]) <= rtol * bn or hn == 0.0:
                break
            V.append(wv / hn)
        R = np.triu(Hh[:k_done, :k_done])
        if not np.all(np.isfinite(R)) or np.any(np.diag(R) == 0.0):
            raise SolverError("GMRES on the exact Newton tangent broke down (the "
                              "preconditioned operator is singular or not finite)")
        y = np.linalg.solve(R, g[:k_done])
        for zi, yi in zip(Z, y):
            x += yi * zi
        r = weights * (b - apply_A(x))
        beta = float(np.linalg.norm(r))
        if beta <= rtol * bn * 1.0000001 or beta == 0.0:
            return x, its
    raise SolverError(f"GMRES on the exact Newton tangent: no convergence in {max_iterations} "
                      f"iterations (weighted residual {beta / bn:.2e} > {rtol:.1e})")


def _packed(plan: GatherPlan) -> GatherPlan:
    """The gather plan of the full (ne, 8, 8) element stiffness on the packed lower
    triangles (ne, 36) of the kernel: the same slots, contributions and order, each
    upper entry read from its mirror (the same value)."""
    def remap(src):
        e, ab = np.divmod(src.astype(np.int64), 64)
        return e * lsk.KE_PACKED_SIZE + lsk.KE_PACKED.ravel()[ab]

    return GatherPlan(remap(plan.src).astype(np.int32), plan.ptr, plan.long_slots,
                      remap(plan.long_src), plan.long_ids)


def _rel(res: Residual, n_u: int) -> float:
    """max(|R_u| / s_u, |R_p| / s_p) (the Newton driver's relative residual)."""
    ru, rp = np.linalg.norm(res.r[:n_u]), np.linalg.norm(res.r[n_u:])
    return float(max(ru / res.scale_u if res.scale_u > 0 else ru,
                     rp / res.scale_p if res.scale_p > 0 else rp))


class LargeStrain(Formulation):
    """Total-Lagrangian biphasic step on a :class:`PoroSystem` (module docstring).

    ``solid``: ``"svk"`` or ``"neo-hookean"``; ``newton``: ``"full"`` or
    ``"modified"``; ``stimulus_strain``: ``"green-lagrange"`` or
    ``"logarithmic"`` (the strain measure of the stimuli); ``krylov_rtol``:
    the tightest GMRES tolerance on the exact tangent (weighted by the residual
    block scales; the tolerance of iteration k is max(krylov_rtol, min(0.01,
    0.1 r_k), and with ``newton_rtol`` (Newton's tolerance) at most 0.1
    newton_rtol / r_k, so that the Krylov error cannot keep an iterate above
    it), r_k the Newton relative residual; ``per_step``: with
    ``newton="modified"``, False (default): one factorisation kept across the ramp
    steps of a day, True: a fresh one at each step's first iteration;
    ``refactor_iterations``: the kept factorisation is replaced at the next
    iteration once a GMRES solve needed more than this many iterations
    (default :data:`DAY_REFACTOR_ITERATIONS`); None: once the iterations beyond
    the ~3 of a fresh factorisation cost more than a factorisation (measured
    from the solver's stats); and whenever the materials change (a new day).
    ``predict_from_memory``: each step starts from the better (by residual) of
    the ramp driver's extrapolation and that plus the extrapolation error of the
    same ramp step (same force and dt) the last time it was solved (the day
    before). ``assembly``: one of :data:`ASSEMBLY_METHODS` (the same matrices and
    residuals; "reference" the slower path of before, kept as the oracle).
    ``preconditioner_precision``: ``"single"`` (default) or ``"double"``, the
    precision of the factorisation's solves inside GMRES (a failed GMRES solve in
    single is repeated in double, counted in ``stats["single_fallbacks"]``).
    """

    linear = False

    def __init__(self, system: PoroSystem, unit_load: np.ndarray, *, solid: str = "svk",
                 newton: str = "modified", stimulus_strain: str = "green-lagrange",
                 krylov_rtol: float = 1e-10, krylov_max_iterations: int = 200,
                 refactor_iterations: int | None = DAY_REFACTOR_ITERATIONS,
                 per_step: bool = False,
                 predict_from_memory: bool = True, newton_rtol: float | None = None,
                 preconditioner_precision: str = "single", assembly: str = "gather"):
        if solid not in SOLIDS:
            raise ValueError(f"mechanics.solid={solid!r}; allowed: {', '.join(SOLIDS)}")
        if newton not in NEWTON_METHODS:
            raise ValueError(f"mechanics.newton={newton!r}; allowed: {', '.join(NEWTON_METHODS)}")
        if stimulus_strain not in STIMULUS_STRAINS:
            raise ValueError(f"mechanics.stimulus_strain={stimulus_strain!r}; allowed: "
                             f"{', '.join(STIMULUS_STRAINS)}")
        if preconditioner_precision not in PRECISIONS:
            raise ValueError(f"mechanics.preconditioner_precision={preconditioner_precision!r}; "
                             f"allowed: {', '.join(PRECISIONS)}")
        self.preconditioner_precision = preconditioner_precision
        if assembly not in ASSEMBLY_METHODS:
            raise ValueError(f"assembly={assembly!r}; allowed: {', '.join(ASSEMBLY_METHODS)}")
        self.assembly = assembly
        self.system = system
        self.unit_load = unit_load
        self.solid = solid
        self.newton = newton
        self.stimulus_strain = stimulus_strain
        self.krylov_rtol = float(krylov_rtol)
        self.krylov_max_iterations = int(krylov_max_iterations)
        self.per_step = bool(per_step)
        self.refactor_iterations = None if refactor_iterations is None \
            else int(refactor_iterations)
        g = system.grid
        ne, nn = g.n_elements, g.n_nodes
        # numpy arrays as the kernel's ndarray arguments (Taichi passes host arrays
        # by pointer on the CPU: no to_numpy copies, 14 ms a tangent at level 1)
        # (Ke: the full 8 x 8 blocks of the reference kernel, or the packed lower
        # triangles of the gather path's kernel)
        ke = (ne, 8, 8) if assembly == "reference" else (ne, lsk.KE_PACKED_SIZE)
        self._f = {name: np.zeros(shape) for name, shape in (
            ("fs", (ne, 8)), ("fp", (ne, 8)), ("mj", (ne, 4)), ("md", (ne, 4)), ("jmin", ne),
            ("Ke", ke), ("Qe", (ne, 8, 4)), ("He", (ne, 4, 4)), ("Ge", (ne, 8, 4)),
            ("lam", ne), ("mu", ne), ("perm", ne))}
        self._nodal = [np.zeros(nn) for _ in range(5)]
        gu, gp = system.dofs.element_dofs(g)
        act = g.active.ravel()
        self._gu = np.where(act[:, None], gu, -1)
        self._gp = np.where(act[:, None], gp, -1)
        self._mat_version = None
        self._plans = None  # gather plans (made at the first gather)
        self._nodal_n = False  # the nodal x_n of the step filled (gather path)
        self._xe = np.zeros(system.n + 1)  # x with a trailing 0 (prescribed dofs: index -1)
        self._Lpn = None  # (materials version, L p_n) of the step
        self._x_n = None
        self._dt = None
        self._force = None
        #: the step system whose factorisation preconditions GMRES, with the
        #: materials version it was built for
        self._precond: tuple[StepSystem, int] | None = None
        self._last_krylov = 0
        self._refactor_next = False
        self._current: StepSystem | None = None
        self._Gt: sp.csr_matrix | None = None
        #: (x, its start, the extrapolation's relative residual) of the last accepted
        #: step per (force, dt): the predictor of the same ramp step on the next day
        self.predict_from_memory = bool(predict_from_memory)
        self.newton_rtol = None if newton_rtol is None else float(newton_rtol)
        self._memory: dict = {}
        self._cached = None
        #: seconds in the element kernel + scatter (residual, tangent), measured
        self.stats = {"residual_s": 0.0, "tangent_s": 0.0, "residuals": 0, "tangents": 0,
                      "krylov_iterations": 0, "krylov_s": 0.0,
                      "predictor_choice": [0, 0], "single_fallbacks": 0}

    # sizes ---------------------------------------------------------------
    @property
    def n_u(self) -> int:
        return self.system.dofs.n_u

    @property
    def n(self) -> int:
        return self.system.n

    # materials -----------------------------------------------------------
    def _sync_materials(self) -> None:
        s = self.system
        if self._mat_version == s.version:
            return
        m = s.materials
        act = s.grid.active.ravel()
        if np.any(np.abs(m.alpha[act] - 1.0) > 0) or np.any(m.storage[act] != 0):
            raise ValueError("mechanics.kinematics = 'large' models incompressible constituents "
                             "(Biot alpha = 1, storage 0); the Biot options do not carry over")
        lam, mu = m.lame()
        self._f["lam"][:] = np.where(act, lam, 0.0)
        self._f["mu"][:] = np.where(act, mu, 0.0)
        self._f["perm"][:] = np.where(act, m.perm, 0.0)
        self._mat_version = s.version

    # the step --------------------------------------------------------------
    def begin_step(self, x_n, dt, force):
        self._sync_materials()
        self._x_n = np.asarray(x_n, dtype=float).copy()
        self._nodal_n = False  # the nodal x_n and L p_n: once a step (gather path)
        self._Lpn = None
        self._dt = float(dt)
        self._force = float(force)
        # modified: a fresh factor at each step's start; per_step=False: a refactorisation
        # asked for by the step before's last solve is kept (it was lost here)
        self._refactor_next = self.per_step or self._refactor_next
        self._cached = None

    def initial_iterate(self, x_n, guess):
        """The start of Newton: the ramp driver's extrapolated ``guess`` or, when a
        step to the same force over the same dt was solved before (the same ramp step
        of the day before), ``guess`` plus that step's extrapolation error, whichever
        has the smaller relative residual. The extrapolation's residual is taken as
        that of the day before unless the corrected start is worse than it (then
        both are evaluated today): one residual a step, handed to Newton."""
        plain = np.asarray(guess, dtype=float).copy()
        self._guess = plain
        past = self._memory.get(self._step_key()) if self.predict_from_memory else None
        cands = []
        if past is not None:
            x_old, g_old, r_plain_old = past
            cands.append(plain + (x_old - g_old))
            try:
                res = self.residual(cands[0])
                rel = _rel(res, self.n_u)
            except NonPositiveJacobian:
                res, rel = None, float("inf")
            log.debug("large strain: start from the day before's error, relative residual "
                      "%.3e (extrapolation the day before %.3e)", rel, r_plain_old)
            if rel <= r_plain_old:
                self._r_plain = r_plain_old
                self.stats["predictor_choice"][1] += 1
                self._cached = (cands[0], res)
                return cands[0]
        res_p = self.residual(plain)  # NonPositiveJacobian here: as without a memory
        self._r_plain = rel_p = _rel(res_p, self.n_u)
        if cands and rel < rel_p:
            self.stats["predictor_choice"][1] += 1
            self._cached = (cands[0], res)
            return cands[0]
        self.stats["predictor_choice"][0] += 1
        self._cached = (plain, res_p)
        return plain

    @staticmethod
    def _key(force: float, dt: float) -> tuple:
        return (round(float(force), 9), round(float(dt), 12))

    def _step_key(self):
        return self._key(self._force, self._dt)

    # the day-to-day predictor's memory as named arrays (checkpointed by the daily loop)
    def memory_arrays(self, keys) -> dict[str, np.ndarray]:
        """Zeroed fixed-shape arrays for the predictor memory of the ramp steps ``keys``
        ((force N, dt s) per step): ``x`` and ``start`` (steps, n), ``residual``
        (steps,) and ``valid`` (steps,). :meth:`save_memory` fills them and
        :meth:`load_memory` makes them the memory: a run resumed from them predicts
        exactly as the uninterrupted run."""
        n_steps = len(keys)
        return {"x": np.zeros((n_steps, self.n)), "start": np.zeros((n_steps, self.n)),
                "residual": np.zeros(n_steps), "valid": np.zeros(n_steps, dtype=np.int8)}

    def save_memory(self, keys, arrays) -> None:
        """Copy the memory of the ramp steps ``keys`` into ``arrays`` (in place)."""
        for i, (force, dt) in enumerate(keys):
            entry = self._memory.get(self._key(force, dt))
            arrays["valid"][i] = entry is not None
            if entry is not None:
                arrays["x"][i], arrays["start"][i] = entry[0], entry[1]
                arrays["residual"][i] = entry[2]

    def load_memory(self, keys, arrays) -> None:
        """Make the memory exactly that of ``arrays`` (cut substeps are not kept)."""
        self._memory.clear()
        for i, (force, dt) in enumerate(keys):
            if arrays["valid"][i]:
                self._memory[self._key(force, dt)] = (
                    np.array(arrays["x"][i], dtype=float), np.array(arrays["start"][i], dtype=float),
                    float(arrays["residual"][i]))

    def end_step(self, x):
        if self.predict_from_memory:
            key = self._step_key()
            self._memory.pop(key, None)
            self._memory[key] = (np.array(x, dtype=float), self._guess, self._r_plain)
            while len(self._memory) > MEMORY_STEPS:  # step cuts add substeps: bounded
                self._memory.pop(next(iter(self._memory)))

    def _to_nodes(self, x: np.ndarray, outs) -> None:
        """The nodal (ur, uz, p) of ``x`` into ``outs`` (DofMap.scatter, in place)."""
        xe = self._xe
        xe[:-1] = x
        d = self.system.dofs
        for idx, out in zip((d.ur, d.uz, d.p), outs):
            np.take(xe, idx, out=out)

    def _kernel(self, x: np.ndarray, want_tangent: bool) -> None:
        g = self.system.grid
        f = self._f
        s = self.system
        if self.assembly == "reference":
            ur, uz, p = self.system.dofs.scatter(x, g)
            urn, uzn, _ = self.system.dofs.scatter(self._x_n, g)
            for arr, v in zip(self._nodal, (ur, uz, p, urn, uzn)):
                arr[:] = v
            kernel = lsr.element_residual_tangent_reference
        else:
            if not self._nodal_n:
                self._to_nodes(self._x_n, (self._nodal[3], self._nodal[4], np.empty(g.n_nodes)))
                self._nodal_n = True
            self._to_nodes(x, self._nodal[:3])
            kernel = lsk.element_residual_tangent
        kernel(
            s._r, s._z, s._act, f["lam"], f["mu"], f["perm"], _LAWS[self.solid], self._dt,
            *self._nodal, int(want_tangent), f["fs"], f["fp"], f["mj"], f["md"], f["jmin"],
            f["Ke"], f["Qe"], f["He"], f["Ge"])
        jmin = f["jmin"]
        act = g.active.ravel()
        bad = act & ~(jmin > 0)
        if bad.any():
            e = int(np.flatnonzero(bad)[np.argmin(jmin[bad])])
            raise NonPositiveJacobian(f"non-positive Jacobian J = {jmin[e]:.3g} in "
                                      f"{self.describe_element(e)}")

    def describe_element(self, e: int) -> str:
        """'element (i, j) at r = .. mm, z = .. mm' of the flat element index e."""
        g = self.system.grid
        i, j = divmod(int(e), g.nz)
        rc = 0.5 * (g.r_nodes[i] + g.r_nodes[i + 1])
        zc = 0.5 * (g.z_nodes[j] + g.z_nodes[j + 1])
        return f"element ({i}, {j}) at r = {rc:.2f} mm, z = {zc:.2f} mm"

    def worst_element(self, r: np.ndarray) -> str:
        """The element where the residual is largest (relative to its block scale)."""
        n_u = self.n_u
        a = np.abs(np.concatenate([r, [0.0]]))
        su = np.linalg.norm(r[:n_u]) or 1.0
        sp_ = np.linalg.norm(r[n_u:]) or 1.0
        w = np.concatenate([np.full(n_u, 1 / su), np.full(r.size - n_u, 1 / sp_), [0.0]])
        score = (a * w)[self._gu].max(axis=1) + (a * w)[self._gp].max(axis=1)
        return self.describe_element(int(np.argmax(score)))

    def _vec_u(self, e_vals: np.ndarray) -> np.ndarray:
        gu = self._gu.ravel()
        ok = gu >= 0
        return np.bincount(gu[ok], weights=e_vals.ravel()[ok], minlength=self.n_u)

    def _vec_p(self, e_vals: np.ndarray) -> np.ndarray:
        gp = self._gp.ravel()
        ok = gp >= 0
        return np.bincount(gp[ok] - self.n_u, weights=e_vals.ravel()[ok],
                           minlength=self.system.dofs.n_p)

    def _gather_plans(self) -> dict:
        """The gather plans (src, ptr) of the four CSR patterns and the two dof
        vectors, made once per formulation (the grid and its dofs are fixed)."""
        if self._plans is None:
            s = self.system
            gu, gp = self._gu.ravel(), self._gp.ravel()
            self._plans = {
                "K": _packed(s._sK.gather_plan()), "Q": s._sQ.gather_plan(),
                "P": s._sP.gather_plan(),
                "u": GatherPlan.build(gu[gu >= 0], gu >= 0, self.n_u),
                "p": GatherPlan.build((gp - self.n_u)[gp >= 0], gp >= 0, s.dofs.n_p),
            }
        return self._plans

    def element_stiffness(self) -> np.ndarray:
        """(ne, 8, 8): the element stiffness blocks of the last tangent (unpacked from
        their lower triangles on the gather path)."""
        Ke = self._f["Ke"]
        return Ke if Ke.ndim == 3 else Ke[:, lsk.KE_PACKED]

    def _gather_residual(self):
        """(fs, fp, mj, md) on the dofs: :meth:`_vec_u` / :meth:`_vec_p` bit for bit."""
        pl = self._gather_plans()
        f = self._f
        n_p = self.system.dofs.n_p
        out = (np.empty(self.n_u), np.empty(self.n_u), np.empty(n_p), np.empty(n_p))
        vals = [f[k].reshape(-1) for k in ("fs", "fp", "mj", "md")]
        pu, pp = pl["u"], pl["p"]
        gk.gather_residual(*vals, pu.src, pu.ptr, pp.src, pp.ptr, *out)
        for plan, v, o in zip((pu, pu, pp, pp), vals, out):
            plan.fix_long(v, o)
        return out

    def _gather_tangent(self):
        """(K, Q, C = H + L, G) on the fixed patterns: the bincount of the element
        blocks (:meth:`_Scatter.build`) bit for bit; fresh data arrays each call (a
        kept factorisation's step system keeps its own)."""
        s = self.system
        pl = self._gather_plans()
        f = self._f
        sK, sQ, sP = s._sK, s._sQ, s._sP
        dk, dq, dc, dg = (np.empty(sK.nnz), np.empty(sQ.nnz), np.empty(sP.nnz),
                          np.empty(sQ.nnz))
        L = s.L
        vk, vq, vh, vg = (f[k].reshape(-1) for k in ("Ke", "Qe", "He", "Ge"))
        pk, pq, pp = pl["K"], pl["Q"], pl["P"]
        gk.gather_tangent(vk, vq, vh, vg, pk.src, pk.ptr, pq.src, pq.ptr, pp.src, pp.ptr,
                          L.data, dk, dq, dc, dg)
        pk.fix_long(vk, dk)
        pq.fix_long(vq, dq)
        pq.fix_long(vg, dg)
        pp.fix_long(vh, dc, add=L.data)
        csr = lambda d, sc: sp.csr_matrix((d, sc.indices, sc.indptr), shape=sc.shape)  # noqa: E731
        return csr(dk, sK), csr(dq, sQ), csr(dc, sP), csr(dg, sQ)

    def residual(self, x):
        c = self._cached
        self._cached = None
        if c is not None and c[0] is x:  # the start chosen by initial_iterate
            return c[1]
        t0 = time.perf_counter()
        x = np.zeros(self.n) if x is None else x
        self._kernel(x, False)
        f = self._f
        n_u = self.n_u
        L = self.system.L
        if self.assembly == "reference":
            fs = self._vec_u(f["fs"])
            fp = self._vec_u(f["fp"])
            mj = self._vec_p(f["mj"])
            md = self._vec_p(f["md"])
            Lp, Lpn = L @ x[n_u:], L @ self._x_n[n_u:]
        else:
            fs, fp, mj, md = self._gather_residual()
            Lp = L @ x[n_u:]
            version = self.system.version
            if self._Lpn is None or self._Lpn[0] != version:
                self._Lpn = (version, L @ self._x_n[n_u:])
            Lpn = self._Lpn[1]
        fext = self._force * self.unit_load
        r = np.concatenate([fext - fs - fp, mj + md + Lp - Lpn])
        nrm = np.linalg.norm
        self.stats["residual_s"] += time.perf_counter() - t0
        self.stats["residuals"] += 1
        return Residual(r, float(nrm(fs) + nrm(fp) + nrm(fext)),
                        float(nrm(mj) + nrm(md) + nrm(Lp) + nrm(Lpn)))

    def tangent(self, x):
        t0 = time.perf_counter()
        x = np.zeros(self.n) if x is None else x
        self._kernel(x, True)
        s = self.system
        f = self._f
        if self.assembly == "reference":
            K = s._sK.build(f["Ke"])
            Q = s._sQ.build(f["Qe"])
            H = s._sP.build(f["He"])
            L = s.L
            C = sp.csr_matrix((H.data + L.data, H.indices, H.indptr), shape=H.shape)
            self._Gt = s._sQ.build(f["Ge"])
        else:
            K, Q, C, self._Gt = self._gather_tangent()
        st = self._step_system(K, Q, C)
        self._current = st
        self.stats["tangent_s"] += time.perf_counter() - t0
        self.stats["tangents"] += 1
        pc = self._precond
        if (self.newton == "modified" and pc is not None and pc[1] == s.version
                and not self._refactor_next):
            return pc[0]  # the factorisation kept: GMRES on the exact tangent
        self._precond = (st, s.version)
        return st

    def _step_system(self, K, Q, C) -> StepSystem:
        s = self.system
        if s._full is None:
            s.matrix(self._dt)  # builds the fixed pattern of the full matrix once
        src, indices, indptr, shape = s._full

        def full() -> sp.csr_matrix:
            vals = np.concatenate([K.data, -Q.data, -C.data])
            return sp.csr_matrix((vals[src], indices, indptr), shape=shape)

        return StepSystem(K=K, Q=Q, C=C, hints=s.hints, schur_mass=s.schur_mass,
                          structure=s.structure, version=("large", next(_VERSIONS)),
                          dt=self._dt, full=full)

    def exact_operator(self):
        """The product with the exact (non-symmetric) tangent of the last
        :meth:`tangent` call: A_sym x - [0; G x_u]."""
        st, Gt, n_u = self._current, self._Gt, self.n_u
        Q = st.Q
        if Gt.indptr is Q.indptr and Gt.indices is Q.indices or (
                np.array_equal(Gt.indptr, Q.indptr) and np.array_equal(Gt.indices, Q.indices)):
            # the same pattern: one transposed product with Q + G instead of two
            QG = sp.csr_matrix((Q.data + Gt.data, Q.indices, Q.indptr), shape=Q.shape)
        else:  # pragma: no cover - both are built on the coupling pattern
            QG = (Q + Gt).tocsr()
        QGt = QG.T

        def apply(v):
            u, p = v[:n_u], v[n_u:]
            return np.concatenate([st.K @ u - Q @ p, -(QGt @ u) - st.C @ p])

        return apply

    def solve_newton_system(self, solver, res: Residual) -> tuple[np.ndarray, int]:
        """dx with A_exact dx = R: GMRES preconditioned by the prepared solver (the
        factorisation of the symmetric part), to the forcing tolerance
        max(krylov_rtol, min(FORCING_MAX, FORCING r_k))."""
        t0 = time.perf_counter()
        n_u = self.n_u
        su = res.scale_u or 1.0
        spp = res.scale_p or 1.0
        w = np.concatenate([np.full(n_u, 1.0 / su), np.full(self.n - n_u, 1.0 / spp)])
        # forcing term of inexact Newton: eta_k = 0.1 r_k keeps r_k+1 = O(r_k^2)
        # (quadratic) without solving the early iterations to krylov_rtol
        rel = max(np.linalg.norm(res.r[:n_u]) / su, np.linalg.norm(res.r[n_u:]) / spp)
        eta = min(FORCING_MAX, FORCING * rel)
        if self.newton_rtol is not None and rel > 0:
            # solved tightly enough that the Krylov error alone cannot keep this
            # iterate above Newton's tolerance: a step whose quadratic part already
            # meets it converges in this iteration instead of the next
            eta = min(eta, FINISH * self.newton_rtol / rel)
        eta = max(self.krylov_rtol, eta)
        single = self.preconditioner_precision == "single"
        try:
            dx, its = preconditioned_gmres(
                self.exact_operator(), lambda v: solver.precondition(v, single=single), res.r, w,
                rtol=eta, max_iterations=self.krylov_max_iterations)
        except SolverError as exc:
            if not single:
                raise
            # the factor rounded to single precision was not good enough (not seen on
            # the callus, whose preconditioned error is ~1e-7): the same solve in double
            log.warning("large strain: GMRES with the single-precision factor failed (%s); "
                        "solving again with the double-precision factor", exc)
            self.stats["single_fallbacks"] += 1
            dx, its = preconditioned_gmres(
                self.exact_operator(), lambda v: solver.precondition(v, single=False), res.r, w,
                rtol=eta, max_iterations=self.krylov_max_iterations)
        self.stats["krylov_iterations"] += its
        self._last_krylov = its
        if self.refactor_iterations is not None:
            self._refactor_next = its > self.refactor_iterations
        else:  # by cost: the extra GMRES iterations would have paid for a factorisation
            st = solver.stats
            t_f = st["setup_s"] / max(st["setups"], 1)
            t_s = st["solve_s"] / max(st["solves"], 1)
            self._refactor_next = (its - FRESH_FACTOR_ITERATIONS) * t_s > t_f
        self.stats["krylov_s"] += time.perf_counter() - t0
        return dx, its

    # post-processing -------------------------------------------------------
    def centroid_kinematics(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F (ne, 3, 3), p (ne,), Grad p (ne, 2)) at the element centroids (reference
        coordinates; void elements F = I, p = 0)."""
        g = self.system.grid
        ur, uz, p = self.system.dofs.scatter(x, g)
        en = g.element_nodes()
        hr = np.repeat(g.hr, g.nz)
        hz = np.tile(g.hz, g.nr)
        R = np.repeat(0.5 * (g.r_nodes[:-1] + g.r_nodes[1:]), g.nz)
        xa = np.array([-1.0, 1.0, 1.0, -1.0])
        ya = np.array([-1.0, -1.0, 1.0, 1.0])
        dR = 0.5 * xa[None, :] / hr[:, None]
        dZ = 0.5 * ya[None, :] / hz[:, None]
        Ur, Uz, P = ur[en], uz[en], p[en]
        F = np.zeros((g.n_elements, 3, 3))
        F[:, 0, 0] = 1 + (dR * Ur).sum(1)
        F[:, 0, 1] = (dZ * Ur).sum(1)
        F[:, 1, 0] = (dR * Uz).sum(1)
        F[:, 1, 1] = 1 + (dZ * Uz).sum(1)
        F[:, 2, 2] = 1 + 0.25 * Ur.sum(1) / R
        act = g.active.ravel()
        F[~act] = np.eye(3)
        pc = np.where(act, 0.25 * P.sum(1), 0.0)
        gp = np.stack([(dR * P).sum(1), (dZ * P).sum(1)], axis=1) * act[:, None]
        return F, pc, gp

    def cauchy_stress(self, x: np.ndarray) -> np.ndarray:
        """Total Cauchy stress sigma' - p I (ne, 3, 3) (MPa, tension positive; components
        r, z, theta) at the element centroids."""
        F, p, _ = self.centroid_kinematics(x)
        lam, mu = self.system.materials.lame()
        act = self.system.grid.active.ravel()
        sig = cauchy(F, np.where(act, lam, 0.0), np.where(act, mu, 0.0), self.solid)
        return sig - p[:, None, None] * np.eye(3)

    def stimuli(self, x, velocity="interstitial"):
        """The keys of :func:`tcallus.poro.stimuli.compute_stimuli` in large strain:
        eps_*: components (rr, zz, theta, rz tensor) of the Green-Lagrange strain
        (or the material logarithmic strain ln(C)/2) and its principal values,
        eps_vol its trace, the octahedral shear strain of its principal values;
        darcy_flux: the spatial relative flux |k grad_x p| (grad_x p = F^-T Grad p),
        interstitial: it over the current porosity 1 - (1 - phi_0)/J; the
        hydrostatic stress from the total Cauchy stress (tension positive)."""
        from .stimuli import VELOCITY_DEFINITIONS, octahedral_shear_strain

        if velocity not in VELOCITY_DEFINITIONS:
            raise ValueError(f"velocity={velocity!r}; allowed: {', '.join(VELOCITY_DEFINITIONS)}")
        m = self.system.materials
        act = self.system.grid.active.ravel()
        F, p, gP = self.centroid_kinematics(x)
        # closed forms of the axisymmetric F (five components): numpy's stacked 3 x 3
        # einsum / det / inv / eigvalsh took ~190 ms a day at L2, these ~10 ms (the
        # generic forms are the tests' reference)
        fa, fb, fc, fd, ft = F[:, 0, 0], F[:, 0, 1], F[:, 1, 0], F[:, 1, 1], F[:, 2, 2]
        j2 = fa * fd - fb * fc
        J = j2 * ft
        C00, C01, C11, C22 = fa * fa + fc * fc, fa * fb + fc * fd, fb * fb + fd * fd, ft * ft
        half = 0.5 * (C00 - C11)
        rad = np.sqrt(half * half + C01 * C01)  # the rz block's eigenvalues: mean +- rad
        mean = 0.5 * (C00 + C11)
        if self.stimulus_strain == "green-lagrange":
            err, ezz, erz, ett = 0.5 * (C00 - 1.0), 0.5 * (C11 - 1.0), 0.5 * C01, 0.5 * (C22 - 1.0)
            e_hi, e_lo = 0.5 * (mean + rad - 1.0), 0.5 * (mean - rad - 1.0)
        else:  # ln(C)/2: on the rz block alpha I + beta C (interpolation at the eigenvalues)
            lo = np.where(act, mean - rad, 1.0)
            e_lo = 0.5 * np.log(lo)
            xr = 2.0 * rad / lo  # lambda_hi / lambda_lo - 1 >= 0
            small = xr < 1e-8
            ratio = np.where(small, 1.0 - 0.5 * xr, np.log1p(xr) / np.where(small, 1.0, xr))
            beta = 0.5 * ratio / lo  # (f(hi) - f(lo)) / (hi - lo), f = ln / 2
            e_hi = e_lo + beta * 2.0 * rad
            alpha = e_lo - beta * lo
            err, ezz, erz = alpha + beta * C00, alpha + beta * C11, beta * C01
            ett = 0.5 * np.log(np.where(act, C22, 1.0))
        err, ezz, erz, ett, e_hi, e_lo = (np.where(act, v, 0.0) for v in
                                           (err, ezz, erz, ett, e_hi, e_lo))
        e = np.sort(np.stack([e_hi, e_lo, ett], axis=1), axis=1)[:, ::-1]
        e1, e2, e3 = e.T
        gamma = octahedral_shear_strain(e1, e2, e3)
        # grad_x p = F^-T Grad p (the rz block; void elements F = I)
        gR, gZ = gP[:, 0], gP[:, 1]
        gx0 = (fd * gR - fc * gZ) / j2
        gx1 = (fa * gZ - fb * gR) / j2
        darcy = np.where(act, np.hypot(m.perm * gx0, m.perm * gx1) * 1e3, 0.0)
        phi = 1.0 - (1.0 - m.porosity) / np.where(act, J, 1.0)
        inter = np.zeros_like(darcy)
        inter[act] = darcy[act] / phi[act]
        # hydrostatic total Cauchy stress: tr(F S F^T) / (3 J) - p, tr(F S F^T) = S : C
        lam, mu = m.lame()
        lam, mu = np.where(act, lam, 0.0), np.where(act, mu, 0.0)
        trC = C00 + C11 + C22
        if self.solid == "svk":
            Eg = (0.5 * (C00 - 1.0), 0.5 * (C11 - 1.0), 0.5 * C01, 0.5 * (C22 - 1.0))
            trE = Eg[0] + Eg[1] + Eg[3]
            E_C = Eg[0] * C00 + Eg[1] * C11 + 2.0 * Eg[2] * C01 + Eg[3] * C22
            SC = lam * trE * trC + 2.0 * mu * E_C
        else:
            SC = mu * (trC - 3.0) + 3.0 * lam * np.log(np.where(act, J, 1.0))
        hyd = np.where(act, SC / (3.0 * np.where(act, J, 1.0)) - p, 0.0)
        return {
            "eps_rr": err, "eps_zz": ezz, "eps_tt": ett, "eps_rz": erz,
            "eps_1": e1, "eps_2": e2, "eps_3": e3, "eps_vol": err + ezz + ett,
            "octahedral_shear_strain": gamma,
            "darcy_flux_um_s": darcy,
            "interstitial_velocity_um_s": inter,
            "fluid_velocity_um_s": inter if velocity == "interstitial" else darcy,
            "pore_pressure_mpa": p,
            "hydrostatic_stress_mpa": hyd,
        }


def large_strain_factory(**options):
    """A ``formulation`` callable for :class:`~tcallus.poro.ramp.PoroelasticModel`:
    (system, unit_load) -> :class:`LargeStrain` with ``options``."""
    def make(system, unit_load):
        return LargeStrain(system, unit_load, **options)
    return make


def model_options(mechanics) -> dict:
    """Keyword arguments of :class:`~tcallus.poro.ramp.PoroelasticModel` for a
    ``[mechanics]`` section with ``kinematics = "large"`` (anything with the attributes
    of :class:`~tcallus.config.MechanicsConfig`)."""
    from .ramp import NewtonOptions

    return {
        "formulation": large_strain_factory(solid=mechanics.solid, newton=mechanics.newton,
                                            stimulus_strain=mechanics.stimulus_strain,
                                            krylov_rtol=mechanics.krylov_rtol,
                                            newton_rtol=mechanics.newton_rtol,
                                            preconditioner_precision=(
                                                mechanics.preconditioner_precision)),
        "newton": NewtonOptions(rtol=mechanics.newton_rtol,
                                max_iterations=mechanics.newton_max_iterations),
        "max_step_cuts": mechanics.max_step_cuts,
    }
