"""Global assembly of the u-p blocks from the Taichi element kernels.

The system of one backward-Euler step of size dt is symmetric indefinite::

    [ K      -Q ] [u]   [ f                               ]
    [ -Q^T   -C ] [p] = [ -Q^T u_old - (L + M) p_old       ],   C = dt H + L + M

K: solid stiffness, Q: coupling, H: Darcy, L: stabilisation (Aguilar et al.
2008), M: storage (1/M, zero for incompressible constituents).

The sparsity pattern and the scatter of element entries into CSR are computed
once per grid and boundary conditions; a change of materials (every healing
day) only reruns the element kernel and a bincount.
"""
from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..grid import AxisymGrid
from ..kernel_arrays import fill, host, kernel_array
from ..linsolve.base import ElementBlocks, GridHints, StepSystem
from . import elements
from .dofs import BoundaryConditions, DofMap
from .elasticity import lame

log = logging.getLogger(__name__)


@dataclass
class ElementMaterials:
    """Per-element material arrays, shape (nr, nz) or (n_elements,).

    E: drained Young's modulus of the solid (MPa); nu: drained Poisson ratio;
    perm: permeability k (mm^4 / (N s) = 1e12 x SI m^4/(N s));
    porosity: fluid volume fraction (-), used for the interstitial velocity;
    alpha: Biot coefficient (1 for incompressible constituents);
    storage: 1/M (1/MPa; 0 for incompressible constituents).
    """

    E: np.ndarray
    nu: np.ndarray
    perm: np.ndarray
    porosity: np.ndarray
    alpha: np.ndarray | None = None
    storage: np.ndarray | None = None

    @classmethod
    def uniform(cls, grid: AxisymGrid, *, E: float, nu: float, perm: float,
                porosity: float = 0.8, alpha: float = 1.0, storage: float = 0.0):
        ne = grid.n_elements
        full = lambda v: np.full(ne, float(v))
        return cls(full(E), full(nu), full(perm), full(porosity), full(alpha), full(storage))

    def flat(self, grid: AxisymGrid) -> "ElementMaterials":
        ne = grid.n_elements

        def f(name, default):
            x = getattr(self, name)
            if x is None:
                return np.full(ne, default)
            x = np.asarray(x, dtype=float).ravel()
            if x.size != ne:
                raise ValueError(f"material.{name}: array of size {x.size}, grid has {ne} elements")
            return x

        m = ElementMaterials(f("E", 0.0), f("nu", 0.0), f("perm", 0.0), f("porosity", 0.0),
                             f("alpha", 1.0), f("storage", 0.0))
        m.validate(grid.active.ravel())
        return m

    def lame(self) -> tuple[np.ndarray, np.ndarray]:
        """Lame parameters (lam, mu) (MPa) of the drained solid from E and nu."""
        return lame(self.E, self.nu)

    def validate(self, active: np.ndarray) -> None:
        """Range checks on the active elements; errors name the property."""
        checks = (
            ("E", self.E, lambda x: x > 0, "> 0 MPa"),
            ("nu", self.nu, lambda x: (x > -1) & (x < 0.5), "in (-1, 0.5)"),
            ("perm", self.perm, lambda x: x > 0, "> 0 mm^4/(N s)"),
            ("porosity", self.porosity, lambda x: (x > 0) & (x <= 1), "in (0, 1]"),
            ("alpha", self.alpha, lambda x: (x > 0) & (x <= 1), "in (0, 1]"),
            ("storage", self.storage, lambda x: x >= 0, ">= 0 1/MPa"),
        )
        for name, x, ok, rng in checks:
            xa = x[active]
            bad = ~ok(xa) | ~np.isfinite(xa)
            if bad.any():
                k = int(np.flatnonzero(active)[np.flatnonzero(bad)[0]])
                raise ValueError(f"material.{name} = {float(x[k])!r} at element {k}: must be {rng}")


class ElementScatter:
    """Precomputed COO -> CSR summation for a fixed element-to-dof map (rows and columns
    of every element entry, -1 for a prescribed unknown: left out)."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
        keep = (rows >= 0) & (cols >= 0)
        self.keep = keep
        r = rows[keep]
        c = cols[keep]
        key = r * shape[1] + c
        uniq, slot = np.unique(key, return_inverse=True)
        # int32 slots (half the plan's memory: ~0.7 kB per unknown of the 3D model) where
        # they fit; bincount and the gather plan's stable sort give the same sums
        self.slot = slot.astype(np.int32) if uniq.size < 2 ** 31 else slot
        self.indices = (uniq % shape[1]).astype(np.int32)
        urow = uniq // shape[1]
        self.indptr = np.zeros(shape[0] + 1, dtype=np.int64)
        np.add.at(self.indptr, urow + 1, 1)
        self.indptr = np.cumsum(self.indptr).astype(np.int64)
        self.nnz = uniq.size
        self.shape = shape
        self._plan = None

    def build(self, values: np.ndarray) -> sp.csr_matrix:
        data = np.bincount(self.slot, weights=values.ravel()[self.keep], minlength=self.nnz)
        # (float64 also when there is no entry: every pressure drained)
        return sp.csr_matrix((data.astype(np.float64, copy=False), self.indices, self.indptr),
                             shape=self.shape)

    def gather_plan(self) -> "GatherPlan":
        """The :class:`GatherPlan` of :meth:`build` (made once)."""
        if self._plan is None:
            self._plan = GatherPlan.build(self.slot, self.keep, self.nnz)
        return self._plan


_Scatter = ElementScatter

#: slots with at most this many contributions are summed by the gather kernels; the
#: few longer ones (a rigid platen's tied dof) by np.bincount: under Taichi's fast math
#: LLVM vectorises long summation loops, which reorders their additions
GATHER_MAX_SHORT = 4


@dataclass(frozen=True)
class GatherPlan:
    """``np.bincount(slot, weights=values.ravel()[keep], minlength=n)`` as a gather:
    output s sums ``values.ravel()[src[ptr[s]:ptr[s + 1]]]`` in that order (ascending,
    the order of bincount), for the kernels of :mod:`tcallus.poro.gather_kernels`
    (``src``, ``ptr``: int32). The slots with more than :data:`GATHER_MAX_SHORT`
    contributions (``long_slots``) are redone by :meth:`fix_long` with bincount on
    their contributions alone (``long_src``, ``long_ids``)."""

    src: np.ndarray
    ptr: np.ndarray
    long_slots: np.ndarray
    long_src: np.ndarray
    long_ids: np.ndarray

    @classmethod
    def build(cls, slot: np.ndarray, keep: np.ndarray, n: int,
              max_short: int = GATHER_MAX_SHORT) -> "GatherPlan":
        flat = np.flatnonzero(keep)
        if flat.size and flat[-1] >= 2 ** 31 - 1:  # pragma: no cover - > 2e9 entries
            raise ValueError("element arrays too large for 32-bit gather indices")
        src = flat[np.argsort(slot, kind="stable")]
        count = np.bincount(slot, minlength=n)
        ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(count, out=ptr[1:])
        long_slots = np.flatnonzero(count > max_short)
        ids = np.repeat(np.arange(long_slots.size), count[long_slots])
        pos = np.concatenate([np.arange(ptr[s], ptr[s + 1]) for s in long_slots]) \
            if long_slots.size else np.zeros(0, dtype=np.int64)
        return cls(src.astype(np.int32), ptr.astype(np.int32), long_slots, src[pos], ids)

    def fix_long(self, values: np.ndarray, out: np.ndarray,
                 add: np.ndarray | None = None) -> None:
        """Redo the long slots of ``out`` (+ ``add`` there) from the flattened
        element array ``values``."""
        if self.long_slots.size:
            self.fix_long_taken(values[self.long_src], out, add)

    def fix_long_taken(self, taken: np.ndarray, out: np.ndarray,
                       add: np.ndarray | None = None) -> None:
        """:meth:`fix_long` from the long slots' contributions ``values[long_src]``
        alone (taken on a device)."""
        v = np.bincount(self.long_ids, weights=taken, minlength=self.long_slots.size)
        out[self.long_slots] = v if add is None else v + add[self.long_slots]


#: the drained moduli that :meth:`PoroSystem.schur_mass` can divide by (MPa)
SCHUR_MODULI = {"bulk": lambda lam, mu: lam + 2 * mu / 3, "plane": lambda lam, mu: lam + mu,
                "aggregate": lambda lam, mu: lam + 2 * mu}

_STRUCTURES = itertools.count(1)


def add_platen_spring(K: sp.csr_matrix, load_dof: int, stiffness: float) -> None:
    """K[load_dof, load_dof] += stiffness (N/mm) in place, on K's pattern (the rigid
    platen's diagonal entry is in it); nothing when the stiffness is 0."""
    if stiffness <= 0:
        return
    lo, hi = K.indptr[load_dof], K.indptr[load_dof + 1]
    pos = lo + np.flatnonzero(K.indices[lo:hi] == load_dof)
    if pos.size != 1:  # pragma: no cover - the platen couples to itself in every element
        raise RuntimeError("the platen's diagonal entry is not in the stiffness pattern")
    K.data[pos[0]] += float(stiffness)


class PoroSystem:
    """Assembled blocks of the poroelastic problem on one grid.

    Create once per grid and boundary conditions; call :meth:`set_materials`
    whenever the element properties change. :meth:`step_system` hands the
    blocks of one step to a linear solver
    (:class:`~tcallus.linsolve.base.StepSystem`).
    """

    def __init__(self, grid: AxisymGrid, bc: BoundaryConditions, *, stab_factor: float = 0.25):
        from ..runtime import ensure_init

        ensure_init()
        self.grid = grid
        self.bc = bc
        if stab_factor < 0:
            raise ValueError(f"stab_factor={stab_factor} must be >= 0")
        self.stab_factor = float(stab_factor)
        self.dofs = DofMap.build(grid, bc)
        ne = grid.n_elements
        gu, gp = self.dofs.element_dofs(grid)
        act = grid.active.ravel()
        gu = np.where(act[:, None], gu, -1)
        gp = np.where(act[:, None], gp, -1)
        n_u, n_p = self.dofs.n_u, self.dofs.n_p
        gpl = np.where(gp >= 0, gp - n_u, -1)
        t0 = time.perf_counter()
        self._sK = _Scatter(np.repeat(gu, 8, axis=1).ravel(), np.tile(gu, (1, 8)).ravel(), (n_u, n_u))
        self._sQ = _Scatter(np.repeat(gu, 4, axis=1).ravel(), np.tile(gpl, (1, 8)).ravel(), (n_u, n_p))
        self._sP = _Scatter(np.repeat(gpl, 4, axis=1).ravel(), np.tile(gpl, (1, 4)).ravel(), (n_p, n_p))
        log.debug("sparsity setup %.3f s", time.perf_counter() - t0)
        # the kernels' arrays: numpy on the CPU (passed by pointer, no copies), Taichi
        # ndarrays on a GPU backend (tcallus.kernel_arrays)
        self._r = kernel_array(grid.r_nodes.size)
        self._z = kernel_array(grid.z_nodes.size)
        fill(self._r, grid.r_nodes)
        fill(self._z, grid.z_nodes)
        self._act = kernel_array(ne, np.int32)
        fill(self._act, act.astype(np.int32))
        #: the element kernel's material inputs: Lame constants (MPa, poro.elasticity.lame of E
        #: and nu), permeability (mm^4/(N s)), Biot alpha, storage (1/MPa)
        self._mat = {k: kernel_array(ne) for k in ("lam", "mu", "perm", "alpha", "storage")}
        self._Ke = kernel_array((ne, 8, 8))
        self._Qe = kernel_array((ne, 8, 4))
        self._He = kernel_array((ne, 4, 4))
        self._Le = kernel_array((ne, 4, 4))
        self._Me = kernel_array((ne, 4, 4))
        self._cent = kernel_array((ne, 7))
        self._nodal = [kernel_array(grid.n_nodes) for _ in range(3)]
        self.materials: ElementMaterials | None = None
        self._QT = None
        self.version = 0  # increments with every material update
        self._full = None  # (source of each entry, indices, indptr, shape) of matrix()
        #: what the step systems of this grid and these boundary conditions share
        self.structure = next(_STRUCTURES)
        self.hints = GridHints(axes=(grid.r_nodes, grid.z_nodes),
                               node_dofs=np.stack([self.dofs.ur, self.dofs.uz,
                                                   *([] if self.dofs.uz_slide is None
                                                     else [self.dofs.uz_slide]),
                                                   self.dofs.p], axis=1),
                               active=grid.active_nodes().ravel(), tied=int(self.dofs.load_dof))
        self._step: StepSystem | None = None

    @property
    def n(self) -> int:
        return self.dofs.n

    def set_materials(self, materials: ElementMaterials) -> None:
        m = materials.flat(self.grid)
        self.materials = m
        lam, mu = m.lame()
        values = {"lam": lam, "mu": mu, "perm": m.perm, "alpha": m.alpha, "storage": m.storage}
        for k, arr in self._mat.items():
            fill(arr, values[k])
        t0 = time.perf_counter()
        elements.element_matrices(self._r, self._z, self._act, self._mat["lam"], self._mat["mu"],
                                  self._mat["perm"], self._mat["alpha"], self._mat["storage"],
                                  self.stab_factor, self._Ke, self._Qe, self._He, self._Le, self._Me)
        self.K = self._sK.build(host(self._Ke))
        add_platen_spring(self.K, self.dofs.load_dof, self.bc.platen_stiffness)
        self.Q = self._sQ.build(host(self._Qe))
        self.H = self._sP.build(host(self._He))
        self.L = self._sP.build(host(self._Le))
        self.M = self._sP.build(host(self._Me))
        self._QT = None  # Q^T as CSR, made on first use (q_transpose)
        self.version += 1
        log.debug("assembly %.3f s (%d dofs)", time.perf_counter() - t0, self.n)

    def pp_block(self, dt: float) -> sp.csr_matrix:
        """C = dt H + L + M (positive semi-definite), on the fixed pattern of the
        pressure blocks (entries that happen to cancel stay as explicit zeros)."""
        H, L, M = self.H, self.L, self.M
        return sp.csr_matrix((dt * H.data + L.data + M.data, H.indices, H.indptr), shape=H.shape)

    def schur_mass(self, modulus: str = "bulk", scale: float = 1.0) -> np.ndarray:
        """Diagonal (n_p,) that makes C + diag(.) a parameter-robust approximation
        of the pressure Schur complement C + Q^T K^-1 Q: the lumped r-weighted
        mass M_p over a drained modulus, alpha^2 vol / (4 K_dr) per element node
        (1/MPa mm^3), with K_dr = ``SCHUR_MODULI[modulus](lam, mu) / scale``
        ("bulk": lam + 2 mu / 3, "plane": lam + mu, "aggregate": lam + 2 mu).
        """
        if modulus not in SCHUR_MODULI:
            raise ValueError(f"schur modulus={modulus!r}; allowed: {', '.join(SCHUR_MODULI)}")
        g = self.grid
        m = self.materials
        lam, mu = m.lame()
        act = g.active.ravel()
        kdr = np.where(act, SCHUR_MODULI[modulus](lam, mu) / scale, 1.0)
        w = np.zeros(act.size)
        w[act] = g.element_volumes().ravel()[act] / 4.0 * m.alpha[act] ** 2 / kdr[act]
        _, gp = self.dofs.element_dofs(g)
        gpl = gp - self.dofs.n_u
        ok = (gp >= 0) & act[:, None]
        diag = np.zeros(self.dofs.n_p)
        np.add.at(diag, gpl[ok], np.repeat(w[:, None], 4, axis=1)[ok])
        return diag

    def step_system(self, dt: float) -> StepSystem:
        """The linear system of one backward-Euler step of ``dt`` (s) with the
        current materials; the same object while (materials, dt to 12 digits)
        stay the same, so a solver sets up once per day."""
        st = self._step
        if st is None or st.key != (self.structure, self.version, float(f"{dt:.12g}")):
            dt = float(dt)
            version = self.version

            def current():  # the lazy parts read the current blocks and materials
                if self.version != version:
                    raise RuntimeError("a step system whose materials were replaced since; "
                                       "take a new step_system()")

            def schur_mass(modulus: str = "bulk", scale: float = 1.0) -> np.ndarray:
                current()
                return self.schur_mass(modulus, scale)

            def full() -> sp.csr_matrix:
                current()
                return self.matrix(dt)

            def elements() -> ElementBlocks:
                current()
                return self.element_blocks(dt)

            def operator():
                current()
                return self.step_operator(dt)

            st = StepSystem(K=self.K, Q=self.Q, C=self.pp_block(dt), hints=self.hints,
                            schur_mass=schur_mass, structure=self.structure,
                            version=version, dt=dt, full=full, elements=elements,
                            operator=operator)
            self._step = st
        return st

    def step_operator(self, dt: float):
        """The step matrix of ``dt`` (s) applied on the fly
        (:class:`~tcallus.poro.axisym_operator.AxisymStepOperator`: one per system, its
        device arrays allocated once; the current materials loaded)."""
        from .axisym_operator import AxisymStepOperator

        self._no_spring("the matrix-free operator")
        op = getattr(self, "_operator", None)
        if op is None:
            op = self._operator = AxisymStepOperator(self)
        op.load(self, dt)
        return op

    def _no_spring(self, what: str) -> None:
        if self.bc.platen_stiffness > 0:
            from ..linsolve.base import SolverError

            raise SolverError(f"{what} of the step matrix do not include the platen spring "
                              "(a fixator); use a solver on the assembled matrix (direct, "
                              "mg-gmres)")

    def element_blocks(self, dt: float) -> ElementBlocks:
        """The step matrix of ``dt`` (s) element by element: per active element
        [[K_e, -Q_e], [-Q_e^T, -(dt H_e + L_e + M_e)]] (12 x 12, local unknowns
        u_r, u_z of the four nodes, then their four pressures) and its global
        unknowns (-1 prescribed)."""
        self._no_spring("the element matrices")
        act = self.grid.active.ravel()
        Ke, Qe = host(self._Ke)[act], host(self._Qe)[act]
        Ce = dt * host(self._He)[act] + host(self._Le)[act] + host(self._Me)[act]
        A = np.zeros((Ke.shape[0], 12, 12))
        A[:, :8, :8] = Ke
        A[:, :8, 8:] = -Qe
        A[:, 8:, :8] = -Qe.transpose(0, 2, 1)
        A[:, 8:, 8:] = -Ce
        gu, gp = self.dofs.element_dofs(self.grid)
        return ElementBlocks(matrices=A, dofs=np.concatenate([gu, gp], axis=1)[act])

    def matrix(self, dt: float) -> sp.csr_matrix:
        """Full symmetric indefinite step matrix [[K, -Q], [-Q^T, -C]].

        Its sparsity pattern is the same for every dt and every set of
        materials (the direct solver's symbolic analysis relies on it): it is
        built once, with the position of every block entry, and each call only
        gathers the values.
        """
        C = self.pp_block(dt)
        vals = np.concatenate([self.K.data, -self.Q.data, -C.data])
        if self._full is None:
            nK, nQ = self.K.nnz, self.Q.nnz
            if nK + nQ + C.nnz >= 2 ** 31 - 1:  # pragma: no cover - > 2e9 entries
                raise ValueError("step matrix too large for 32-bit entry codes")
            code = lambda B, off: sp.csr_matrix(  # noqa: E731
                (np.arange(off + 1, off + B.nnz + 1, dtype=np.int32), B.indices, B.indptr),
                shape=B.shape)
            Kc, Qc, Cc = code(self.K, 0), code(self.Q, nK), code(C, nK + nQ)
            full = sp.bmat([[Kc, Qc], [Qc.T, Cc]], format="csr", dtype=np.int32)
            del Kc, Qc, Cc
            full.sort_indices()
            src = full.data
            src -= 1
            self._full = (src, full.indices, full.indptr, full.shape)
            del full
        src, indices, indptr, shape = self._full
        return sp.csr_matrix((vals[src], indices, indptr), shape=shape)

    def q_transpose(self) -> sp.csr_matrix:
        """Q^T (n_p x n_u) as a CSR matrix with sorted indices, made once per set of
        materials: its products sum each row in ascending column order, as the products
        with the transposed view ``Q.T`` do (bit for bit), without making that view and
        its checks at every call (~0.3 ms at L0)."""
        if self._QT is None:
            self._QT = self.Q.T.tocsr()
            self._QT.sort_indices()
        return self._QT

    def rhs(self, f_u: np.ndarray, x_old: np.ndarray) -> np.ndarray:
        """Right-hand side of a step from the load vector and previous state."""
        n_u = self.dofs.n_u
        u_old, p_old = x_old[:n_u], x_old[n_u:]
        g = -(self.q_transpose() @ u_old) - (self.L @ p_old) - (self.M @ p_old)
        return np.concatenate([f_u, g])

    def centroid_fields(self, x: np.ndarray) -> np.ndarray:
        """(n_elements, 7): eps_rr, eps_zz, eps_tt, eps_rz, p, dp/dr, dp/dz."""
        for arr, val in zip(self._nodal, self.dofs.scatter(x, self.grid)):
            fill(arr, val)
        elements.element_centroid_fields(self._r, self._z, self._act, *self._nodal, self._cent)
        return host(self._cent, copy=True)
