"""Geometric multigrid and the multigrid-preconditioned GMRES step solver."""
import numpy as np
import pytest

from bench.common import setup
from tcallus.grid import AxisymGrid
from tcallus.poro.assembly import ElementMaterials, PoroSystem
from tcallus.poro.dofs import BoundaryConditions
from tcallus.linsolve.auto import AutoSolver
from tcallus.linsolve.multigrid.gmres import MultigridGMRES
from tcallus.linsolve.multigrid.hierarchy import (Hierarchy, coarsen_axis, p_node_maps,
                                                  prolongations, u_node_maps)
from tcallus.poro.ramp import PoroelasticModel, ramp_history
from tcallus.linsolve.base import SolverError
from tcallus.linsolve.registry import make_solver

DT = 0.05


def callus_system(h):
    """The heterogeneous day-0 callus (1 MPa .. 20 GPa) at base spacing h (mm)."""
    case = setup(0, h=h)
    system = PoroSystem(case.grid, case.bc)
    system.set_materials(case.materials)
    return case, system


@pytest.fixture(scope="module")
def coarse():
    return callus_system(1.0)


@pytest.fixture(scope="module")
def fine():
    return callus_system(0.5)


def u_hierarchy(system, cycle=(2, 2)):
    maps, tied = u_node_maps(system.hints)
    Ps = prolongations(system.grid.r_nodes, system.grid.z_nodes, maps, tied, coarse_size=150)
    return Hierarchy(system.K, Ps, cycle)


def rel_diff(x, y, n_u):
    return max(np.abs(x[s] - y[s]).max() / np.abs(y[s]).max()
               for s in (slice(0, n_u), slice(n_u, None)))


def pcg(A, b, M, rtol=1e-8, maxit=200):
    x = np.zeros_like(b)
    r = b.copy()
    z = M(r)
    p = z.copy()
    rz = r @ z
    for it in range(1, maxit + 1):
        q = A @ p
        a = rz / (p @ q)
        x += a * p
        r -= a * q
        if np.linalg.norm(r) <= rtol * np.linalg.norm(b):
            return x, it
        z = M(r)
        rz, rz_old = r @ z, rz
        p = z + (rz / rz_old) * p
    raise AssertionError("PCG did not converge")


# ------------------------------------------------------------ prolongation
def test_axis_interpolation_follows_graded_coordinates():
    x = np.array([0.0, 1.0, 3.0, 3.5, 4.0, 10.0])
    keep, P = coarsen_axis(x)
    assert keep.tolist() == [0, 2, 4, 5]  # every other node, the last one kept
    xc = x[keep]
    assert np.allclose(P @ xc, x)  # linear functions are reproduced exactly
    assert np.allclose(P.sum(axis=1), 1.0)


def test_prolongation_drops_fixed_and_keeps_galerkin_spd(coarse):
    _, system = coarse
    maps, tied = u_node_maps(system.hints)
    Ps = prolongations(system.grid.r_nodes, system.grid.z_nodes, maps, tied, coarse_size=100)
    assert len(Ps) >= 2
    assert Ps[0].shape[0] == system.dofs.n_u
    for P in Ps:
        assert P.shape[1] < 0.5 * P.shape[0]
        assert P.min() >= 0 and np.all(np.asarray(P.sum(axis=1)).ravel() <= 1 + 1e-12)
        assert np.all(np.diff(P.indptr) > 0)  # every unknown is interpolated from somewhere
    h = Hierarchy(system.K, Ps)
    for A in h.As:
        np.linalg.cholesky(A.toarray())  # SPD on every level


def test_pressure_prolongation_excludes_drained_nodes(coarse):
    _, system = coarse
    Ps = prolongations(system.grid.r_nodes, system.grid.z_nodes,
                       p_node_maps(system.hints, system.dofs.n_u), -1, coarse_size=50)
    assert Ps[0].shape[0] == system.dofs.n_p
    assert all(P.shape[1] < P.shape[0] for P in Ps)


# ---------------------------------------------------------------- V-cycle
def test_vcycle_is_symmetric_positive_definite(coarse):
    _, system = coarse
    h = u_hierarchy(system)
    rng = np.random.default_rng(3)
    x, y = rng.standard_normal((2, system.dofs.n_u))
    Mx, My = h.vcycle(x), h.vcycle(y)
    assert abs(x @ My - y @ Mx) <= 1e-10 * np.linalg.norm(x) * np.linalg.norm(My)
    for v in rng.standard_normal((5, system.dofs.n_u)):
        assert v @ h.vcycle(v) > 0


def test_taichi_vcycle_matches_reference(coarse):
    _, system = coarse
    solver = MultigridGMRES(keep_reference=True, coarse_size=150)
    solver.prepare(system, DT)
    rng = np.random.default_rng(0)
    for which, h, n in ((0, solver._hu, system.dofs.n_u), (1, solver._hp, system.dofs.n_p)):
        ref = h.reference()
        b = rng.standard_normal(n)
        want = ref.vcycle(b)
        for fused in (True, False):  # serial CPU form and the one-pass-per-kernel (GPU) form
            got = solver.store.apply(which, b, (h.pre, h.post), fused=fused)
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), (which, fused)


def test_taichi_matvec_and_preconditioner(coarse):
    _, system = coarse
    solver = MultigridGMRES(keep_reference=True)
    solver.prepare(system, DT)
    A = system.matrix(DT)
    x = np.random.default_rng(1).standard_normal(system.n)
    assert np.abs(solver.matvec(x) - A @ x).max() <= 1e-13 * np.abs(A @ x).max()
    # block upper triangular: y_p = -S^-1 r_p, y_u = K^-1 (r_u + Q y_p), one V-cycle each
    n_u = system.dofs.n_u
    yp = -solver._hp.reference().vcycle(x[n_u:])
    yu = solver._hu.reference().vcycle(x[:n_u] + system.Q @ yp)
    got = solver.precondition(x)
    want = np.concatenate([yu, yp])
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_pcg_iterations_do_not_grow_with_refinement(coarse, fine):
    its = []
    for _, system in (coarse, fine):
        h = u_hierarchy(system)
        b = np.random.default_rng(2).standard_normal(system.dofs.n_u)
        x, it = pcg(system.K, b, h.vcycle)
        assert np.linalg.norm(system.K @ x - b) <= 1e-8 * np.linalg.norm(b)
        its.append(it)
    # stiffness contrast 2e4: Jacobi-PCG needs ~800+ here
    assert max(its) <= 30 and its[1] <= 2 * its[0], its


def test_smoothed_prolongations_are_galerkin_and_follow_bone_islands(coarse):
    """Smoothed prolongations (``smooth_prolongation``): P_l = (I - w D^-1 A_l) P_l^geo
    with w = 4 / (3 lmax), the level operators their Galerkin products, the V-cycle still
    symmetric positive definite; with stiff islands scattered in the soft callus (the bone
    of a healing day: 1 MPa next to 1-10 GPa, which the bilinear interpolation cuts
    across) PCG needs fewer iterations than with the plain interpolation."""
    import dataclasses

    from tcallus.linsolve.multigrid.hierarchy import lanczos_lmax

    case, _ = coarse
    mats = case.materials
    E = np.array(mats.E, dtype=float, copy=True).reshape(-1)
    rng = np.random.default_rng(11)
    soft = np.flatnonzero((E > 0) & (E < 10.0))
    E[rng.choice(soft, soft.size // 8, replace=False)] = 10.0 ** rng.uniform(3, 4, soft.size // 8)
    system = PoroSystem(case.grid, case.bc)
    system.set_materials(dataclasses.replace(mats, E=E.reshape(np.shape(mats.E))))
    maps, tied = u_node_maps(system.hints)
    Ps = prolongations(system.grid.r_nodes, system.grid.z_nodes, maps, tied, coarse_size=150)
    smooth = Hierarchy(system.K, Ps, smooth_prolongation=True)
    plain = Hierarchy(system.K, Ps)
    K = system.K.tocsr()
    d = 1.0 / K.diagonal()
    w = 4.0 / (3.0 * lanczos_lmax(K, d))
    P0 = Ps[0].toarray()
    assert np.abs(smooth.Ps[0].toarray() - (P0 - w * d[:, None] * (K @ P0))).max() <= 1e-12
    for l, P in enumerate(smooth.Ps):
        Ac = (P.T @ smooth.As[l] @ P).toarray()
        assert np.abs(smooth.As[l + 1].toarray() - Ac).max() <= 1e-9 * np.abs(Ac).max()
    assert smooth.lmax[0] == plain.lmax[0]  # the finest level's smoother is unchanged
    x, y = rng.standard_normal((2, system.dofs.n_u))
    Mx, My = smooth.vcycle(x), smooth.vcycle(y)
    assert abs(x @ My - y @ Mx) <= 1e-10 * np.linalg.norm(x) * np.linalg.norm(My)
    assert x @ Mx > 0
    b = rng.standard_normal(system.dofs.n_u)
    its = {}
    for name, h in (("smooth", smooth), ("plain", plain)):
        xs, its[name] = pcg(K, b, h.vcycle, maxit=400)
        assert np.linalg.norm(K @ xs - b) <= 1e-8 * np.linalg.norm(b), name
    assert its["smooth"] < its["plain"], its


# ------------------------------------------------------------ step solver
def ramp(case, solver, steps=3):
    t, f = ramp_history(500.0, 0.5, steps)
    model = PoroelasticModel(case.grid, case.bc, case.materials, solver=solver)
    res = model.run(t, f, record=lambda _, x: x.copy())
    return model, res


@pytest.fixture(scope="module")
def direct_ramps(coarse, fine):
    return {h: ramp(c, make_solver("direct"))[1] for h, (c, _) in ((1.0, coarse), (0.5, fine))}


@pytest.mark.parametrize("h", [1.0, 0.5])
def test_ramp_matches_direct_solve(h, coarse, fine, direct_ramps):
    case, system = coarse if h == 1.0 else fine
    solver = MultigridGMRES()
    _, res = ramp(case, solver)
    ref = direct_ramps[h]
    for x, y in zip(res.records, ref.records):
        assert rel_diff(x, y, system.dofs.n_u) <= 1e-6
    assert all(i > 0 for i in res.iterations)
    assert solver.stats["solves"] == 3 and solver.stats["setup_s"] > 0


def test_iterations_per_step_bounded_under_refinement(coarse, fine):
    its = [np.mean(ramp(c, MultigridGMRES())[1].iterations) for c, _ in (coarse, fine)]
    assert its[1] <= 2 * its[0], its


def test_warm_start_saves_iterations(coarse):
    case, _ = coarse
    totals = {m: sum(ramp(case, MultigridGMRES(warm_start=m), steps=5)[1].iterations)
              for m in ("zero", "given", "project")}
    assert totals["project"] < totals["given"] < totals["zero"], totals


def test_setup_is_reused_over_the_ramp(coarse):
    case, _ = coarse
    solver = MultigridGMRES()
    model, _ = ramp(case, solver)
    key = solver._key
    t, f = ramp_history(500.0, 0.5, 3)
    model.run(t, f)
    assert solver._key == key  # same materials and dt: no new hierarchy
    model.set_materials(case.materials)  # a new day
    model.run(t, f)
    assert solver._key != key


def test_parallel_form_matches_fused(coarse):
    case, system = coarse
    xs = []
    for fused in (True, False):
        _, res = ramp(case, MultigridGMRES(fused=fused), steps=2)
        xs.append(res.records[-1])
    assert rel_diff(xs[1], xs[0], system.dofs.n_u) <= 1e-8


def test_fused_kernel_gmres_is_the_numpy_krylov_gmres(coarse):
    """The device-side GMRES (krylov.taichi_gmres in gmres_fused) and the numpy
    krylov.gmres with the same options on the same operator and preconditioner: the
    same iterations, the same x to round-off."""
    from tcallus.linsolve import krylov
    from tcallus.linsolve.multigrid import kernels as kern

    case, system = coarse
    solver = MultigridGMRES()
    model, _ = ramp(case, solver, steps=1)
    m, n, n_u = solver.restart, solver.n, solver.n_u
    b = np.random.default_rng(0).standard_normal(n)
    w2 = solver._w2
    tol = 1e-6 * np.sqrt(b[:n_u] @ b[:n_u] + w2 * b[n_u:] @ b[n_u:])
    solver._put(m + 2, np.zeros(n))
    solver._put(m + 3, b)
    its, beta, _ = kern.gmres_fused(*solver.store.core, solver.V, solver.Hs, tol, 200,
                                    solver.reorth, w2)
    x_fused = solver._get(m + 2)
    weights = np.concatenate([np.ones(n_u), np.full(n - n_u, np.sqrt(w2))])
    res = krylov.gmres(solver.matvec, b, apply_M=solver.precondition, weights=weights,
                       x0=np.zeros(n), rtol=0.0, atol=tol, restart=m, max_iterations=200,
                       orthogonalisation="cgs", passes=solver.reorth, flexible=False,
                       inner_margin=0.5)
    assert int(its) == res.iterations and beta <= tol
    assert np.abs(res.x - x_fused).max() <= 1e-9 * np.abs(x_fused).max()


def test_no_convergence_raises(coarse):
    case, system = coarse
    solver = MultigridGMRES(maxit=2)
    with pytest.raises(SolverError, match="no convergence in 2 iterations"):
        ramp(case, solver, steps=1)


def test_rigid_platen_unknown_is_carried_to_coarse_levels():
    """Unconfined compression with a rigid platen (one tied u_z unknown)."""
    n = 24
    g = AxisymGrid(np.linspace(0.0, 1.0, n + 1), np.linspace(0.0, 0.5, n // 2 + 1))
    bc = BoundaryConditions(fix_ur=g.boundary_nodes("axis"), fix_uz=g.boundary_nodes("bottom"),
                            drained=g.boundary_nodes("outer"), load_mode="rigid",
                            load_nodes=g.boundary_nodes("top"))
    m = ElementMaterials.uniform(g, E=1.0, nu=0.17, perm=1e-2)
    t = np.array([0.01, 0.02, 0.05])
    f = np.full(3, 0.5)
    out = []
    for solver in (make_solver("direct"), MultigridGMRES(coarse_size=50)):
        model = PoroelasticModel(g, bc, m, solver=solver)
        out.append(model.run(t, f, record=lambda _, x: x.copy()).records)
    n_u = model.system.dofs.n_u
    for x, y in zip(out[1], out[0]):
        assert rel_diff(x, y, n_u) <= 1e-6


def test_void_elements_and_options_are_checked():
    with pytest.raises(ValueError, match="warm_start"):
        MultigridGMRES(warm_start="guess")
    with pytest.raises(ValueError, match="u_cycle"):
        MultigridGMRES(u_cycle=(0, 0))
    with pytest.raises(ValueError, match="rtol"):
        MultigridGMRES(rtol=0.0)


def test_auto_solver_picks_by_size(coarse):
    case, system = coarse
    auto = AutoSolver()
    assert auto.choose(system.n) == "direct"
    assert auto.choose(10 ** 8) == "mg-gmres"
    forced = AutoSolver(threshold=0)
    _, res = ramp(case, forced, steps=1)
    assert forced.inner.name == "mg-gmres" and res.iterations[0] > 0
    # below the crossover auto is the direct solver, bitwise
    _, ra = ramp(case, AutoSolver(), steps=2)
    _, rd = ramp(case, make_solver("direct"), steps=2)
    assert all(np.array_equal(a, d) for a, d in zip(ra.records, rd.records))


def test_auto_memory_model_grows_like_nested_dissection():
    # ~11 n log2 n factor values: L2 (114k unknowns) ~ 0.2-0.4 GB, L5 (7.3M) > 9.6 GB
    assert 150 < AutoSolver.direct_mb(114_255) < 450
    assert AutoSolver.direct_mb(7_300_000) > 0.4 * 24_000
    assert AutoSolver.direct_mb(2 * 10 ** 6) > 2 * AutoSolver.direct_mb(10 ** 6)


def test_auto_in_3d_predicts_the_3d_fill_and_falls_back_to_mf_mg():
    """3D grids fill as n^(4/3) (bench/hex_box.py: a 198 MB factor at 35,326 unknowns, the
    2D model would say ~45 MB), and beyond the direct solver auto takes mf-mg (mg-gmres is
    2D only); on the 3D column it stays direct."""
    from tcallus.verify import column3d as c3

    assert 0.8 < AutoSolver.direct_mb(35_326, 3) / (1.5 * 198) < 1.25
    assert AutoSolver.direct_mb(35_326, 3) > 3 * AutoSolver.direct_mb(35_326, 2)
    assert AutoSolver().choose(10 ** 8, 3) == "mf-mg"
    assert AutoSolver(threshold=0).choose(10, 3) == "mf-mg"
    model = c3.column_model(8, E=1.0, nu=0.2, k=1e-2, h=1.0, sigma0=0.1)
    model.solver = AutoSolver(threshold=0)
    xm = model.run([0.05, 0.1], [1.0, 1.0])
    assert model.solver.inner.name == "mf-mg"
    model.solver = make_solver("direct")
    xd = model.run([0.05, 0.1], [1.0, 1.0])
    assert np.linalg.norm(xm[-1] - xd[-1]) <= 1e-5 * np.linalg.norm(xd[-1])
