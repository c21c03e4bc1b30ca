"""The compiled single-precision substitution (tcallus.linsolve.direct.substitution)
against the double-precision multifrontal solve on the same factor, and the direct
solver's ``precondition`` that uses it."""
import numpy as np
import pytest

from tcallus.linsolve.base import StepSystem
from tcallus.linsolve.direct.multifrontal import MultifrontalFactor, Symbolic
from tcallus.linsolve.direct.solver import DirectSolver
from tcallus.linsolve.direct.substitution import Substitution

from test_linsolve_multifrontal import DT, callus_system

#: float32 has a unit round-off of 6e-8; measured error of the solve 8e-8 at L2
SINGLE_RTOL = 1e-6


@pytest.fixture(scope="module")
def factor():
    system = callus_system(h=1.0, seed=3)  # random E, k over three decades
    A = system.matrix(DT)
    sym = Symbolic(system.hints, system.dofs.n_u, A)
    return system, A, sym, MultifrontalFactor(sym, A)


def _rhs(n, seed=0):
    return np.random.default_rng(seed).standard_normal(n)


@pytest.mark.parametrize("n_tasks", [1, 4])
def test_single_solve_is_the_double_solve_to_float32_rounding(factor, n_tasks):
    _, A, sym, mf = factor
    sub = Substitution(sym, n_tasks=n_tasks)
    if n_tasks > 1:
        assert sub.task_first.size > 1 and sub.tops.size > 0  # the parallel form is tested
    sub.load(mf.buf)
    for seed in range(3):
        b = _rhs(sym.n, seed)
        x64 = mf._solve(b)
        x32 = sub.solve(b)
        err = np.linalg.norm(x32 - x64) / np.linalg.norm(x64)
        assert err < SINGLE_RTOL
        assert err > 1e-12  # it really is single precision (not the double solve)
        # as a preconditioner: one refinement step brings it to double precision
        x = x32 + sub.solve(b - A @ x32)
        assert np.linalg.norm(x - x64) / np.linalg.norm(x64) < 1e-11


def test_task_splits_agree_and_each_is_reproducible(factor):
    _, _, sym, mf = factor
    b = _rhs(sym.n)
    out = []
    for n_tasks in (1, 2, 8):
        sub = Substitution(sym, n_tasks=n_tasks)
        sub.load(mf.buf)
        x = sub.solve(b)
        assert np.array_equal(x, sub.solve(b))  # bitwise the same on a second call
        out.append(x)
    for x in out[1:]:  # only the order of the float64 sums differs
        assert np.linalg.norm(x - out[0]) / np.linalg.norm(out[0]) < 1e-13


def test_row_layout_holds_the_factor_transposed(factor):
    _, _, sym, mf = factor
    sub = Substitution(sym, n_tasks=1)
    sub.load(mf.buf)
    assert np.array_equal(sub.bwd, mf.buf.astype(np.float32))
    fronts = sorted(range(len(sym.fronts)), key=lambda f: -sym.own_size[f])[:3]
    for f in fronts:
        s, b = sym.own_size[f], sym.bnd_pos[f].size
        o = int(sym.factor_offset[f])
        L11 = mf.lower(f)
        rows = np.concatenate([L11[i, :i + 1] for i in range(s)])
        assert np.array_equal(sub.fwd[o:o + s * (s + 1) // 2], rows.astype(np.float32))
        if b:
            o2 = o + s * (s + 1) // 2
            assert np.array_equal(sub.fwd[o2:o2 + b * s].reshape(b, s),
                                  mf.L21[f].astype(np.float32))


def test_solve_before_load_is_refused(factor):
    _, _, sym, _ = factor
    with pytest.raises(RuntimeError, match="load"):
        Substitution(sym).solve(np.zeros(sym.n))


def test_direct_solver_precondition(factor):
    from tcallus import runtime

    if not runtime.on_cpu():  # a GPU backend (or its emulation) solves in double
        pytest.skip("the compiled single-precision substitution is the CPU backend's path")
    system, A, sym, mf = factor
    solver = DirectSolver(processes=1)
    solver.prepare(system.step_system(DT))
    b = _rhs(A.shape[0], 5)
    x = solver.solve(b)
    xd = solver.precondition(b, single=False)
    np.testing.assert_allclose(xd, x, rtol=0, atol=1e-12 * np.abs(x).max())
    xs = solver.precondition(b, single=True)
    assert 1e-12 < np.linalg.norm(xs - x) / np.linalg.norm(x) < SINGLE_RTOL
    assert solver.stats["solves"] == 3
    # a new factorisation is rounded again, not the old one reused
    system.set_materials(system.materials.__class__(
        system.materials.E * 2.0, system.materials.nu, system.materials.perm,
        system.materials.porosity))
    solver.prepare(system.step_system(DT))
    x2 = solver.solve(b)
    xs2 = solver.precondition(b, single=True)
    assert np.linalg.norm(xs2 - x2) / np.linalg.norm(x2) < SINGLE_RTOL


@pytest.mark.parametrize("n_tasks", [1, 4])
def test_double_solve_is_the_python_solve_to_round_off(factor, n_tasks):
    """The compiled substitution in float64 (the direct solver's own solves below 50k
    unknowns) is the Python + BLAS solve in another summation order."""
    _, A, sym, mf = factor
    sub = Substitution(sym, n_tasks=n_tasks)
    sub.load(mf.buf, "double")
    assert sub.factors["double"][1] is mf.buf or np.shares_memory(sub.factors["double"][1], mf.buf)
    for seed in range(3):
        b = _rhs(sym.n, seed)
        x64 = mf._solve(b)
        x = sub.solve(b, "double")
        assert np.linalg.norm(x - x64) / np.linalg.norm(x64) < 1e-12
        assert np.array_equal(x, sub.solve(b, "double"))  # reproducible
    with pytest.raises(ValueError, match="single or double"):
        sub.load(mf.buf, "half")


def test_direct_solver_solves_with_the_compiled_double_substitution(factor):
    from tcallus import runtime

    if not runtime.on_cpu():  # a GPU backend (or its emulation) solves in Python + BLAS
        pytest.skip("the compiled substitution is the CPU backend's path")
    system, A, _, _ = factor
    solver = DirectSolver()
    solver.prepare(system.step_system(DT))
    b = _rhs(A.shape[0], 5)
    x = solver.solve(b)
    assert "double" in solver._subst.factors  # the compiled path was taken
    solver.compiled_solves = False
    x_py = solver.solve(b)
    assert np.linalg.norm(x - x_py) / np.linalg.norm(x_py) < 1e-12
    assert np.linalg.norm(solver._A @ x - b) / np.linalg.norm(b) < 1e-10


@pytest.mark.parametrize("precision", ["single", "double"])
def test_a_new_factor_is_the_one_the_bound_solves_use(factor, precision):
    """The solves are bound launches (tcallus.bound_kernel): after a second factor (a new
    buffer in double, the same buffers refilled in single) is loaded, every solve is that
    factor's, and a solve of the first factor again after reloading it."""
    system, A, sym, mf = factor
    A2 = system.matrix(30 * DT)  # another time step: other pressure-block values, same pattern
    assert sym.matches(A2) and abs(A2 - A).max() > 0
    mf2 = MultifrontalFactor(sym, A2)
    sub = Substitution(sym, n_tasks=1)
    b = _rhs(sym.n, 7)
    tol = SINGLE_RTOL if precision == "single" else 1e-12
    for fac in (mf, mf2, mf):
        sub.load(fac.buf, precision)
        for _ in range(2):  # the first solve binds, the second is bound
            x = sub.solve(b, precision)
            ref = fac._solve(b)
            assert np.linalg.norm(x - ref) / np.linalg.norm(ref) < tol
