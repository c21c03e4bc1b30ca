"""The step matrices of tcallus.poro.assembly on a small heterogeneous callus model:
symmetry, definiteness of the blocks, the saddle-point inertia.

``callus_case`` and ``small`` are shared with the solver tests (test_linsolve.py,
test_poro_newton.py)."""
import numpy as np
import pytest

from tcallus.healing import geometry as geo
from tcallus.poro.assembly import PoroSystem
from tcallus.poro.dofs import BoundaryConditions, traction_load_vector
from tcallus.verify.callus_case import contrast_materials

DT = 0.5 / 3


def callus_case(h):
    cm = geo.build_callus_model(h=h)
    mat = contrast_materials(cm)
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
