"""The Krylov module (tcallus.linsolve.krylov) against scipy.sparse.linalg: the same
solutions to tolerance, iteration counts of the same order, breakdown raises."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from tcallus.linsolve.base import SolverError
from tcallus.linsolve.krylov import cg, gmres, minres

N = 120


def _laplacian(n=N):
    """SPD: the 1-D Laplacian plus a varying diagonal."""
    d = 2.0 + np.linspace(0.0, 1.0, n)
    return sp.diags([-np.ones(n - 1), d, -np.ones(n - 1)], [-1, 0, 1], format="csr")


@pytest.fixture(scope="module")
def spd():
    return _laplacian()


@pytest.fixture(scope="module")
def indefinite():
    """Symmetric indefinite: a saddle point [[K, B^T], [B, 0]] (K the SPD Laplacian)."""
    rng = np.random.default_rng(1)
    K = _laplacian(N)
    B = sp.random(N // 4, N, density=0.1, random_state=rng, format="csr") + sp.eye(
        N // 4, N, format="csr")
    return sp.bmat([[K, B.T], [B, None]], format="csr")


@pytest.fixture(scope="module")
def nonsymmetric():
    n = N
    return sp.diags([-1.3 * np.ones(n - 1), 3.0 + np.linspace(0, 1, n), -0.7 * np.ones(n - 1)],
                    [-1, 0, 1], format="csr")


def _b(n, seed=0):
    return np.random.default_rng(seed).standard_normal(n)


def _jacobi(A):
    d = np.abs(A.diagonal())
    d[d == 0] = 1.0
    return lambda v: v / d


def _count():
    its = [0]

    def cb(_):
        its[0] += 1
    return its, cb


def test_cg_matches_scipy(spd):
    b = _b(N)
    x_ref = spla.spsolve(spd.tocsc(), b)
    for M in (None, _jacobi(spd)):
        res = cg(spd.__matmul__, b, apply_M=M, rtol=1e-10)
        its, cb = _count()
        x_sp, info = spla.cg(spd, b, rtol=1e-10, callback=cb,
                             M=None if M is None else spla.LinearOperator(spd.shape, M))
        assert info == 0 and res.converged
        assert np.linalg.norm(res.x - x_ref) <= 1e-8 * np.linalg.norm(x_ref)
        assert np.linalg.norm(res.x - x_sp) <= 1e-8 * np.linalg.norm(x_ref)
        assert 0.5 * its[0] <= res.iterations <= 2 * its[0] + 2
        assert np.linalg.norm(b - spd @ res.x) <= 1e-10 * np.linalg.norm(b) * (1 + 1e-12)
        assert res.residuals[0] == pytest.approx(np.linalg.norm(b))
        assert len(res.residuals) == res.iterations + 1


def test_minres_matches_scipy(spd, indefinite):
    for A in (spd, indefinite):
        n = A.shape[0]
        b = _b(n, 2)
        x_ref = spla.spsolve(A.tocsc(), b)
        res = minres(A.__matmul__, b, rtol=1e-10)
        its, cb = _count()
        x_sp, info = spla.minres(A, b, rtol=1e-12, callback=cb)
        assert res.converged and info == 0
        assert np.linalg.norm(res.x - x_ref) <= 1e-6 * np.linalg.norm(x_ref)
        assert np.linalg.norm(x_sp - x_ref) <= 1e-6 * np.linalg.norm(x_ref)
        assert 0.5 * its[0] <= res.iterations <= 2 * its[0] + 2
        # the estimate is the true residual (identity preconditioner)
        assert res.residuals[-1] == pytest.approx(np.linalg.norm(b - A @ res.x), rel=1e-3,
                                                  abs=1e-12 * np.linalg.norm(b))


def test_minres_with_spd_preconditioner(indefinite):
    A = indefinite
    b = _b(A.shape[0], 3)
    M = _jacobi(A)
    res = minres(A.__matmul__, b, apply_M=M, rtol=1e-10)
    x_ref = spla.spsolve(A.tocsc(), b)
    assert np.linalg.norm(res.x - x_ref) <= 1e-6 * np.linalg.norm(x_ref)
    its, cb = _count()
    spla.minres(A, b, M=spla.LinearOperator(A.shape, M), rtol=1e-12, callback=cb)
    assert 0.5 * its[0] <= res.iterations <= 2 * its[0] + 2


@pytest.mark.parametrize("flexible", [True, False])
@pytest.mark.parametrize("orth", ["mgs", "cgs"])
def test_gmres_matches_scipy(nonsymmetric, indefinite, flexible, orth):
    for A in (nonsymmetric, indefinite):
        n = A.shape[0]
        b = _b(n, 4)
        x_ref = spla.spsolve(A.tocsc(), b)
        M = _jacobi(A)
        res = gmres(A.__matmul__, b, apply_M=M, rtol=1e-10, restart=20, max_iterations=2000,
                    orthogonalisation=orth, flexible=flexible)
        its, cb = _count()
        x_sp, info = spla.gmres(A, b, M=spla.LinearOperator(A.shape, M), rtol=1e-10,
                                restart=20, maxiter=100, callback=cb, callback_type="pr_norm")
        assert info == 0 and res.converged
        assert np.linalg.norm(res.x - x_ref) <= 1e-7 * np.linalg.norm(x_ref)
        assert np.linalg.norm(x_sp - x_ref) <= 1e-7 * np.linalg.norm(x_ref)
        assert 0.5 * its[0] <= res.iterations <= 2 * its[0] + 2
        assert np.linalg.norm(b - A @ res.x) <= 1e-10 * np.linalg.norm(b) * 1.0000001


def test_gmres_weighted_and_initial_guess(nonsymmetric):
    """The weighted residual |W r| meets the tolerance; x0 and atol are honoured."""
    A = nonsymmetric
    b = _b(N, 5)
    w = np.where(np.arange(N) < N // 2, 1.0, 1e3)
    res = gmres(A.__matmul__, b, weights=w, rtol=1e-9)
    assert np.linalg.norm(w * (b - A @ res.x)) <= 1e-9 * np.linalg.norm(w * b) * 1.0000001
    x_ref = spla.spsolve(A.tocsc(), b)
    warm = gmres(A.__matmul__, b, x0=x_ref + 1e-6, atol=1e-9, rtol=0.0)
    assert warm.residuals[-1] <= 1e-9 * 1.0000001 and warm.iterations < res.iterations
    assert gmres(A.__matmul__, b, x0=x_ref, atol=1e-6).iterations == 0


def test_zero_right_hand_side():
    A = _laplacian(10)
    for solve in (cg, minres, gmres):
        res = solve(A.__matmul__, np.zeros(10))
        assert res.iterations == 0 and res.converged and not res.x.any()


def test_breakdown_and_non_convergence_raise(spd, indefinite, nonsymmetric):
    b = _b(N)
    with pytest.raises(SolverError, match="CG broke down: p\\^T A p"):
        cg(lambda v: -(spd @ v), b)
    with pytest.raises(SolverError, match="MINRES broke down: r\\^T M r"):
        minres(spd.__matmul__, b, apply_M=lambda v: -v)
    with pytest.raises(SolverError, match="GMRES broke down"):
        gmres(lambda v: np.zeros_like(v), b)
    with pytest.raises(SolverError, match="GMRES broke down"):
        gmres(lambda v: np.full_like(v, np.nan), b)
    for solve, A in ((cg, spd), (minres, indefinite), (gmres, nonsymmetric)):
        bb = _b(A.shape[0])
        with pytest.raises(SolverError, match="no convergence in 3 iterations"):
            solve(A.__matmul__, bb, rtol=1e-12, max_iterations=3)
        res = solve(A.__matmul__, bb, rtol=1e-12, max_iterations=3, raise_on_failure=False)
        assert not res.converged and res.iterations == 3
    with pytest.raises(ValueError, match="orthogonalisation='householder'"):
        gmres(spd.__matmul__, b, orthogonalisation="householder")
