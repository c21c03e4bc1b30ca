"""The matrix-level interface between a discretisation and its linear solvers.

A :class:`StepSystem` is the linear system of one time step (or one Newton
iteration of it)::

    A x = b,    A = [ K      -Q ]     x = [ u ]    K: n_u x n_u, symmetric positive definite
                    [ -Q^T   -C ]         [ p ]    C: n_p x n_p, symmetric positive (semi-)definite

with the unknowns ordered ``[u | p]``: n_u displacement-like unknowns first,
n_p pressure-like ones after. It carries what the solvers need besides the
blocks, all supplied by the discretisation so that no solver sees a material
law or a grid class:

* :class:`GridHints`: the structured node grid behind the unknowns (node
  coordinates per axis, the unknown of each node's field), for nested
  dissection and geometric multigrid;
* ``schur_mass(modulus, scale)``: the diagonal (length n_p) that turns C into
  a robust approximation of the pressure Schur complement C + Q^T K^-1 Q,
  S^ = C + diag(schur_mass) (see :meth:`tcallus.poro.assembly.PoroSystem.schur_mass`);
* ``elements``: the step matrix as a sum of element matrices
  (:class:`ElementBlocks`), for the matrix-free solvers
  (:mod:`tcallus.linsolve.matfree`): they apply A element by element and never
  see the global matrix;
* ``structure`` / ``version`` / ``dt``: what a solver caches by. Systems of the
  same ``structure`` share the sparsity pattern and the grid hints; ``version``
  changes whenever the values of K, Q or C change (a new tangent); ``dt`` (s)
  changes C only.

A :class:`LinearSolver` is prepared for a step system (factorisation,
multigrid hierarchy: done again only when :attr:`StepSystem.key` changes, so
a constant tangent is factorised once per day) and then solves right-hand
sides. A solver that fails raises :class:`SolverError`.
"""
from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp


class SolverError(RuntimeError):
    """A linear solve failed (no convergence, non-finite values)."""


@dataclass(frozen=True, eq=False)
class GridHints:
    """The structured node grid behind the unknowns.

    ``axes``: node coordinates along each grid axis (mm), nodes numbered in C
    order over ``tuple(a.size for a in axes)``; ``node_dofs`` (n_nodes,
    n_fields): the unknown of each node's field (displacement components
    first, then the pressure), -1 where the field is prescribed (no unknown);
    ``active`` (n_nodes,) bool: the node belongs to an active element (a
    node outside every active element has no unknowns); ``tied``: an unknown
    shared by several nodes (a rigid platen), -1 if none.
    """

    axes: tuple[np.ndarray, ...]
    node_dofs: np.ndarray
    active: np.ndarray
    tied: int = -1

    @property
    def shape(self) -> tuple[int, ...]:
        """Nodes along each axis."""
        return tuple(int(a.size) for a in self.axes)

    @property
    def n_fields(self) -> int:
        return int(self.node_dofs.shape[1])


@dataclass(frozen=True, eq=False)
class ElementBlocks:
    """The step matrix as a sum of element matrices, A = sum_e G_e^T A_e G_e.

    ``matrices`` (ne, m, m) float64: each element's step matrix in the signs of A
    ([[K_e, -Q_e], [-Q_e^T, -C_e]], local unknowns in any fixed order); ``dofs``
    (ne, m) int: the global unknown of each local one (in [u | p] numbering: < n_u
    a displacement, >= n_u a pressure), -1 where it is prescribed (its row and
    column dropped). An unknown shared by several nodes (a rigid platen) appears
    in every element that touches it. Only the elements that carry unknowns are
    listed.
    """

    matrices: np.ndarray
    dofs: np.ndarray

    @property
    def n_elements(self) -> int:
        return int(self.dofs.shape[0])

    @property
    def size(self) -> int:
        """Local unknowns per element (m)."""
        return int(self.dofs.shape[1])

    def matrix(self, n: int) -> sp.csr_matrix:
        """The assembled n x n matrix (a reference for tests; the matrix-free
        solvers never build it)."""
        d = np.asarray(self.dofs)
        m = d.shape[1]
        rows = np.repeat(d, m, axis=1).ravel()
        cols = np.tile(d, (1, m)).ravel()
        keep = (rows >= 0) & (cols >= 0)
        return sp.csr_matrix((np.asarray(self.matrices).ravel()[keep],
                              (rows[keep], cols[keep])), shape=(n, n))


@dataclass(eq=False)
class StepSystem:
    """The assembled linear system of one step (module docstring).

    ``K`` (n_u x n_u), ``Q`` (n_u x n_p), ``C`` (n_p x n_p): CSR blocks;
    ``full``: builds the full matrix [[K, -Q], [-Q^T, -C]] (CSR; a
    discretisation that keeps its pattern fixed returns the same ``indices``
    and ``indptr`` arrays every time, which the direct solver's symbolic
    analysis relies on); ``None``: built here with scipy.
    """

    K: sp.csr_matrix
    Q: sp.csr_matrix
    C: sp.csr_matrix
    hints: GridHints | None = None
    schur_mass: Callable[..., np.ndarray] | None = None
    structure: object = None
    version: int = 0
    dt: float = 0.0
    full: Callable[[], sp.csr_matrix] | None = None
    #: builds the element matrices of the step (:class:`ElementBlocks`); None: the
    #: discretisation supplies none (the matrix-free solvers refuse the system)
    elements: Callable[[], ElementBlocks] | None = None
    #: builds the matrix-free step operator: an object with ``matvec(x) -> A x`` (numpy,
    #: n entries), computing A on the fly from the geometry and materials; None: the
    #: discretisation has none (mf-mg refuses the system)
    operator: Callable[[], object] | None = None
    _matrix: sp.csr_matrix | None = field(default=None, repr=False)
    _elements: ElementBlocks | None = field(default=None, repr=False)

    @property
    def n_u(self) -> int:
        return int(self.K.shape[0])

    @property
    def n_p(self) -> int:
        return int(self.C.shape[0])

    @property
    def n(self) -> int:
        return self.n_u + self.n_p

    @property
    def key(self) -> tuple:
        """(structure, version, dt to 12 digits): the solvers' setup is reused
        while it stays the same (equal ramp steps share one setup)."""
        return (self.structure, self.version, float(f"{self.dt:.12g}"))

    def matrix(self) -> sp.csr_matrix:
        """The full step matrix (CSR, built once per step system)."""
        if self._matrix is None:
            if self.full is not None:
                self._matrix = self.full()
            else:
                self._matrix = sp.bmat([[self.K, -self.Q], [-self.Q.T, -self.C]],
                                       format="csr")
        return self._matrix

    def element_blocks(self) -> ElementBlocks:
        """The step matrix's element matrices (built once per step system)."""
        if self._elements is None:
            if self.elements is None:
                raise SolverError("this step system supplies no element matrices "
                                  "(elements); use a solver that takes the assembled "
                                  "matrix (direct, mg-gmres)")
            self._elements = self.elements()
        return self._elements

    def step_operator(self):
        """The matrix-free step operator (``operator``) set to this step system (the
        discretisation may share one operator object between its step systems and load
        the materials and dt of the one asked for: call this before using it)."""
        if self.operator is None:
            raise SolverError("this step system supplies no matrix-free operator "
                              "(operator); use a solver that takes the assembled matrix "
                              "(direct, mg-gmres)")
        return self.operator()

    def schur_approximation(self, modulus: str = "bulk", scale: float = 1.0) -> sp.csr_matrix:
        """S^ = C + diag(schur_mass(modulus, scale)) (n_p x n_p, CSR)."""
        if self.schur_mass is None:
            raise SolverError("this step system supplies no Schur-complement diagonal "
                              "(schur_mass); use a direct solver")
        return (self.C + sp.diags(self.schur_mass(modulus, scale))).tocsr()


class LinearSolver(ABC):
    """Solves the step systems of a run; subclasses implement ``_setup`` and ``_solve``.

    ``stats``: ``setup_s`` / ``solve_s`` (s), ``setups`` (how many times the
    system was set up: factorisations for a direct solver), ``solves`` and
    ``iterations`` (of an iterative solver, summed).
    """

    name = "?"

    def __init__(self):
        self.system: StepSystem | None = None
        self._key = None
        self.last_iterations = 0
        self.stats = {"setup_s": 0.0, "solve_s": 0.0, "iterations": 0, "solves": 0, "setups": 0}

    def prepare(self, system, dt: float | None = None) -> None:
        """(Re)build whatever depends on the matrix; cached per :attr:`StepSystem.key`.

        ``system``: a :class:`StepSystem`, or, with ``dt`` (s), a discretisation
        that builds them (``system.step_system(dt)``, e.g. a
        :class:`~tcallus.poro.assembly.PoroSystem`).
        """
        if dt is not None:
            system = system.step_system(dt)
        key = system.key
        if key == self._key:
            self.system = system
            return
        t0 = time.perf_counter()
        self.system = system
        self._setup(system)
        self._key = key
        self.stats["setup_s"] += time.perf_counter() - t0
        self.stats["setups"] += 1

    def solve(self, rhs: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """x with A x = rhs for the prepared system (``x0``: a starting guess for
        iterative solvers)."""
        t0 = time.perf_counter()
        x, its = self._solve(rhs, x0)
        self.stats["solve_s"] += time.perf_counter() - t0
        self.stats["iterations"] += its
        self.stats["solves"] += 1
        self.last_iterations = its
        if not np.all(np.isfinite(x)):
            raise SolverError(f"{self.name}: non-finite solution")
        return x

    def precondition(self, rhs: np.ndarray, single: bool = False) -> np.ndarray:
        """An approximation of A^-1 rhs for the prepared system, as the
        preconditioner of a Krylov method that checks its own residual (a
        non-linear formulation's Newton solve): by default :meth:`solve`.
        ``single``: allow a single-precision solve where the solver has one
        (:class:`~tcallus.linsolve.direct.solver.DirectSolver`: a relative error
        ~1e-7 at about half the cost). Counted in ``stats`` as a solve."""
        t0 = time.perf_counter()
        x = self._precondition(rhs, single)
        self.stats["solve_s"] += time.perf_counter() - t0
        self.stats["solves"] += 1
        if not np.all(np.isfinite(x)):
            raise SolverError(f"{self.name}: non-finite solution")
        return x

    def _precondition(self, rhs: np.ndarray, single: bool) -> np.ndarray:
        x, its = self._solve(rhs, None)
        self.stats["iterations"] += its
        self.last_iterations = its
        return x

    def close(self) -> None:
        """Release worker processes or devices (nothing by default)."""

    @abstractmethod
    def _setup(self, system: StepSystem) -> None: ...

    @abstractmethod
    def _solve(self, rhs: np.ndarray, x0: np.ndarray | None) -> tuple[np.ndarray, int]: ...
