"""The matrix-level solver interface: the registry, StepSystem-level solves against scipy
(SuperLU, refined), and jacobi-cg over a ramp, its iteration limits and warm start."""
import logging

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from tcallus.config import Config
from tcallus.linsolve.base import LinearSolver, SolverError, StepSystem
from tcallus.linsolve.registry import SOLVERS, config_options, make_solver, solver_from_config
from tcallus.poro.assembly import PoroSystem
from tcallus.poro.dofs import traction_load_vector
from tcallus.poro.ramp import PoroelasticModel, ramp_history
from test_poro_assembly import DT, callus_case, small  # noqa: F401 (fixture)


@pytest.fixture(scope="module")
def step():
    """The step system of a small heterogeneous callus (h = 3 mm, 269 unknowns)
    and a right-hand side: the first step of the 500 N ramp."""
    cm, bc, mat = callus_case(3.0)
    system = PoroSystem(cm.grid, bc)
    system.set_materials(mat)
    f = traction_load_vector(cm.grid, bc, system.dofs, 500.0 / 3)
    return system, system.step_system(DT), system.rhs(f, np.zeros(system.n))


@pytest.mark.parametrize("name", SOLVERS)
def test_registry_builds_each_named_solver(name):
    s = make_solver(name)
    assert isinstance(s, LinearSolver) and s.name == name


def test_registry_refuses_an_unknown_name_listing_the_allowed_ones():
    with pytest.raises(ValueError) as err:
        make_solver("superlu-please")
    msg = str(err.value)
    assert "superlu-please" in msg
    for name in SOLVERS:
        assert name in msg


def test_registry_names_are_the_configs():
    from tcallus.config import SolverConfig

    assert set(SolverConfig.__dataclass_fields__["name"].metadata["choices"]) == set(SOLVERS)


def test_solver_from_config_passes_the_config_options():
    s = Config().solver
    cfg = type(s)(name="schur-cg", rtol=1e-9, inner_rtol=1e-11, max_iterations=77)
    assert config_options(cfg) == {"rtol": 1e-9, "inner_rtol": 1e-11, "maxit": 77}
    solver = solver_from_config(cfg)
    assert (solver.rtol, solver.inner_rtol, solver.maxit) == (1e-9, 1e-11, 77)
    # max_iterations = 0 (the default): each solver's automatic limit
    assert config_options(type(s)(name="schur-cg"))["maxit"] == 2000
    assert config_options(type(s)(name="jacobi-cg")) == {}  # 50 x the unknowns
    assert solver_from_config(type(s)(name="jacobi-cg", max_iterations=5)).maxit == 5
    assert solver_from_config(type(s)(name="mg-gmres")).maxit == 2000
    assert config_options(type(s)(name="direct")) == {"processes": 0}  # solver.processes
    assert solver_from_config(type(s)(name="mg-gmres", max_iterations=300)).maxit == 300


def test_step_system_blocks_and_key(step):
    system, st, _ = step
    assert (st.n_u, st.n_p, st.n) == (system.dofs.n_u, system.dofs.n_p, system.n)
    A = st.matrix()
    assert abs(A - A.T).max() <= 1e-14 * abs(A).max()  # symmetric to round-off
    assert np.array_equal(A[:st.n_u, st.n_u:].toarray(), -st.Q.toarray())
    assert np.array_equal(A[st.n_u:, st.n_u:].toarray(), -st.C.toarray())
    assert system.step_system(DT * (1 + 1e-14)) is st          # equal steps: one system
    assert system.step_system(2 * DT).key != st.key
    assert st.hints.node_dofs.shape == (system.grid.n_nodes, 3)
    assert st.schur_mass().shape == (st.n_p,) and np.all(st.schur_mass() >= 0)


@pytest.mark.parametrize("name,opts,rtol", [("taichi-ldlt", {}, 1e-10),
                                            ("mg-gmres", {"rtol": 1e-11}, 1e-7),
                                            ("jacobi-cg", {}, 1e-7), ("schur-cg", {}, 1e-7),
                                            ("mf-mg", {"rtol": 1e-11}, 1e-7),
                                            ("auto", {}, 1e-10)])
def test_solvers_match_scipy_spsolve_on_the_step_system(step, name, opts, rtol):
    """Every solver on the same assembled StepSystem as scipy's spsolve, refined
    by two steps of iterative refinement (plain spsolve is off by ~1e-6 in p)."""
    _, st, b = step
    A = st.matrix().tocsc()
    x_ref = spla.spsolve(A, b)
    for _ in range(2):
        x_ref = x_ref + spla.spsolve(A, b - A @ x_ref)
    s = make_solver(name, **opts)
    s.prepare(st)
    x = s.solve(b)
    n_u = st.n_u
    for blk in (slice(0, n_u), slice(n_u, None)):
        err = np.abs(x[blk] - x_ref[blk]).max() / np.abs(x_ref[blk]).max()
        assert err < rtol, (name, err)
    s.close()


def test_a_bare_step_system_needs_no_discretisation(step, caplog):
    """Blocks only (no grid hints, no Schur diagonal): the direct solver falls
    back to SuperLU with COLAMD (logged) and solves; mg-gmres says what is missing."""
    _, st, b = step
    bare = StepSystem(K=st.K, Q=st.Q, C=st.C, structure="bare", dt=DT)
    s = make_solver("direct")
    with caplog.at_level(logging.WARNING, logger="tcallus.linsolve.direct.solver"):
        s.prepare(bare)
    assert s.active_method == "colamd"
    x = s.solve(b)
    A = bare.matrix()
    assert sp.linalg.norm(A - st.matrix()) == 0.0
    assert np.linalg.norm(A @ x - b) / np.linalg.norm(b) < 1e-10
    with pytest.raises(SolverError, match="grid hints"):
        make_solver("mg-gmres").prepare(bare)
    for name in ("jacobi-cg", "schur-cg"):
        with pytest.raises(SolverError, match="schur_mass"):
            make_solver(name).prepare(bare)


def test_setup_is_cached_per_key(step):
    system, st, b = step
    s = make_solver("direct")
    for _ in range(3):
        s.prepare(system.step_system(DT))
        s.solve(b)
    assert s.stats["setups"] == 1 and s.stats["solves"] == 3
    s.prepare(system.step_system(2 * DT))
    assert s.stats["setups"] == 2


def test_a_step_system_of_replaced_materials_refuses_its_lazy_parts():
    cm, bc, mat = callus_case(3.0)
    system = PoroSystem(cm.grid, bc)
    system.set_materials(mat)
    old = system.step_system(DT)
    system.set_materials(mat)  # the next day
    assert system.step_system(DT).key != old.key
    with pytest.raises(RuntimeError, match="materials were replaced"):
        old.schur_mass()
    with pytest.raises(RuntimeError, match="materials were replaced"):
        old.matrix()


# -- the direct and schur-cg solvers on the PoroSystem (was test_poro_solvers.py) --------------
@pytest.fixture(scope="module")
def ramp_direct(small):
    cm, bc, mat, _, _ = small
    t, f = ramp_history(500.0, 0.5, 3)
    model = PoroelasticModel(cm.grid, bc, mat, solver="direct")
    return t, f, model.run(t, f, record=lambda _, x: x.copy())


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
def test_schur_cg_matches_direct_over_a_ramp(small, ramp_direct, fused):
    cm, bc, mat, _, _ = small
    t, f, rd = ramp_direct
    solver = make_solver("schur-cg", fused=fused)
    model = PoroelasticModel(cm.grid, bc, mat, solver=solver)
    rj = model.run(t, f, record=lambda _, x: x.copy())
    assert solver._inner.fused is fused
    for xd, xj in zip(rd.records, rj.records):
        assert np.linalg.norm(xj - xd) <= 1e-6 * np.linalg.norm(xd)
    assert all(i > 0 for i in rj.iterations)


def test_schur_cg_tiny_inner_maxit_raises(small):
    *_, system, rhs = small
    s = make_solver("schur-cg", inner_maxit=5)
    s.prepare(system, DT)
    with pytest.raises(SolverError, match="did not converge"):
        s.solve(rhs)


def test_schur_cg_tiny_outer_maxit_raises(small):
    *_, system, rhs = small
    s = make_solver("schur-cg", maxit=2)
    s.prepare(system, DT)
    with pytest.raises(SolverError, match="Schur CG did not converge"):
        s.solve(rhs)


def test_schur_cg_warm_start_takes_fewer_iterations(small):
    *_, system, rhs = small
    s = make_solver("schur-cg")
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
    for name in ("direct", "jacobi-cg", "schur-cg"):
        s = make_solver(name)
        s.prepare(system, DT)
        assert np.all(s.solve(np.zeros_like(rhs)) == 0.0)
