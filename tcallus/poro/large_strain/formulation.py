"""The total-Lagrangian large-strain biphasic formulation: :class:`LargeStrain`.

Its residual and exact tangent by the element kernel
(:mod:`tcallus.poro.large_strain_kernels`) and the deterministic gather into the
fixed CSR patterns (:mod:`tcallus.poro.gather_kernels`, bitwise the bincount of the
same element arrays); the Newton step by
:mod:`~tcallus.poro.large_strain.newton_policy`, the start of each ramp step by
:mod:`~tcallus.poro.large_strain.predictor`, the stimuli by
:mod:`~tcallus.poro.large_strain.stimuli` (the equations: the package docstring).
"""
from __future__ import annotations

import itertools
import time

import numpy as np
import scipy.sparse as sp

from ...bound_kernel import BoundLaunches
from ...kernel_arrays import fill, host, kernel_array
from ...linsolve.base import SolverError, StepSystem
from .. import gather_kernels as gk
from .. import large_strain_kernels as lsk
from ..assembly import GatherPlan, PoroSystem, add_platen_spring
from ..formulation import Formulation, Residual
from ..hyperelastic import SOLIDS, cauchy
from .newton_policy import (DAY_REFACTOR_ITERATIONS, NEWTON_METHODS, PRECISIONS, block_weights,
                            forcing_tolerance, refactor_next, solve_exact_tangent)
from .predictor import DayPredictor, step_key
from .stimuli import centroid_kinematics, large_strain_stimuli

STIMULUS_STRAINS = ("green-lagrange", "logarithmic")
_LAWS = {"svk": lsk.LAW_SVK, "neo-hookean": lsk.LAW_NEO_HOOKEAN}
_VERSIONS = itertools.count(1)
#: the element arrays of the kernel, per element (flat kernel arrays of ne x this, row-major)
ELEMENT_ARRAYS = {"fs": (8,), "fp": (8,), "mj": (4,), "md": (4,), "jmin": (),
                  "Ke": (lsk.KE_PACKED_SIZE,), "Qe": (8, 4), "He": (4, 4), "Ge": (8, 4),
                  "lam": (), "mu": (), "perm": ()}


class NonPositiveJacobian(SolverError):
    """J = det F <= 0 at a Gauss point (the element is inverted)."""


def _packed(plan: GatherPlan) -> GatherPlan:
    """The gather plan of the full (ne, 8, 8) element stiffness on the packed lower
    triangles (ne, 36) of the kernel: the same slots, contributions and order, each
    upper entry read from its mirror (the same value)."""
    def remap(src):
        e, ab = np.divmod(src.astype(np.int64), 64)
        return e * lsk.KE_PACKED_SIZE + lsk.KE_PACKED.ravel()[ab]

    return GatherPlan(remap(plan.src).astype(np.int32), plan.ptr, plan.long_slots,
                      remap(plan.long_src), plan.long_ids)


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
    before) (:class:`~tcallus.poro.large_strain.predictor.DayPredictor`).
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
                 preconditioner_precision: str = "single"):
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
        #: optional name of an element's place (flat element index -> e.g. "gap"), set by
        #: the model that knows its regions; used in the failure messages
        self.element_label = None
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
        # the kernel's element arrays, flat (kernel_arrays: numpy on the CPU, which Taichi
        # passes by pointer, no copies: 14 ms a tangent at level 1; device ndarrays on a
        # GPU, read there by the gathers) (Ke: the packed lower triangles of the element
        # stiffness)
        self._f = {name: kernel_array(ne * int(np.prod(shape, dtype=int)))
                   for name, shape in ELEMENT_ARRAYS.items()}
        self._nodal = [kernel_array(nn) for _ in range(5)]
        self._on_host = isinstance(self._nodal[0], np.ndarray)
        #: on a device: the gather plans' (src, ptr), the gathers' outputs and the long
        #: slots' (index, values) as device arrays, made once (keyed by plan / name)
        self._dev: dict = {"plans": {}, "out": {}, "long": {}}
        gu, gp = system.dofs.element_dofs(g)
        act = g.active.ravel()
        self._gu = np.where(act[:, None], gu, -1)
        self._gp = np.where(act[:, None], gp, -1)
        self._mat_version = None
        self._Ldata = None  # L's values as a kernel argument (on a device: copied once)
        self._plans = None  # gather plans (made at the first gather)
        self._nodal_n = False  # the nodal x_n of the step filled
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
        self.predict_from_memory = bool(predict_from_memory)
        self.newton_rtol = None if newton_rtol is None else float(newton_rtol)
        self._cached = None
        #: the element and gather kernels with their arguments bound (bound_kernel)
        self._launches = BoundLaunches()
        #: seconds in the element kernel + scatter (residual, tangent), measured
        self.stats = {"residual_s": 0.0, "tangent_s": 0.0, "residuals": 0, "tangents": 0,
                      "krylov_iterations": 0, "krylov_s": 0.0,
                      "predictor_choice": [0, 0], "single_fallbacks": 0}
        #: the same ramp step's solution and start of the last day, per (force, dt)
        self.predictor = DayPredictor(self.stats["predictor_choice"])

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
        fill(self._f["lam"], np.where(act, lam, 0.0))
        fill(self._f["mu"], np.where(act, mu, 0.0))
        fill(self._f["perm"], np.where(act, m.perm, 0.0))
        self._mat_version = s.version
        self._Ldata = None  # L's values as a kernel argument (on a device: copied once)

    # the step --------------------------------------------------------------
    def begin_step(self, x_n, dt, force):
        self._sync_materials()
        self._x_n = np.asarray(x_n, dtype=float).copy()
        self._nodal_n = False  # the nodal x_n and L p_n: once a step
        self._Lpn = None
        self._dt = float(dt)
        self._force = float(force)
        # modified: a fresh factor at each step's start; per_step=False: a refactorisation
        # asked for by the step before's last solve is kept (it was lost here)
        self._refactor_next = self.per_step or self._refactor_next
        self._cached = None

    def initial_iterate(self, x_n, guess):
        """The start of Newton: the ramp driver's extrapolated ``guess`` or that plus
        the same ramp step's extrapolation error of the day before, whichever has the
        smaller relative residual (:meth:`DayPredictor.start`); its residual is handed
        to Newton."""
        x, res = self.predictor.start(guess, self._step_key(), self.predict_from_memory,
                                      self.residual, self.n_u, NonPositiveJacobian)
        self._cached = (x, res)
        return x

    def _step_key(self):
        return step_key(self._force, self._dt)

    # the day-to-day predictor's memory as named arrays (checkpointed by the daily loop)
    def memory_arrays(self, keys) -> dict[str, np.ndarray]:
        """Zeroed fixed-shape arrays for the predictor memory of the ramp steps ``keys``
        ((force N, dt s) per step): ``x`` and ``start`` (steps, n), ``residual``
        (steps,) and ``valid`` (steps,). :meth:`save_memory` fills them and
        :meth:`load_memory` makes them the memory: a run resumed from them predicts
        exactly as the uninterrupted run."""
        return self.predictor.memory_arrays(keys, self.n)

    def save_memory(self, keys, arrays) -> None:
        """Copy the memory of the ramp steps ``keys`` into ``arrays`` (in place)."""
        self.predictor.save(keys, arrays)

    def load_memory(self, keys, arrays) -> None:
        """Make the memory exactly that of ``arrays`` (cut substeps are not kept)."""
        self.predictor.load(keys, arrays)

    def end_step(self, x):
        if self.predict_from_memory:
            self.predictor.remember(self._step_key(), x)

    def _to_nodes(self, x: np.ndarray, outs) -> None:
        """The nodal (ur, uz, p) of ``x`` into ``outs`` (DofMap.scatter; in place on the
        host, copied to a device; None: not wanted)."""
        xe = self._xe
        xe[:-1] = x
        d = self.system.dofs
        for idx, out in zip((d.ur, d.uz, d.p), outs):
            if out is None:
                continue
            if isinstance(out, np.ndarray):
                np.take(xe, idx, out=out)
            else:
                fill(out, np.take(xe, idx))

    def element_array(self, name: str) -> np.ndarray:
        """The kernel's element array ``name`` (:data:`ELEMENT_ARRAYS`) as (ne, ...) on the
        host: a view of it on the CPU, a copy from a device."""
        shape = (self.system.grid.n_elements, *ELEMENT_ARRAYS[name])
        return host(self._f[name]).reshape(shape)

    def _kernel(self, x: np.ndarray, want_tangent: bool) -> None:
        g = self.system.grid
        f = self._f
        s = self.system
        if not self._nodal_n:
            self._to_nodes(self._x_n, (self._nodal[3], self._nodal[4], None))
            self._nodal_n = True
        self._to_nodes(x, self._nodal[:3])
        self._launches.launch(
            ("element", want_tangent), lsk.element_residual_tangent, s._r, s._z, s._act,
            f["lam"], f["mu"], f["perm"], _LAWS[self.solid], self._dt, *self._nodal,
            int(want_tangent), f["fs"], f["fp"], f["mj"], f["md"], f["jmin"], f["Ke"],
            f["Qe"], f["He"], f["Ge"])
        jmin = host(f["jmin"])
        act = g.active.ravel()
        bad = act & ~(jmin > 0)
        if bad.any():
            e = int(np.flatnonzero(bad)[np.argmin(jmin[bad])])
            raise NonPositiveJacobian(f"non-positive Jacobian J = {jmin[e]:.3g} in "
                                      f"{self.describe_element(e)}")

    def describe_element(self, e: int) -> str:
        """'element (i, j) [of the <label>] at r = .. mm, z = .. mm' of the flat element
        index e (the label from :attr:`element_label`, where set)."""
        g = self.system.grid
        i, j = divmod(int(e), g.nz)
        rc = 0.5 * (g.r_nodes[i] + g.r_nodes[i + 1])
        zc = 0.5 * (g.z_nodes[j] + g.z_nodes[j + 1])
        where = f" of the {self.element_label(int(e))}" if self.element_label else ""
        return f"element ({i}, {j}){where} at r = {rc:.2f} mm, z = {zc:.2f} mm"

    def worst_element(self, r: np.ndarray) -> str:
        """The element where the residual is largest (relative to its block scale)."""
        n_u = self.n_u
        a = np.abs(np.concatenate([r, [0.0]]))
        su = np.linalg.norm(r[:n_u]) or 1.0
        sp_ = np.linalg.norm(r[n_u:]) or 1.0
        w = np.concatenate([np.full(n_u, 1 / su), np.full(r.size - n_u, 1 / sp_), [0.0]])
        score = (a * w)[self._gu].max(axis=1) + (a * w)[self._gp].max(axis=1)
        return self.describe_element(int(np.argmax(score)))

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
        their lower triangles)."""
        return self.element_array("Ke")[:, lsk.KE_PACKED]

    def _gather_residual(self):
        """(fs, fp, mj, md) on the dofs: the bincount of the element vectors bit for
        bit."""
        pl = self._gather_plans()
        f = self._f
        n_p = self.system.dofs.n_p
        out = self._gather_out(("fs", self.n_u), ("fp", self.n_u), ("mj", n_p), ("md", n_p))
        vals = [f[k] for k in ("fs", "fp", "mj", "md")]
        pu, pp = pl["u"], pl["p"]
        self._launches.launch("residual", gk.gather_residual, *vals, *self._plan_args(pu),
                              *self._plan_args(pp), *out)
        out = self._host_out(out)
        for plan, v, o in zip((pu, pu, pp, pp), vals, out):
            self._fix_long(plan, v, o)
        return out

    # the gathers on the host (CPU: numpy arguments) or on a device (kernel arrays) ---
    def _plan_args(self, plan: GatherPlan):
        """(src, ptr) of ``plan`` as kernel arguments: the plan's numpy arrays on the host,
        device copies made once elsewhere."""
        if self._on_host:
            return plan.src, plan.ptr
        dev = self._dev["plans"]
        got = dev.get(id(plan))
        if got is None:
            got = dev[id(plan)] = (kernel_array(plan.src.shape, np.int32),
                                   kernel_array(plan.ptr.shape, np.int32))
            fill(got[0], plan.src)
            fill(got[1], plan.ptr)
        return got

    def _gather_out(self, *named):
        """The gathers' output arrays: fresh numpy arrays on the host (a kept
        factorisation's step system keeps its own), device arrays kept per name."""
        if self._on_host:
            return tuple(np.empty(size) for _, size in named)
        dev = self._dev["out"]
        for name, size in named:
            if name not in dev:
                dev[name] = kernel_array(size)
        return tuple(dev[name] for name, _ in named)

    def _host_out(self, out):
        """The gathers' outputs as fresh host arrays (a copy each from a device)."""
        return out if self._on_host else tuple(host(o) for o in out)

    def _fix_long(self, plan: GatherPlan, values, out, add=None) -> None:
        """:meth:`GatherPlan.fix_long`; from a device array, only the long slots'
        contributions are copied to the host."""
        if self._on_host:
            plan.fix_long(values, out, add)
        elif plan.long_slots.size:
            idx = self._dev["long"]
            got = idx.get(id(plan))
            if got is None:
                got = idx[id(plan)] = (kernel_array(plan.long_src.shape, np.int32),
                                       kernel_array(plan.long_src.shape))
                fill(got[0], plan.long_src.astype(np.int32))
            gk.take(values, got[0], got[1])
            plan.fix_long_taken(host(got[1]), out, add)

    def _gather_tangent(self):
        """(K, Q, C = H + L, G) on the fixed patterns: the bincount of the element
        blocks (:meth:`_Scatter.build`) bit for bit; fresh data arrays each call (a
        kept factorisation's step system keeps its own)."""
        s = self.system
        pl = self._gather_plans()
        f = self._f
        sK, sQ, sP = s._sK, s._sQ, s._sP
        out = self._gather_out(("K", sK.nnz), ("Q", sQ.nnz), ("C", sP.nnz), ("G", sQ.nnz))
        L = s.L
        if self._on_host:
            l_data = L.data
        else:  # L's values on the device, once per set of materials
            if self._Ldata is None:
                self._Ldata = kernel_array(L.data.shape)
                fill(self._Ldata, L.data)
            l_data = self._Ldata
        vk, vq, vh, vg = (f[k] for k in ("Ke", "Qe", "He", "Ge"))
        pk, pq, pp = pl["K"], pl["Q"], pl["P"]
        self._launches.launch("tangent", gk.gather_tangent, vk, vq, vh, vg,
                              *self._plan_args(pk), *self._plan_args(pq),
                              *self._plan_args(pp), l_data, *out)
        dk, dq, dc, dg = self._host_out(out)
        self._fix_long(pk, vk, dk)
        self._fix_long(pq, vq, dq)
        self._fix_long(pq, vg, dg)
        self._fix_long(pp, vh, dc, add=L.data)
        csr = lambda d, sc: sp.csr_matrix((d, sc.indices, sc.indptr), shape=sc.shape)  # noqa: E731
        K = csr(dk, sK)
        add_platen_spring(K, s.dofs.load_dof, s.bc.platen_stiffness)
        return K, csr(dq, sQ), csr(dc, sP), csr(dg, sQ)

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
        fs, fp, mj, md = self._gather_residual()
        ks = self.system.bc.platen_stiffness
        if ks > 0:  # the fixator spring's force on the platen (linear, in parallel)
            ld = self.system.dofs.load_dof
            fs[ld] += ks * x[ld]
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
        (:mod:`~tcallus.poro.large_strain.newton_policy`)."""
        t0 = time.perf_counter()
        w = block_weights(res, self.n_u, self.n)
        eta = forcing_tolerance(res, self.n_u, self.krylov_rtol, self.newton_rtol)
        dx, its = solve_exact_tangent(self.exact_operator(), solver, res.r, w, eta,
                                      self.krylov_max_iterations,
                                      self.preconditioner_precision, self.stats)
        self.stats["krylov_iterations"] += its
        self._last_krylov = its
        self._refactor_next = refactor_next(its, self.refactor_iterations, solver.stats)
        self.stats["krylov_s"] += time.perf_counter() - t0
        return dx, its

    # post-processing -------------------------------------------------------
    def centroid_kinematics(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F (ne, 3, 3), p (ne,), Grad p (ne, 2)) at the element centroids
        (:func:`~tcallus.poro.large_strain.stimuli.centroid_kinematics`)."""
        return centroid_kinematics(self.system, x)

    def cauchy_stress(self, x: np.ndarray) -> np.ndarray:
        """Total Cauchy stress sigma' - p I (ne, 3, 3) (MPa, tension positive; components
        r, z, theta) at the element centroids."""
        F, p, _ = self.centroid_kinematics(x)
        lam, mu = self.system.materials.lame()
        act = self.system.grid.active.ravel()
        sig = cauchy(F, np.where(act, lam, 0.0), np.where(act, mu, 0.0), self.solid)
        return sig - p[:, None, None] * np.eye(3)

    def stimuli(self, x, velocity="interstitial"):
        """The keys of :func:`tcallus.poro.stimuli.compute_stimuli` in large strain
        (:func:`~tcallus.poro.large_strain.stimuli.large_strain_stimuli`)."""
        F, p, gP = self.centroid_kinematics(x)
        return large_strain_stimuli(F, p, gP, self.system.materials,
                                    self.system.grid.active.ravel(), self.solid,
                                    self.stimulus_strain, velocity)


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
    from ..ramp import NewtonOptions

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
