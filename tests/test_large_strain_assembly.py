"""The large-strain assembly by gather (tcallus.poro.gather_kernels): bitwise the
bincount scatter of the same element arrays (tcallus.poro.assembly._Scatter), run to
run identical, and within round-off of the oracle (tests/oracles/large_strain_reference:
an independent element kernel and assembly, the mechanics checked)."""
import numpy as np
import pytest
import scipy.sparse as sp

from tcallus.grid import AxisymGrid
from tcallus.poro import hyperelastic as hy
from tcallus.poro.assembly import ElementMaterials, PoroSystem
from tcallus.poro.dofs import BoundaryConditions, traction_load_vector
from tcallus.poro.large_strain import LargeStrain
from tcallus.poro.ramp import ramp_history
from tcallus.verify import large_strain as vl

from oracles.large_strain_reference import assemble_vector, element_dofs, reference_step

DT, FORCE = 0.125, 500.0


@pytest.fixture(scope="module")
def callus():
    """The coarse callus (traction load) at its 500 N small-strain state."""
    small, _ = vl.callus_model("small")
    times, forces = ramp_history(FORCE, 0.5, 4)
    x = small.run(times, forces).x
    s = small.system
    return s, traction_load_vector(s.grid, s.bc, s.dofs, 1.0), x


@pytest.fixture(scope="module")
def platen():
    """A non-uniform column under a rigid platen: the tied u_z dof gathers hundreds of
    contributions (4 per top element) per slot; a smooth state with strains of 5-10 %
    and a little noise."""
    g = AxisymGrid(np.linspace(0.0, 1.0, 41) ** 1.3, np.array([0.0, 0.21, 0.3, 0.55, 0.77, 1.0]))
    bc = BoundaryConditions(fix_ur=g.boundary_nodes("axis"), fix_uz=g.boundary_nodes("bottom"),
                            drained=g.boundary_nodes("outer"), load_mode="rigid",
                            load_nodes=g.boundary_nodes("top"))
    s = PoroSystem(g, bc)
    s.set_materials(ElementMaterials.uniform(g, E=1.0, nu=0.3, perm=1.0))
    R, Z = g.node_coords()
    rng = np.random.default_rng(3)
    ur = 0.05 * R * (1 + 0.3 * np.sin(3 * Z)) + 1e-3 * rng.uniform(-1, 1, R.shape)
    uz = -0.1 * Z * (1 + 0.2 * R ** 2) + 1e-3 * rng.uniform(-1, 1, R.shape)
    x = np.zeros(s.n)
    for dof, v in ((s.dofs.ur, ur), (s.dofs.uz, uz), (s.dofs.p, rng.uniform(0, 1, R.shape))):
        ok = dof >= 0
        x[dof[ok]] = v.ravel()[ok]  # the tied platen dof: the last node's u_z
    return s, traction_load_vector(g, bc, s.dofs, 1.0), x


def _form(case, solid):
    s, unit, x = case
    fo = LargeStrain(s, unit, solid=solid)
    fo.begin_step(0.7 * x, DT, FORCE)  # J - J_n and the Darcy term both active
    return fo, x


def _bincount(fo):
    """K, Q, C, G of the last tangent's element arrays by _Scatter.build (bincount)."""
    s, f = fo.system, fo.element_array
    H = s._sP.build(f("He"))
    return {"K": s._sK.build(fo.element_stiffness()), "Q": s._sQ.build(f("Qe")),
            "G": s._sQ.build(f("Ge")),
            "C": sp.csr_matrix((H.data + s.L.data, H.indices, H.indptr), shape=H.shape)}


def _blocks(fo, st):
    return {"K": st.K, "Q": st.Q, "C": st.C, "G": fo._Gt}


@pytest.mark.parametrize("case", ["callus", "platen"])
@pytest.mark.parametrize("solid", hy.SOLIDS)
def test_gather_is_the_bincount_bit_for_bit(case, solid, request):
    fo, x = _form(request.getfixturevalue(case), solid)
    st = fo.tangent(x)
    ref = _bincount(fo)
    for name, A in _blocks(fo, st).items():
        B = ref[name]
        assert np.array_equal(A.indptr, B.indptr) and np.array_equal(A.indices, B.indices), name
        assert np.array_equal(A.data, B.data), name  # 0 difference, not round-off
    if case == "platen":  # the tied dof's slots sum many contributions (by bincount)
        plan = fo._gather_plans()["K"]
        assert np.diff(plan.ptr).max() > 100 and plan.long_slots.size > 0
    else:  # the callus: every slot by the gather kernel
        assert all(p.long_slots.size == 0 for p in fo._gather_plans().values())
    res = fo.residual(x)
    f, n_u = fo.element_array, fo.n_u
    gu, gp = element_dofs(fo.system)
    n_p = fo.n - n_u
    fs, fp = assemble_vector(gu, f("fs"), n_u), assemble_vector(gu, f("fp"), n_u)
    mj, md = assemble_vector(gp, f("mj"), n_p), assemble_vector(gp, f("md"), n_p)
    L = fo.system.L
    Lp, Lpn = L @ x[n_u:], L @ fo._x_n[n_u:]
    fext = FORCE * fo.unit_load
    r = np.concatenate([fext - fs - fp, mj + md + Lp - Lpn])
    nrm = np.linalg.norm
    assert np.array_equal(res.r, r)
    assert res.scale_u == float(nrm(fs) + nrm(fp) + nrm(fext))
    assert res.scale_p == float(nrm(mj) + nrm(md) + nrm(Lp) + nrm(Lpn))


def test_gather_is_deterministic(callus):
    fo, x = _form(callus, "svk")
    fo.tangent(x)
    a, Ga = fo._current, fo._Gt  # the current tangent (tangent() may return the kept one)
    fo.tangent(x)
    b = fo._current
    for name in "KQC":
        assert np.array_equal(getattr(a, name).data, getattr(b, name).data)
        assert getattr(a, name).data is not getattr(b, name).data  # fresh arrays each call
    assert np.array_equal(Ga.data, fo._Gt.data)
    assert np.array_equal(fo.residual(x).r, fo.residual(x).r)


@pytest.mark.parametrize("case", ["callus", "platen"])
@pytest.mark.parametrize("solid", hy.SOLIDS)
def test_gather_path_is_the_oracle_to_round_off(case, solid, request):
    """The production kernel and gather against the oracle's own kernel, shape
    functions, J - 1, Lame parameters and assembly: the residual within round-off of
    its block scale (measured: u 3e-13, the 20 GPa cortex's stresses cancelling to the
    small load, p 1e-16), the matrices within 1e-14 of their largest entry (measured
    5e-16)."""
    new, x = _form(request.getfixturevalue(case), solid)
    s, unit, _ = request.getfixturevalue(case)
    ref = reference_step(s, unit, x, 0.7 * x, DT, FORCE, solid)
    rn = new.residual(x)
    n_u = new.n_u
    assert rn.scale_u == pytest.approx(ref.scale_u, rel=1e-13)
    assert rn.scale_p == pytest.approx(ref.scale_p, rel=1e-13)
    assert np.abs(rn.r[:n_u] - ref.r[:n_u]).max() <= 2e-12 * ref.scale_u
    assert np.abs(rn.r[n_u:] - ref.r[n_u:]).max() <= 1e-14 * ref.scale_p
    a = new.tangent(x)
    for name, A in _blocks(new, a).items():
        B = getattr(ref, name)
        assert abs(A - B).max() <= 1e-14 * np.abs(B.data).max(), name
    act = s.grid.active.ravel()
    assert np.abs(new.element_stiffness() - ref.element["Ke"])[act].max() \
        <= 1e-14 * np.abs(ref.element["Ke"]).max()
