"""The 3D structured grid (tcallus.grids), the hexahedral Q1-Q1 element (tcallus.poro.hex8)
and the u-p model on it (tcallus.poro.structured_model); the verification cases
``hex_patch`` and ``terzaghi_3d`` run in tests/test_verify_cases.py with every case."""
import numpy as np
import pytest

from tcallus.grids import StructuredGrid
from tcallus.poro.structured_model import StructuredBC, StructuredPoroModel
from tcallus.verify import column3d as c3


def _grid():
    return StructuredGrid((np.array([0.0, 0.4, 1.0]), np.array([0.0, 0.25, 0.5, 1.5]),
                           np.array([0.0, 1.0, 1.2])))


def test_grid_tables():
    g = _grid()
    assert (g.ndim, g.shape, g.node_shape, g.n_elements, g.n_nodes) == (3, (2, 3, 2), (3, 4, 3), 12, 36)
    en = g.element_nodes()
    X = g.node_coordinates()
    # local node a sits at the offset bits (a & 1, a >> 1 & 1, a >> 2 & 1) of element (0, 0, 0)
    for a in range(8):
        np.testing.assert_array_equal(X[en[0, a]], [g.axes[d][(a >> d) & 1] for d in range(3)])
    faces, area = g.boundary_faces(2, 1)
    assert faces.shape == (6, 4) and area.sum() == pytest.approx(1.0 * 1.5)
    assert np.all(X[faces.ravel(), 2] == 1.2)
    assert g.boundary_nodes(0, 0).sum() == 12
    g2 = StructuredGrid((np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0])))
    assert g2.ndim == 2 and g2.element_nodes().shape == (2, 4)


@pytest.mark.parametrize("axes, active, words", [
    ((np.array([0.0, 1.0]),), None, "2 or 3"),
    ((np.array([0.0, 1.0]), np.array([0.0, 0.0])), None, "strictly increasing"),
    ((np.array([0.0, 1.0]), np.array([0.0, 1.0])), np.ones((2, 1), bool), "active mask"),
])
def test_grid_bad_input(axes, active, words):
    with pytest.raises(ValueError, match=words):
        StructuredGrid(axes, active)


def test_element_matrices_invariants():
    g = StructuredGrid((np.array([0.0, 0.7]), np.array([0.0, 0.3]), np.array([0.0, 1.1])))
    m = StructuredPoroModel(g, StructuredBC(), E=2.0, nu=0.3, perm=0.5, storage=0.1)
    e = m.element_matrices()
    K = e["Ke"][0]
    for name in ("Ke", "He", "Le", "Me"):
        np.testing.assert_allclose(e[name][0], e[name][0].T, rtol=0, atol=1e-14 * abs(e[name][0]).max())
    w = np.linalg.eigvalsh(K)
    assert np.sum(np.abs(w) < 1e-12 * w.max()) == 6 and w.min() > -1e-12 * w.max()  # 6 rigid modes
    assert np.abs(e["He"][0].sum(axis=1)).max() < 1e-14  # a constant pressure has no flux
    assert np.abs(e["Le"][0].sum(axis=1)).max() < 1e-14
    assert e["Me"][0].sum() == pytest.approx(0.1 * 0.7 * 0.3 * 1.1, rel=1e-13)
    # Q^T of a uniform expansion u = x: div u = 3, so Q^T u = 3 int N_p dV
    X = g.node_coordinates()[g.element_nodes()[0]]
    Qt_u = e["Qe"][0].T @ X.ravel()
    np.testing.assert_allclose(Qt_u, 3 * e["Me"][0].sum(axis=1) / 0.1, rtol=1e-13)


def test_patch_checks_are_exact():
    r = c3.hex_patch()
    assert r["affine"] < 1e-12 and r["rigid"] < 1e-14 and r["coupling"] < 1e-12


def test_drained_column_settles_by_the_aggregate_modulus():
    """k huge: the column is drained at once, settlement sigma0 h / H_A exactly (Q1 is
    exact for the linear displacement)."""
    E, nu, h, s0 = 3.0, 0.25, 2.0, 0.5
    model = c3.column_model(6, E=E, nu=nu, k=1e9, h=h, sigma0=s0)
    top = np.flatnonzero(model.grid.boundary_nodes(2, 1))
    (x,) = model.run([1.0], [1.0])
    u, p = model.nodal(x)
    H_A = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    assert -u[top, 2].mean() == pytest.approx(s0 * h / H_A, rel=1e-8)
    assert np.abs(p).max() < 1e-8 * s0
    assert np.abs(u[:, :2]).max() < 1e-12  # rollers: no lateral motion


def test_column_equals_the_axisymmetric_column_and_converges():
    p = {"E": 1.0, "nu": 0.3, "k": 1e-12, "size": 1.0, "load": 1.0, "steps": 60, "grid": 16,
         "stab_factor": 0.25, "solver": "direct"}
    r = c3.terzaghi_3d(p)
    assert r["vs_2d"] < 1e-10
    (ep4, ew4), (ep8, ew8), (ep16, ew16) = r["spatial"]
    assert ep16 < ep8 < ep4 and ew16 < ew8 < ew4
    assert r["order_p"] > 1.8


def test_structured_model_bad_input():
    g2 = StructuredGrid((np.array([0.0, 1.0]), np.array([0.0, 1.0])))
    with pytest.raises(ValueError, match="needs 3"):
        StructuredPoroModel(g2, StructuredBC(), E=1.0, nu=0.3, perm=1.0)
    g = StructuredGrid((np.array([0.0, 1.0]),) * 3)
    with pytest.raises(ValueError, match="component 3"):
        StructuredPoroModel(g, StructuredBC(fixed={(0, 0): (3,)}), E=1.0, nu=0.3, perm=1.0)
    with pytest.raises(ValueError, match="axis 5"):
        StructuredPoroModel(g, StructuredBC(drained=[(5, 0)]), E=1.0, nu=0.3, perm=1.0)
    with pytest.raises(ValueError, match="non-finite"):
        StructuredPoroModel(g, StructuredBC(), E=np.nan, nu=0.3, perm=1.0)
