"""The small-strain biphasic u-p model on a 3D :class:`~tcallus.grids.structured.StructuredGrid`
with the hexahedral Q1-Q1 element (:mod:`tcallus.poro.hex8`).

The same discrete model as the axisymmetric one (:mod:`tcallus.poro.assembly`,
:mod:`tcallus.poro.ramp`): per backward-Euler step from (u_n, p_n) to t,

    [ K      -Q ] [u]   [ F(t)                       ]
    [ -Q^T   -C ] [p] = [ -Q^T u_n - (L + M) p_n     ],   C = dt H + L + M,

symmetric quasi-definite, handed to a linear solver of :mod:`tcallus.linsolve` as a
:class:`~tcallus.linsolve.base.StepSystem`. Boundary conditions by grid face
(``(axis, side)``, axis 0..2, side 0 low / 1 high): fixed displacement components
(homogeneous), drained faces (p = 0) and uniform tractions. Units: mm, N, MPa, s;
permeability in mm^4/(N s).

This is the engine's first 3D model: it verifies the element on its own (patch test,
confined consolidation, :mod:`tcallus.verify.column3d`) before the 3D callus model is
built on it. The solver defaults to the direct solver (multifrontal signed Cholesky on
the grid's 3D nested-dissection tree, :func:`tcallus.linsolve.direct.ordering.box_tree_nd`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from ..grids.structured import StructuredGrid
from ..linsolve.base import ElementBlocks, GridHints, LinearSolver, StepSystem
from .elasticity import lame

Face = tuple[int, int]


@dataclass
class StructuredBC:
    """Boundary conditions by grid face: ``fixed`` {face: displacement components held at
    0}, ``drained`` faces (p = 0), ``traction`` [(face, component, MPa)] (a uniform
    traction on the face along +component, scaled by the load factor of a step)."""

    fixed: Mapping[Face, Sequence[int]] = field(default_factory=dict)
    drained: Sequence[Face] = ()
    traction: Sequence[tuple[Face, int, float]] = ()
    #: nodes drained besides the faces (bool, n_nodes; e.g. a staircase surface)
    drained_nodes: np.ndarray | None = None
    #: tractions on explicit element faces: (face nodes (n, 4), face areas (n,) mm^2,
    #: component, MPa, or an array of one traction per face), as
    #: :meth:`StructuredGrid.boundary_faces` gives them
    face_tractions: Sequence[tuple[np.ndarray, np.ndarray, int, float | np.ndarray]] = ()
    #: single node components held at 0: (flat node index, component)
    fixed_nodes: Sequence[tuple[int, int]] = ()
    #: springs on generalised displacements q = g . u: (g over the nodal displacements,
    #: (n_nodes, 3); stiffness k), energy k q^2 / 2 (an external fixator on the loaded end's
    #: mean motion); applied by the Woodbury identity, the step matrix stays sparse
    springs: Sequence[tuple[np.ndarray, float]] = ()
    #: groups of nodal displacement components that share one unknown (each an (n, 2)
    #: array of (node, component)): a rigid end plate's common u_z, say
    tied: Sequence[np.ndarray] = ()
    #: a sliding interface: (nodes (bool, n_nodes), elements (bool, n_elements), component):
    #: at those nodes the given elements' displacement component is an unknown of its own
    #: (where the node's is free), so they slide along it against the other elements (an
    #: intramedullary nail along the bone axis); the nodal fields keep the others' value
    slide: tuple[np.ndarray, np.ndarray, int] | None = None


class StructuredPoroModel:
    """Assembled u-p model on a 3D structured grid (module docstring).

    Materials per element (arrays of ``grid.n_elements`` or scalars): ``E`` (MPa), ``nu``,
    ``perm`` (mm^4/(N s)), ``alpha``, ``storage`` (1/MPa).
    """

    def __init__(self, grid: StructuredGrid, bc: StructuredBC, *, E, nu, perm, alpha=1.0,
                 storage=0.0, stab_factor: float = 0.25, solver: LinearSolver | None = None):
        if grid.ndim != 3:
            raise ValueError(f"StructuredPoroModel: a {grid.ndim}-D grid; the hexahedral "
                             "element needs 3 (the 2D model is tcallus.poro.ramp.PoroelasticModel)")
        if stab_factor < 0:
            raise ValueError(f"stab_factor={stab_factor} must be >= 0")
        self.grid = grid
        self.bc = bc
        self._set_materials(E, nu, perm, alpha, storage)
        self.stab_factor = float(stab_factor)
        if solver is None:
            from ..linsolve.direct.solver import DirectSolver

            solver = DirectSolver()  # multifrontal on the grid's 3D nested dissection
        self.solver = solver
        self.version = 0
        self._scatter = None
        self._prepared = None
        self._woodbury = None
        self._dofs()
        self._assemble()

    def _set_materials(self, E, nu, perm, alpha, storage) -> None:
        ne = self.grid.n_elements

        def per_element(v, name):
            a = np.broadcast_to(np.asarray(v, dtype=float).ravel() if np.ndim(v) else
                                np.asarray(v, dtype=float), (ne,)).copy()
            if not np.all(np.isfinite(a)):
                raise ValueError(f"StructuredPoroModel: {name} has non-finite values")
            return a

        self.E, self.nu = per_element(E, "E"), per_element(nu, "nu")
        self.perm, self.alpha = per_element(perm, "perm"), per_element(alpha, "alpha")
        self.storage = per_element(storage, "storage")

    # assembly ---------------------------------------------------------------
    def element_matrices(self) -> dict[str, np.ndarray]:
        """Ke (n, 24, 24), Qe (n, 24, 8), He, Le, Me (n, 8, 8) of the n active elements
        (in flat element order) from the Taichi kernel."""
        from ..runtime import ensure_init
        from . import hex8

        ensure_init()
        g = self.grid
        act = np.flatnonzero(g.active.ravel()).astype(np.int32)
        ne = act.size
        lam, mu = lame(self.E, self.nu)
        out = {"Ke": np.zeros((ne, 24, 24)), "Qe": np.zeros((ne, 24, 8))}
        for k in ("He", "Le", "Me"):
            out[k] = np.zeros((ne, 8, 8))
        if ne == 0:
            return out
        hex8.element_matrices(*g.axes, act,
                              np.ascontiguousarray(lam, dtype=float),
                              np.ascontiguousarray(mu, dtype=float), self.perm, self.alpha,
                              self.storage, self.stab_factor, out["Ke"], out["Qe"], out["He"],
                              out["Le"], out["Me"])
        return out

    def _assemble(self) -> None:
        """The free blocks Kf, Qf, Hf, Lf, Mf from the element matrices, through scatter
        plans made once per model (a new set of materials costs one element kernel and
        five bincounts)."""
        # the element matrices (3.1 kB per unknown) are not kept: the blocks are what the
        # solvers read; the element-by-element forms below recompute them (one kernel)
        mats = self.element_matrices()
        if self._scatter is None:
            from .assembly import ElementScatter

            ed = self._element_dofs  # [u | p] numbering, -1 prescribed
            ud, pd = ed[:, :24], np.where(ed[:, 24:] >= 0, ed[:, 24:] - self.n_u, -1)
            nu, npr = self.n_u, self.n_p

            def plan(rows, cols, shape):
                return ElementScatter(np.repeat(rows, cols.shape[1], axis=1).ravel(),
                                      np.tile(cols, (1, rows.shape[1])).ravel(), shape)

            self._scatter = {"K": plan(ud, ud, (nu, nu)), "Q": plan(ud, pd, (nu, npr)),
                             "P": plan(pd, pd, (npr, npr))}
        sc = self._scatter
        self.Kf = sc["K"].build(mats["Ke"])
        self.Qf = sc["Q"].build(mats["Qe"])
        self.Hf, self.Lf, self.Mf = (sc["P"].build(mats[k]) for k in ("He", "Le", "Me"))
        self._LM = (self.Lf + self.Mf).tocsr()  # the pressure history term of every step
        self.version += 1

    def _full(self, name: str) -> sp.csr_matrix:
        """A block over every node's unknowns, prescribed ones included (K, Q: 3 per node;
        H, L, M: 1), from the element matrices: for verification (patch tests)."""
        g = self.grid
        nn = g.n_nodes
        act = g.active.ravel()
        en = g.element_nodes()[act]
        udof = (3 * en[:, :, None] + np.arange(3)).reshape(-1, 24)
        rows, cols = {"K": (udof, udof), "Q": (udof, en)}.get(name, (en, en))
        shape = (3 * nn if rows is udof else nn, 3 * nn if cols is udof else nn)
        Me = self.element_matrices()[name + "e"]
        r = np.repeat(rows, cols.shape[1], axis=1).ravel()
        c = np.tile(cols, (1, rows.shape[1])).ravel()
        return sp.csr_matrix((Me.ravel(), (r, c)), shape=shape)

    K = property(lambda self: self._full("K"), doc="the whole stiffness (3 n_nodes)^2, N/mm")
    Q = property(lambda self: self._full("Q"), doc="the whole coupling (3 n_nodes x n_nodes)")
    H = property(lambda self: self._full("H"), doc="the whole permeability block")
    L = property(lambda self: self._full("L"), doc="the whole stabilisation block")
    M = property(lambda self: self._full("M"), doc="the whole storage block")

    def set_materials(self, *, E, nu, perm, alpha=None, storage=None) -> None:
        """New element materials (as the constructor's; ``alpha``, ``storage`` None: kept);
        the step systems that follow carry a new ``version``, so a solver sets up again."""
        self._set_materials(E, nu, perm, self.alpha if alpha is None else alpha,
                            self.storage if storage is None else storage)
        self._assemble()

    def _dofs(self) -> None:
        g = self.grid
        nodes = g.active_nodes()
        free_u = np.repeat(nodes, 3)
        for (axis, side), comps in self.bc.fixed.items():
            on = g.boundary_nodes(axis, side)
            for c in comps:
                if c not in (0, 1, 2):
                    raise ValueError(f"StructuredBC.fixed: component {c} (allowed 0, 1, 2)")
                free_u[3 * np.flatnonzero(on) + c] = False
        for node, c in self.bc.fixed_nodes:
            free_u[3 * int(node) + int(c)] = False
        free_p = nodes.copy()
        for axis, side in self.bc.drained:
            free_p &= ~g.boundary_nodes(axis, side)
        if self.bc.drained_nodes is not None:
            free_p &= ~np.asarray(self.bc.drained_nodes, dtype=bool)
        # tied groups: the first free component of each carries the group's unknown
        follower = np.full(3 * g.n_nodes, -1, dtype=np.int64)  # tied dof -> its leader dof
        for group in self.bc.tied:
            dofs = 3 * np.asarray(group)[:, 0] + np.asarray(group)[:, 1]
            dofs = dofs[free_u[dofs]]
            if dofs.size > 1:
                follower[dofs[1:]] = dofs[0]
                free_u[dofs[1:]] = False
        self.u_index = np.flatnonzero(free_u)
        self.p_index = np.flatnonzero(free_p)
        F = np.zeros(3 * g.n_nodes)
        loads = [(*g.boundary_faces(axis, side), comp, value)
                 for (axis, side), comp, value in self.bc.traction]
        for faces, area, comp, value in [*loads, *self.bc.face_tractions]:
            share = np.repeat(area / faces.shape[1], faces.shape[1])  # exact for Q1
            if np.ndim(value) == 0:
                np.add.at(F, 3 * faces.ravel() + int(comp), float(value) * share)
            else:  # a traction per face (MPa), e.g. the shear stress of a torque
                v = np.repeat(np.broadcast_to(np.asarray(value, dtype=float),
                                              (faces.shape[0],)), faces.shape[1])
                np.add.at(F, 3 * faces.ravel() + int(comp), v * share)
        # every nodal displacement component's unknown (-1: prescribed), the tied ones
        # their leader's
        u_dofs = np.full(3 * g.n_nodes, -1, dtype=np.int64)
        u_dofs[self.u_index] = np.arange(self.u_index.size)
        tied = np.flatnonzero(follower >= 0)
        u_dofs[tied] = u_dofs[follower[tied]]
        self._u_dofs = u_dofs
        # the sliding interface's own unknowns, after the nodes' (n_u counts them)
        slide_dofs = np.full(g.n_nodes, -1, dtype=np.int64)
        self._n_slide = 0
        if self.bc.slide is not None:
            s_nodes, _, s_comp = self.bc.slide
            cand = np.flatnonzero(np.asarray(s_nodes, dtype=bool))
            cand = cand[u_dofs[3 * cand + int(s_comp)] >= 0]  # free there
            slide_dofs[cand] = self.u_index.size + np.arange(cand.size)
            self._n_slide = int(cand.size)
        self.unit_load = self.to_unknowns(F)
        self.spring_vectors = np.array([self.to_unknowns(g) for g, _ in self.bc.springs]
                                       ).reshape(-1, self.n_u)
        self.spring_stiffness = np.array([float(k) for _, k in self.bc.springs])
        if np.any(~(self.spring_stiffness > 0)) or not np.all(np.isfinite(self.spring_stiffness)):
            raise ValueError("StructuredBC.springs: stiffnesses must be finite and > 0")

        pi = self.p_index
        # the node grid behind the unknowns, for the direct solver's nested dissection:
        # per node its u_x, u_y, u_z unknowns, then its pressure (n_u + index), -1 if none
        n_u = self.n_u
        node_dofs = np.full((g.n_nodes, 5 if self._n_slide else 4), -1, dtype=np.int64)
        node_dofs[:, :3] = u_dofs.reshape(-1, 3)
        if self._n_slide:  # the sliding unknowns beside their node's (direct solver only)
            node_dofs[:, 3] = slide_dofs
        node_dofs[pi, -1] = n_u + np.arange(pi.size)
        self.hints = GridHints(axes=tuple(g.axes), node_dofs=node_dofs, active=nodes)
        # each active element's 24 u and 8 p unknowns in [u | p] numbering (-1 prescribed)
        p_dofs = np.full(g.n_nodes, -1, dtype=np.int64)
        p_dofs[pi] = n_u + np.arange(pi.size)
        en = g.element_nodes()[g.active.ravel()]
        ud = u_dofs[(3 * en[:, :, None] + np.arange(3)).reshape(-1, 24)]
        if self._n_slide:  # the sliding elements take their own unknowns at the interface
            _, s_elems, s_comp = self.bc.slide
            rows = np.flatnonzero(np.asarray(s_elems, dtype=bool).ravel()[g.active.ravel()])
            own = slide_dofs[en[rows]]  # (n, 8)
            cols = ud[rows][:, int(s_comp)::3]
            ud[rows, int(s_comp)::3] = np.where(own >= 0, own, cols)
        self._element_dofs = np.concatenate([ud, p_dofs[en]], axis=1)

    def to_unknowns(self, nodal: np.ndarray) -> np.ndarray:
        """A nodal displacement-sized vector (loads, or the g of g . u; (n_nodes, 3) or
        flat) on the displacement unknowns: summed over the components that share one."""
        v = np.asarray(nodal, dtype=float).ravel()
        ok = self._u_dofs >= 0
        return np.bincount(self._u_dofs[ok], weights=v[ok], minlength=self.n_u)

    @property
    def n_u(self) -> int:
        """The displacement unknowns: the nodes' free components and the sliding ones."""
        return int(self.u_index.size + getattr(self, "_n_slide", 0))

    @property
    def n_p(self) -> int:
        return int(self.p_index.size)

    # time stepping ----------------------------------------------------------
    def step_system(self, dt: float) -> StepSystem:
        C = (dt * self.Hf + self._LM).tocsr()
        return StepSystem(K=self.Kf, Q=self.Qf, C=C, hints=self.hints,
                          schur_mass=self.schur_mass, structure=("structured", id(self)),
                          version=self.version, dt=dt, elements=lambda: self.element_blocks(dt),
                          operator=lambda: self.step_operator(dt))

    def step_operator(self, dt: float):
        """The step matrix of ``dt`` (s) applied on the fly
        (:class:`~tcallus.poro.hex8_operator.HexStepOperator`, one per model)."""
        from .hex8_operator import HexStepOperator

        op = getattr(self, "_operator", None)
        if op is None:
            op = self._operator = HexStepOperator(self)
        op.load(self, dt)
        return op

    def schur_mass(self, modulus: str = "bulk", scale: float = 1.0) -> np.ndarray:
        """(n_p,): the lumped mass over the drained modulus, alpha^2 vol / (8 K_dr) per
        element node (1/MPa mm^3), K_dr = ``SCHUR_MODULI[modulus](lam, mu) / scale``: with
        C, the diagonal approximation of the pressure Schur complement (as the 2D
        :meth:`~tcallus.poro.assembly.PoroSystem.schur_mass`)."""
        from .assembly import SCHUR_MODULI

        if modulus not in SCHUR_MODULI:
            raise ValueError(f"schur modulus={modulus!r}; allowed: {', '.join(SCHUR_MODULI)}")
        g = self.grid
        act = g.active.ravel()
        lam, mu = lame(self.E, self.nu)
        vol = np.prod(np.meshgrid(*g.spacing(), indexing="ij"), axis=0).ravel()
        kdr = SCHUR_MODULI[modulus](lam[act], mu[act]) / scale
        w = vol[act] / 8.0 * self.alpha[act] ** 2 / kdr
        pd = self._element_dofs[:, 24:] - self.n_u
        ok = pd >= 0
        out = np.zeros(self.n_p)
        np.add.at(out, pd[ok], np.repeat(w[:, None], 8, axis=1)[ok])
        return out

    def element_blocks(self, dt: float) -> ElementBlocks:
        """The step matrix of ``dt`` (s) element by element: per active hexahedron
        [[K_e, -Q_e], [-Q_e^T, -(dt H_e + L_e + M_e)]] (32 x 32: u_x, u_y, u_z of the
        eight nodes, then their eight pressures) and its global unknowns."""
        m = self.element_matrices()
        Ke, Qe = m["Ke"], m["Qe"]
        A = np.zeros((Ke.shape[0], 32, 32))
        A[:, :24, :24] = Ke
        A[:, :24, 24:] = -Qe
        A[:, 24:, :24] = -Qe.transpose(0, 2, 1)
        A[:, 24:, 24:] = -(dt * m["He"] + m["Le"] + m["Me"])
        return ElementBlocks(matrices=A, dofs=self._element_dofs)

    def run(self, times: Sequence[float], load_factors: Sequence[float],
            record: Callable[[float, np.ndarray], object] | None = None) -> list:
        """Backward Euler from the unloaded state at t = 0 through ``times`` (s), the
        tractions scaled by ``load_factors``; returns ``record(t, x)`` of every step (x =
        [u free dofs, p free dofs]), or the states."""
        x = np.zeros(self.n_u + self.n_p)
        t_prev = 0.0
        out = []
        for t, f in zip(times, load_factors):
            dt = float(t) - t_prev
            if not dt > 0:
                raise ValueError(f"StructuredPoroModel.run: times must increase (dt = {dt})")
            ready = self._prepared  # (solver, version, dt) of the last set-up
            if (ready is None or ready[0] is not self.solver or ready[1] != self.version
                    or abs(ready[2] - dt) > 1e-12 * dt):
                # one set-up per solver, materials and step length (equal steps of a ramp
                # differ by round-off)
                self.solver.prepare(self.step_system(dt))
                self._prepared = (self.solver, self.version, dt)
                self._woodbury = self._spring_correction()
            u, p = x[:self.n_u], x[self.n_u:]
            rhs = np.concatenate([float(f) * self.unit_load,
                                  -(self.Qf.T @ u) - self._LM @ p])
            x = self._solve_with_springs(rhs)
            out.append(record(float(t), x) if record else x.copy())
            t_prev = float(t)
        self.last_state = x
        return out

    def run_controlled(self, times: Sequence[float], targets: Sequence[float],
                       g: np.ndarray) -> tuple[list, np.ndarray]:
        """Backward Euler from rest with the load scaled each step so that the
        generalised displacement ``g . u`` (``g``: over the nodal displacements,
        (n_nodes, 3)) equals ``targets`` (displacement control); returns the states and
        the load factors found (the reaction, in units of the unit load). Each step: two
        solves with the same set-up, x = x_0 + F x_1 (the system is linear)."""
        gf = self.to_unknowns(g)
        x = np.zeros(self.n_u + self.n_p)
        t_prev, out, factors = 0.0, [], []
        unit = np.concatenate([self.unit_load, np.zeros(self.n_p)])
        x1 = None
        for t, target in zip(times, targets):
            dt = float(t) - t_prev
            if not dt > 0:
                raise ValueError(f"StructuredPoroModel.run_controlled: times must increase "
                                 f"(dt = {dt})")
            ready = self._prepared
            if (x1 is None or ready is None or ready[0] is not self.solver
                    or ready[1] != self.version or abs(ready[2] - dt) > 1e-12 * dt):
                self.solver.prepare(self.step_system(dt))
                self._prepared = (self.solver, self.version, dt)
                self._woodbury = self._spring_correction()
                x1 = self._solve_with_springs(unit)  # the response to the unit load
            u, p = x[:self.n_u], x[self.n_u:]
            x0 = self._solve_with_springs(np.concatenate([np.zeros(self.n_u),
                                                          -(self.Qf.T @ u) - self._LM @ p]))
            F = (float(target) - gf @ x0[:self.n_u]) / (gf @ x1[:self.n_u])
            x = x0 + F * x1
            out.append(x.copy())
            factors.append(F)
            t_prev = float(t)
        self.last_state = x
        return out, np.array(factors)

    def _spring_correction(self):
        """(Z = A^-1 G, the capacitance (S^-1 + G^T Z)^-1) of the springs for the prepared
        step matrix A, G = [g; 0] per spring; None without springs (one extra solve per
        spring and set-up)."""
        V = self.spring_vectors
        if not V.shape[0]:
            return None
        G = np.zeros((self.n_u + self.n_p, V.shape[0]))
        G[:self.n_u] = V.T
        Z = np.stack([self.solver.solve(G[:, i]) for i in range(G.shape[1])], axis=1)
        cap = np.diag(1.0 / self.spring_stiffness) + G[:self.n_u].T @ Z[:self.n_u]
        return Z, np.linalg.inv(cap)

    def _solve_with_springs(self, rhs: np.ndarray) -> np.ndarray:
        """(A + G S G^T)^-1 rhs by the Woodbury identity (A^-1 rhs without springs)."""
        x = self.solver.solve(rhs)
        if self._woodbury is None:
            return x
        Z, cap = self._woodbury
        return x - Z @ (cap @ (self.spring_vectors @ x[:self.n_u]))

    def spring_forces(self, x: np.ndarray) -> np.ndarray:
        """Each spring's generalised force k q (N, or N mm for a rotation) in the state x."""
        return self.spring_stiffness * (self.spring_vectors @ x[:self.n_u])

    def stimuli(self, x: np.ndarray, porosity=0.8, velocity: str = "interstitial") -> dict:
        """Per-element stimuli at the centroid (flat arrays of ``grid.n_elements``; void
        elements 0), the keys of the 2D model's :func:`tcallus.poro.stimuli.compute_stimuli`
        with Cartesian strain components: eps_xx, eps_yy, eps_zz, eps_xy, eps_yz, eps_xz
        (tensor shear), principal strains eps_1 >= eps_2 >= eps_3, eps_vol, the
        octahedral shear strain, darcy_flux_um_s (|k grad p|), interstitial_velocity_um_s
        (over ``porosity``), fluid_velocity_um_s (the one ``velocity`` names),
        pore_pressure_mpa and hydrostatic_stress_mpa (total stress, tension positive)."""
        from ..runtime import ensure_init
        from . import hex8
        from .stimuli import octahedral_shear_strain, velocity_stimulus

        fluid = velocity_stimulus(velocity)
        ensure_init()
        g = self.grid
        u, p = self.nodal(x)
        c = np.zeros((g.n_elements, 10))
        act = g.active.ravel()
        hex8.centroid_fields(*g.axes, act.astype(np.int32), np.ascontiguousarray(u), p,
                             g.element_nodes(), c)
        exx, eyy, ezz, exy, eyz, exz, pc, gx, gy, gz = c.T
        T = np.stack([np.stack([exx, exy, exz], -1), np.stack([exy, eyy, eyz], -1),
                      np.stack([exz, eyz, ezz], -1)], -2)
        e3, e2, e1 = np.linalg.eigvalsh(T).T  # ascending
        darcy = np.sqrt(gx ** 2 + gy ** 2 + gz ** 2) * self.perm * 1e3  # mm/s -> um/s
        phi = np.broadcast_to(np.asarray(porosity, float), darcy.shape)
        inter = np.where(act, darcy / np.where(act, phi, 1.0), 0.0)
        lam, mu = lame(self.E, self.nu)
        ev = exx + eyy + ezz
        out = {"eps_xx": exx, "eps_yy": eyy, "eps_zz": ezz, "eps_xy": exy, "eps_yz": eyz,
               "eps_xz": exz, "eps_1": e1, "eps_2": e2, "eps_3": e3, "eps_vol": ev,
               "octahedral_shear_strain": np.where(act, octahedral_shear_strain(e1, e2, e3), 0.0),
               "darcy_flux_um_s": np.where(act, darcy, 0.0), "interstitial_velocity_um_s": inter,
               "pore_pressure_mpa": pc,
               "hydrostatic_stress_mpa": np.where(act, (3 * lam + 2 * mu) * ev / 3.0
                                                  - self.alpha * pc, 0.0)}
        out["fluid_velocity_um_s"] = out[fluid]
        return out

    def nodal(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u (n_nodes, 3), p (n_nodes,)) with the fixed and drained values (0) filled in."""
        g = self.grid
        u = np.zeros(3 * g.n_nodes)
        ok = self._u_dofs >= 0
        u[ok] = x[:self.n_u][self._u_dofs[ok]]
        p = np.zeros(g.n_nodes)
        p[self.p_index] = x[self.n_u:]
        return u.reshape(-1, 3), p
