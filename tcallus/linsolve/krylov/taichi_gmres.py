"""The GMRES of :mod:`tcallus.linsolve.krylov.gmres` as a Taichi ``ti.func``: a whole
solve (restarts, Givens rotations, the true residual at each restart) in one
serialised device-side loop, the fast backend of ``mg-gmres`` on the CPU
(:func:`tcallus.linsolve.multigrid.kernels.gmres_fused`).

The same algorithm as :func:`~tcallus.linsolve.krylov.gmres` with
``orthogonalisation="cgs"``, ``flexible=False`` and ``inner_margin=0.5`` (restarted,
right-preconditioned, classical Gram-Schmidt with ``passes``, in the inner product
u.v + w2 p.q, i.e. the weights 1 and sqrt(w2) of the two blocks), on the rows of
one flat f64 array ``V`` ((m + 4) rows of n: the Krylov basis v_0..v_m, then z, x and
b) with the Hessenberg matrix and the rotations in ``Hs`` ((m + 1) x (m + 5)); tested
against the numpy one (tests/test_linsolve_multigrid.py).

:func:`fused_gmres` closes the algorithm over the operator's ``ti.func`` products,
all called with the operator's storage ``(iv, fv, gv, W)`` first:
``residual(.., V, w2)`` (V[0] = b - A x, returns its weighted norm),
``prec(.., V, j)`` (V[m + 1] = M V[j]) and ``matvec(.., V, src, dst)``
(V[dst] = A V[src]).

No ``from __future__ import annotations`` here: Taichi needs evaluated annotations.
"""
import taichi as ti

T = ti.template()


@ti.func
def dot_rows(V: T, n, n_u, w2, a, b):
    """Weighted inner product of rows a, b of V: u part + w2 * p part."""
    su = 0.0
    sp = 0.0
    ab = a * n
    bb = b * n
    for i in range(n_u):
        su += V[ab + i] * V[bb + i]
    for i in range(n_u, n):
        sp += V[ab + i] * V[bb + i]
    return su + w2 * sp


@ti.func
def _gs_pass(V: T, Hs: T, n, n_u, w2, j):
    """One classical Gram-Schmidt pass of V[j+1] against V[0..j], coefficients
    added into H[:, j] (scratch: column m + 3 of Hs)."""
    hc = Hs.shape[1] - 2
    for k in range(j + 1):
        s = dot_rows(V, n, n_u, w2, k, j + 1)
        Hs[k, hc] = s
        Hs[k, j] += s
    wb = (j + 1) * n
    for k in range(j + 1):
        a = Hs[k, hc]
        kb = k * n
        for i in range(n):
            V[wb + i] -= a * V[kb + i]


@ti.func
def _orthogonalise(V: T, Hs: T, n, n_u, w2, j, passes):
    """Gram-Schmidt of V[j+1] against V[0..j]: ``passes`` 1 or 2 classical
    passes, 0 = a second pass only when the first cancelled more than
    1 - 1/sqrt(2) of the norm (Daniel et al. 1976); normalises V[j+1], fills
    H[:, j]; returns the norm."""
    for k in range(j + 2):
        Hs[k, j] = 0.0
    before = 0.0
    if passes == 0:
        before = dot_rows(V, n, n_u, w2, j + 1, j + 1)
    _gs_pass(V, Hs, n, n_u, w2, j)
    nrm2 = dot_rows(V, n, n_u, w2, j + 1, j + 1)
    if passes == 2 or (passes == 0 and nrm2 < 0.5 * before):
        _gs_pass(V, Hs, n, n_u, w2, j)
        nrm2 = dot_rows(V, n, n_u, w2, j + 1, j + 1)
    nrm = ti.sqrt(nrm2)
    Hs[j + 1, j] = nrm
    if nrm > 0.0:
        inv = 1.0 / nrm
        wb = (j + 1) * n
        for i in range(n):
            V[wb + i] *= inv
    return nrm


def fused_gmres(matvec, prec, residual):
    """The ``ti.func`` ``solve(iv, fv, gv, W, V, Hs, n_u, tol, maxit, passes, w2)``:
    restarted GMRES for A x = b from x (rows m + 2, m + 3 of V; x updated in place),
    stopping when the weighted |b - A x| <= tol (checked at every restart) or after
    ``maxit`` iterations; returns (iterations, final residual, initial residual) as
    a 3-vector. The operator: the ``ti.func`` products (module docstring)."""

    @ti.func
    def solve(iv: T, fv: T, gv: T, W: T, V: T, Hs: T, n_u, tol, maxit, passes, w2):
        total = 0
        beta = 0.0
        beta0 = -1.0
        if True:  # the body of the caller's serialised loop
            m = Hs.shape[0] - 1
            n = V.shape[0] // (m + 4)
            cs = m
            sn = m + 1
            gc = m + 2
            yc = m + 4
            while True:
                beta = residual(iv, fv, gv, W, V, w2)
                if beta0 < 0.0:
                    beta0 = beta
                if beta <= tol or total >= maxit or not (beta == beta):  # converged / out / NaN
                    break
                inv = 1.0 / beta
                for i in range(n):
                    V[i] *= inv
                for i in range(m + 1):
                    Hs[i, gc] = 0.0
                Hs[0, gc] = beta
                j = 0
                k = 0
                final = 0
                while True:  # Arnoldi steps, then (final = 1) the solution update
                    src = j
                    if final != 0:  # V[k] = sum_t y_t v_t
                        kb = k * n
                        for i in range(n):
                            V[kb + i] = 0.0
                        for t in range(k):
                            y = Hs[t, yc]
                            tb = t * n
                            for i in range(n):
                                V[kb + i] += y * V[tb + i]
                        src = k
                    prec(iv, fv, gv, W, V, src)
                    if final != 0:
                        xb = (m + 2) * n
                        zb = (m + 1) * n
                        for i in range(n):
                            V[xb + i] += V[zb + i]
                        break
                    matvec(iv, fv, gv, W, V, m + 1, j + 1)
                    nrm = _orthogonalise(V, Hs, n, n_u, w2, j, passes)
                    for i in range(j):  # previous rotations on column j
                        a = Hs[i, cs] * Hs[i, j] + Hs[i, sn] * Hs[i + 1, j]
                        Hs[i + 1, j] = -Hs[i, sn] * Hs[i, j] + Hs[i, cs] * Hs[i + 1, j]
                        Hs[i, j] = a
                    den = ti.sqrt(Hs[j, j] * Hs[j, j] + Hs[j + 1, j] * Hs[j + 1, j])
                    c = 1.0
                    sv = 0.0
                    if den > 0.0:
                        c = Hs[j, j] / den
                        sv = Hs[j + 1, j] / den
                    Hs[j, cs] = c
                    Hs[j, sn] = sv
                    Hs[j, j] = den
                    Hs[j + 1, j] = 0.0
                    Hs[j + 1, gc] = -sv * Hs[j, gc]
                    Hs[j, gc] = c * Hs[j, gc]
                    total += 1
                    k = j + 1
                    if (ti.abs(Hs[j + 1, gc]) <= 0.5 * tol or total >= maxit or nrm == 0.0
                            or k == m):
                        for t in range(k):  # back substitution: R y = g
                            i = k - 1 - t
                            s = Hs[i, gc]
                            for q in range(i + 1, k):
                                s -= Hs[i, q] * Hs[q, yc]
                            y = 0.0
                            if Hs[i, i] != 0.0:
                                y = s / Hs[i, i]
                            Hs[i, yc] = y
                        final = 1
                    else:
                        j += 1
        return ti.Vector([ti.cast(total, ti.f64), beta, beta0])

    return solve
