"""Step matrices and linear solvers on a small heterogeneous callus model."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tcallus.healing import geometry as geo
from tcallus.poro.assembly import ElementMaterials, PoroSystem
from tcallus.poro.dofs import BoundaryConditions, traction_load_vector
from tcallus.poro.ramp import PoroelasticModel, ramp_history
from tcallus.linsolve.base import SolverError
from tcallus.linsolve.registry import make_solver

K_SI = 1e12  # m^4/(N s) -> mm^4/(N s)
DT = 0.5 / 3


def callus_case(h):
    cm = geo.build_callus_model(h=h)
    g = cm.grid
    reg = cm.region.ravel()
    ne = g.n_elements
    E, nu = np.ones(ne), np.full(ne, 0.17)          # callus: 1 MPa, 0.17
    k, por = np.full(ne, 1e-14 * K_SI), np.full(ne, 0.8)
    c = reg == geo.CORTEX
    E[c], nu[c], k[c], por[c] = 20000.0, 0.3, 1e-17 * K_SI, 0.04
    E[reg == geo.MARROW] = 2.0
    E[reg == geo.VOID] = 0.0                          # void: ignored by validation
    mat = ElementMaterials(E, nu, k, por)
    bc = BoundaryConditions(fix_ur=cm.axis_nodes, fix_uz=cm.symmetry_nodes,
                            drained=cm.drained_nodes, load_mode="traction",
                            load_faces=cm.load_faces)
    return cm, bc, mat


@pytest.fixture(scope="module")
def small():
    """h = 3 mm: 8 x 12 elements, 269 unknowns (dense linear algebra is cheap)."""
    cm, bc, mat = callus_case(3.0)
    system = PoroSystem(cm.grid, bc)
    system.set_materials(mat)
    f = traction_load_vector(cm.grid, bc, system.dofs, 500.0)
    rhs = system.rhs(f, np.zeros(system.n))
    return cm, bc, mat, system, rhs


@pytest.fixture(scope="module")
def ramp_direct(small):
    cm, bc, mat, _, _ = small
    t, f = ramp_history(500.0, 0.5, 3)
    model = PoroelasticModel(cm.grid, bc, mat, solver="direct")
    return t, f, model.run(t, f, record=lambda _, x: x.copy())


def test_model_is_heterogeneous(small):
    cm, _, _, system, _ = small
    E = system.materials.E[cm.grid.active.ravel()]
    assert E.max() / E.min() == pytest.approx(2e4)
    assert system.dofs.n_p > 0 and system.dofs.n_u > 0


def test_blocks_and_step_matrix_are_symmetric(small):
    *_, system, _ = small
    for name, A in (("K", system.K), ("H", system.H), ("L", system.L),
                    ("step", system.matrix(DT))):
        A = A.toarray()
        assert np.abs(A - A.T).max() <= 1e-12 * np.abs(A).max(), name
    A = system.matrix(DT).toarray()
    n_u = system.dofs.n_u
    assert np.allclose(A[:n_u, n_u:], -system.Q.toarray(), rtol=0, atol=0)


def test_stiffness_is_positive_definite(small):
    *_, system, _ = small
    K = system.K.toarray()
    lam = np.linalg.eigvalsh(K)
    assert lam[0] > 0
    # well separated from round-off although the modulus contrast is 2e4
    assert lam[0] > 1e-12 * lam[-1], (lam[0], lam[-1])
    # pressure block C = dt H + L is positive semi-definite and, with drained
    # nodes removed, definite
    C = system.pp_block(DT).toarray()
    assert np.linalg.eigvalsh(C)[0] > 0


def test_step_matrix_is_indefinite_saddle_point(small):
    *_, system, _ = small
    ev = np.linalg.eigvalsh(system.matrix(DT).toarray())
    assert (ev > 0).sum() == system.dofs.n_u and (ev < 0).sum() == system.dofs.n_p


def test_direct_equals_spsolve(small):
    *_, system, rhs = small
    s = make_solver("direct")
    s.prepare(system, DT)
    x = s.solve(rhs)
    A = system.matrix(DT).tocsc()
    # independent reference: scipy's SuperLU with its own COLAMD ordering and partial
    # pivoting, plus two steps of iterative refinement. The system is ill-conditioned
    # (stiffness and permeability contrasts); an unrefined spsolve differs from the
    # refined one by ~4e-9 here (8e-7 at h = 0.5 mm) while tcallus's nested-dissection
    # factorisation agrees with the refined reference to ~1e-11.
    lu = spla.splu(A)
    ref = lu.solve(rhs)
    for _ in range(2):
        ref = ref + lu.solve(rhs - A @ ref)
    assert np.linalg.norm(x - ref) <= 1e-9 * np.linalg.norm(ref)
    # residual of the assembled system
    r = system.matrix(DT) @ x - rhs
    assert np.linalg.norm(r) <= 1e-10 * np.linalg.norm(rhs)


@pytest.mark.parametrize("fused", [True, False], ids=["fused-cpu", "unfused-gpu-style"])
def test_jacobi_cg_matches_direct_over_a_ramp(small, ramp_direct, fused):
    cm, bc, mat, _, _ = small
    t, f, rd = ramp_direct
    solver = make_solver("jacobi-cg", fused=fused)
    model = PoroelasticModel(cm.grid, bc, mat, solver=solver)
    rj = model.run(t, f, record=lambda _, x: x.copy())
    assert solver._inner.fused is fused
    for xd, xj in zip(rd.records, rj.records):
        assert np.linalg.norm(xj - xd) <= 1e-6 * np.linalg.norm(xd)
    assert all(i > 0 for i in rj.iterations)


def test_jacobi_cg_tiny_inner_maxit_raises(small):
    *_, system, rhs = small
    s = make_solver("jacobi-cg", inner_maxit=5)
    s.prepare(system, DT)
    with pytest.raises(SolverError, match="did not converge"):
        s.solve(rhs)


def test_jacobi_cg_tiny_outer_maxit_raises(small):
    *_, system, rhs = small
    s = make_solver("jacobi-cg", maxit=2)
    s.prepare(system, DT)
    with pytest.raises(SolverError, match="Schur CG did not converge"):
        s.solve(rhs)


def test_jacobi_cg_warm_start_takes_fewer_iterations(small):
    *_, system, rhs = small
    s = make_solver("jacobi-cg")
    s.prepare(system, DT)
    x1 = s.solve(rhs)
    cold = s.last_iterations
    x2 = s.solve(rhs, x1)
    warm = s.last_iterations
    assert cold > 100
    assert warm < cold / 10, (cold, warm)
    assert np.linalg.norm(x2 - x1) <= 1e-8 * np.linalg.norm(x1)
    # prepare() caches on (system, materials version, dt)
    inner = s._inner
    s.prepare(system, DT)
    assert s._inner is inner


def test_zero_rhs_gives_zero_solution(small):
    *_, system, rhs = small
    for name in ("direct", "jacobi-cg"):
        s = make_solver(name)
        s.prepare(system, DT)
        assert np.all(s.solve(np.zeros_like(rhs)) == 0.0)
