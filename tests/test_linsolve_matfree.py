"""The matrix-free element operator (tcallus.linsolve.matfree) and the jacobi-cg solver
(MINRES, Jacobi-preconditioned) on it: the element blocks against the assembled step
matrix (2D axisymmetric and 3D hexahedral), the device product, diagonal and block norms
against scipy on the same discrete system, and the solves against a refined SuperLU."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tcallus.linsolve.base import SolverError
from tcallus.linsolve.matfree import ElementOperator, JacobiMinres
from tcallus.linsolve.registry import make_solver
from tcallus.poro.assembly import PoroSystem
from tcallus.poro.dofs import traction_load_vector
from tcallus.poro.ramp import PoroelasticModel, ramp_history
from tcallus.verify import column3d as c3
from test_poro_assembly import DT, callus_case


@pytest.fixture(scope="module")
def callus():
    """The step system of the heterogeneous callus (h = 2 mm) and the first ramp step's
    right-hand side."""
    cm, bc, mat = callus_case(2.0)
    system = PoroSystem(cm.grid, bc)
    system.set_materials(mat)
    f = traction_load_vector(cm.grid, bc, system.dofs, 500.0 / 3)
    return cm, bc, mat, system, system.step_system(DT), system.rhs(f, np.zeros(system.n))


@pytest.fixture(scope="module")
def column():
    """The 3D hexahedral Terzaghi column (2 x 2 x 8 elements) and a step right-hand side."""
    model = c3.column_model(8, E=1.0, nu=0.2, k=1e-2, h=1.0, sigma0=0.1)
    st = model.step_system(0.05)
    rhs = np.concatenate([model.unit_load, np.zeros(model.n_p)])
    return model, st, rhs


def refined(A, b):
    lu = spla.splu(A.tocsc())
    x = lu.solve(b)
    for _ in range(2):
        x = x + lu.solve(b - A @ x)
    return x


@pytest.mark.parametrize("which", ["callus", "column"])
def test_element_blocks_sum_to_the_assembled_step_matrix(which, request):
    st = request.getfixturevalue(which)[-2]
    A = st.matrix()
    E = st.element_blocks().matrix(st.n)
    assert abs(E - A).max() <= 1e-14 * abs(A).max()
    blocks = st.element_blocks()
    assert blocks.size == (12 if which == "callus" else 32)
    assert st.element_blocks() is blocks  # built once per step system


@pytest.mark.parametrize("which", ["callus", "column"])
def test_device_product_diagonal_and_block_norms_equal_scipy(which, request):
    st = request.getfixturevalue(which)[-2]
    A = st.matrix()
    op = ElementOperator(st.element_blocks(), st.n, st.n_u)
    rng = np.random.default_rng(3)
    x, b = rng.standard_normal(st.n), rng.standard_normal(st.n)
    y = op.matvec(x)
    assert np.abs(y - A @ x).max() <= 1e-13 * np.abs(A @ x).max()
    assert np.abs(op.diagonal() - A.diagonal()).max() <= 1e-14 * np.abs(A.diagonal()).max()
    op.put("x", x)
    op.put("b", b)
    ru, rp, su, sp = op.block_norms()
    n_u = st.n_u
    r = b - A @ x
    Kx = st.K @ x[:n_u]
    Qp = st.Q @ x[n_u:]
    assert ru == pytest.approx(np.linalg.norm(r[:n_u]), rel=1e-12)
    assert rp == pytest.approx(np.linalg.norm(r[n_u:]), rel=1e-12)
    assert su == pytest.approx(np.linalg.norm(Kx) + np.linalg.norm(Qp)
                               + np.linalg.norm(b[:n_u]), rel=1e-12)
    Qtu, Cp = st.Q.T @ x[:n_u], st.C @ x[n_u:]
    assert sp == pytest.approx(np.linalg.norm(Qtu) + np.linalg.norm(Cp)
                               + np.linalg.norm(b[n_u:]), rel=1e-12)
    assert op.nbytes > 8 * st.element_blocks().matrices.size


@pytest.mark.parametrize("fused", [True, False], ids=["fused-one-thread", "parallel-launches"])
@pytest.mark.parametrize("which", ["callus", "column"])
def test_jacobi_minres_matches_refined_superlu(which, fused, request):
    *_, st, b = request.getfixturevalue(which)
    x_ref = refined(st.matrix(), b)
    s = JacobiMinres(fused=fused)
    s.prepare(st)
    x = s.solve(b)
    n_u = st.n_u
    for blk in (slice(0, n_u), slice(n_u, None)):
        err = np.abs(x[blk] - x_ref[blk]).max() / np.abs(x_ref[blk]).max()
        assert err < 1e-6, err
    assert s.last_iterations > 10
    # the same solve again: bitwise the same (fixed summation order)
    assert np.array_equal(s.solve(b), x)
    # started from its solution: converged before the first iteration
    s.solve(b, x)
    assert s.last_iterations == 0


def _ramp(callus, solver, steps):
    """The states of a ``steps``-step 500 N ramp on the callus with ``solver``."""
    cm, bc, mat, *_ = callus
    t, f = ramp_history(500.0, 0.5, steps)
    model = PoroelasticModel(cm.grid, bc, mat, solver=solver)
    return model.run(t, f, record=lambda _, x: x.copy())


def test_jacobi_minres_over_a_ramp_matches_direct(callus):
    rd = _ramp(callus, "direct", 4)
    solver = make_solver("jacobi-cg")
    rj = _ramp(callus, solver, 4)
    for xd, xj in zip(rd.records, rj.records):
        assert np.linalg.norm(xj - xd) <= 1e-6 * np.linalg.norm(xd)
    # the ramp's extrapolated starts save iterations over cold solves of the same steps
    assert solver.stats["setups"] == 1 and solver.stats["solves"] == 4


def test_jacobi_minres_limits_and_bad_systems(callus):
    *_, system, st, b = callus
    s = JacobiMinres(maxit=5)
    s.prepare(st)
    with pytest.raises(SolverError, match="jacobi-cg: no convergence in 5 MINRES iterations"):
        s.solve(b)
    s2 = JacobiMinres()
    s2.prepare(st)
    assert np.all(s2.solve(np.zeros(st.n)) == 0.0)
    with pytest.raises(ValueError, match="rtol"):
        JacobiMinres(rtol=0.0)
    # a new day (new materials, same structure): the operator is reused, the values replaced
    op = s2.op
    system.set_materials(callus[2])
    s2.prepare(system.step_system(DT))
    assert s2.op is op


# -- the on-the-fly step operator and mf-mg ----------------------------------------------------
def check_blocks(op, st, x, tol):
    """The operator's full product and its three blocks against the assembled ones."""
    n_u, n = st.n_u, st.n
    xu, xp = np.where(np.arange(n) < n_u, x, 0.0), np.where(np.arange(n) >= n_u, x, 0.0)
    z = np.zeros
    refs = {"full": (x, st.matrix() @ x),
            "u": (xu, np.concatenate([st.K @ x[:n_u], z(n - n_u)])),
            "p": (xp, np.concatenate([z(n_u), -(st.C @ x[n_u:])])),
            "coupling": (xp, np.concatenate([-(st.Q @ x[n_u:]), z(n - n_u)]))}
    for block, (inp, ref) in refs.items():
        y = op.matvec(inp, block)
        assert np.abs(y - ref).max() <= tol * np.abs(ref).max(), block


def test_on_the_fly_operator_equals_the_assembled_blocks(callus):
    from tcallus.poro.axisym_operator import AxisymStepOperator

    *_, system, _, _ = callus
    st = system.step_system(DT)  # (another test may have replaced the materials since)
    x = np.random.default_rng(5).standard_normal(st.n)
    op = st.step_operator()
    check_blocks(op, st, x, 1e-13)
    # the four colours make the parallel scatter add in the serial order: bitwise equal
    par = AxisymStepOperator(system, serial=False)
    par.load(system, DT)
    assert np.array_equal(par.matvec(x), op.matvec(x))


def test_mf_mg_over_a_ramp_matches_direct_with_flat_iterations(callus):
    rd = _ramp(callus, "direct", 5)
    solver = make_solver("mf-mg")
    rm = _ramp(callus, solver, 5)
    for xd, xm in zip(rd.records, rm.records):  # the default block tolerance 5e-8
        assert np.linalg.norm(xm - xd) <= 1e-5 * np.linalg.norm(xd)
    tight = _ramp(callus, make_solver("mf-mg", rtol=1e-10), 5)
    for xd, xm in zip(rd.records, tight.records):
        assert np.linalg.norm(xm - xd) <= 1e-8 * np.linalg.norm(xd)
    assert 0 < max(rm.iterations) < 60, rm.iterations
    # the day's projection history: later steps need fewer iterations than the first
    assert rm.iterations[-1] < rm.iterations[0]


def test_mf_mg_coarse_levels_in_the_taichi_kernels_match_scipy(callus):
    """``coarse`` fused / parallel: the V-cycles below the matrix-free finest level in the
    multigrid kernels (f32 level matrices) give the scipy form's states within the solver
    tolerance, in about as many iterations."""
    rd = _ramp(callus, make_solver("mf-mg", rtol=1e-10, coarse="scipy", coarse_size=40), 3)
    for form in ("fused", "parallel"):
        solver = make_solver("mf-mg", rtol=1e-10, coarse=form, coarse_size=40)
        rm = _ramp(callus, solver, 3)
        assert solver._store is not None and solver._coarse_ids == {"u": 0, "p": 1}
        for xd, xm in zip(rd.records, rm.records):
            assert np.linalg.norm(xm - xd) <= 1e-8 * np.linalg.norm(xd), form
        assert abs(sum(rm.iterations) - sum(rd.iterations)) <= 0.2 * sum(rd.iterations)
    with pytest.raises(ValueError, match="coarse"):
        make_solver("mf-mg", coarse="gpu")


def test_mf_mg_refuses_what_it_cannot_solve(callus):
    from tcallus.linsolve.base import StepSystem

    *_, system, _, _ = callus
    st = system.step_system(DT)
    bare = StepSystem(K=st.K, Q=st.Q, C=st.C, hints=st.hints, schur_mass=st.schur_mass,
                      structure="no-operator", dt=DT)
    with pytest.raises(SolverError, match="no matrix-free operator"):
        make_solver("mf-mg").prepare(bare)
    with pytest.raises(SolverError, match="grid hints"):
        make_solver("mf-mg").prepare(StepSystem(K=st.K, Q=st.Q, C=st.C, structure="x", dt=DT))
    with pytest.raises(ValueError, match="rtol"):
        make_solver("mf-mg", rtol=2.0)


def test_hex_on_the_fly_operator_equals_the_assembled_blocks():
    """The 3D operator on the voxelised callus (voids, drained nodes, face loads)."""
    from bench.common import random_voxel_model
    from tcallus.poro.hex8_operator import HexStepOperator

    _, model = random_voxel_model(3.0)
    rng = np.random.default_rng(8)
    st = model.step_system(0.05)
    x = rng.standard_normal(st.n)
    op = st.step_operator()
    check_blocks(op, st, x, 1e-12)
    par = HexStepOperator(model, serial=False)
    par.load(model, 0.05)
    y = par.matvec(x)
    # the colours make the parallel form deterministic (bitwise on repeat); it agrees with
    # the serial form to round-off (the two are compiled differently)
    assert np.array_equal(par.matvec(x), y)
    assert np.abs(y - op.matvec(x)).max() <= 1e-15 * np.abs(y).max()


def test_n_d_prolongations_reduce_to_the_2d_ones_and_coarsen_3d_grids():
    from tcallus.linsolve.multigrid.hierarchy import coarsen_level, coarsen_level_nd

    r, z = np.array([0.0, 0.5, 1.5, 2.0, 3.0, 4.5]), np.array([0.0, 1.0, 2.5, 3.0, 4.0])
    m = [np.arange(r.size * z.size), np.arange(r.size * z.size) + r.size * z.size]
    P2, (rc, zc, _, _) = coarsen_level(r, z, m)
    Pn, (axes, _, _) = coarsen_level_nd((r, z), m)
    assert (P2 != Pn).nnz == 0 and np.array_equal(axes[0], rc) and np.array_equal(axes[1], zc)
    # 3D: trilinear interpolation reproduces a linear field, and the grid shrinks
    ax = (np.linspace(0, 1, 5), np.linspace(0, 2, 7), np.array([0.0, 0.3, 1.0, 1.2, 2.0]))
    X = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    P3, (cax, _, _) = coarsen_level_nd(ax, [np.arange(X.shape[0])])
    Xc = np.stack(np.meshgrid(*cax, indexing="ij"), -1).reshape(-1, 3)
    lin = lambda p: 1.0 + p[:, 0] - 2.0 * p[:, 1] + 0.5 * p[:, 2]  # noqa: E731
    assert np.abs(P3 @ lin(Xc) - lin(X)).max() < 1e-13
    assert P3.shape == (X.shape[0], Xc.shape[0]) and Xc.shape[0] < X.shape[0] / 4


def test_mf_mg_on_the_3d_column_matches_direct():
    model = c3.column_model(16, E=1.0, nu=0.2, k=1e-2, h=1.0, sigma0=0.1)
    times = [0.05, 0.1, 0.15]
    xd = model.run(times, [1.0, 1.0, 1.0])
    model.solver = make_solver("mf-mg", rtol=1e-10)
    xm = model.run(times, [1.0, 1.0, 1.0])
    for a, b in zip(xm, xd):
        assert np.linalg.norm(a - b) <= 1e-8 * np.linalg.norm(b)
    assert 0 < model.solver.stats["iterations"] < 3 * 40


def test_mf_mg_device_vectors_precondition_as_the_host_form(callus):
    """The device form of the block preconditioner (:mod:`tcallus.linsolve.matfree.
    mf_mg_device`: the finest level's Chebyshev smoothing, the level-0 transfers and the
    coarse passes in kernels on device vectors) applies the host form's operator
    (coarse levels in the same store) to round-off."""
    *_, system, _, _ = callus
    st = system.step_system(DT)
    host = make_solver("mf-mg", coarse="parallel", coarse_size=40, vectors="host")
    dev = make_solver("mf-mg", coarse="parallel", coarse_size=40, vectors="device")
    for s in (host, dev):
        s.prepare(st)
        s._op = st.step_operator()
    assert host._device is None and dev._device is not None
    r = np.random.default_rng(3).standard_normal(st.n)
    want = host._precondition_block(r)
    d = dev._device
    d.put("s", r)
    d.precondition(dev, d.vec["s"], d.vec["z"])
    got = d.get("z")
    assert np.abs(got - want).max() <= 1e-11 * np.abs(want).max()
    # the block norms of the stopping rule
    x = np.random.default_rng(4).standard_normal(st.n)
    d.put("x", x)
    d.put("rhs", r)
    np.testing.assert_allclose(d.block_norms(dev), host._block_norms(x, r), rtol=1e-12)


def test_mf_mg_device_vectors_over_a_ramp_match_the_host_form(callus):
    """A ramp solved with the vectors on the device: the host form's states within the
    solver tolerance, about as many iterations; a constant number of vector copies a
    solve (the right-hand side and start in, the solution out, the projection's products)."""
    rh = _ramp(callus, make_solver("mf-mg", rtol=1e-10, coarse="parallel", coarse_size=40,
                                   vectors="host"), 4)
    solver = make_solver("mf-mg", rtol=1e-10, coarse="parallel", coarse_size=40,
                         vectors="device")
    rd = _ramp(callus, solver, 4)
    for xh, xd in zip(rh.records, rd.records):
        assert np.linalg.norm(xd - xh) <= 1e-8 * np.linalg.norm(xh)
    assert abs(sum(rd.iterations) - sum(rh.iterations)) <= 0.2 * sum(rh.iterations) + 2
    assert solver._device.host_copies == 3 * 4  # x0, rhs in; x out: per solve
    with pytest.raises(ValueError, match="vectors"):
        make_solver("mf-mg", vectors="gpu")


def test_mf_mg_device_vectors_on_the_3d_column():
    model = c3.column_model(16, E=1.0, nu=0.2, k=1e-2, h=1.0, sigma0=0.1)
    times = [0.05, 0.1, 0.15]
    xd = model.run(times, [1.0, 1.0, 1.0])
    model.solver = make_solver("mf-mg", rtol=1e-10, vectors="device", coarse_size=40)
    xm = model.run(times, [1.0, 1.0, 1.0])
    for a, b in zip(xm, xd):
        assert np.linalg.norm(a - b) <= 1e-8 * np.linalg.norm(b)
    assert model.solver._device is not None
