"""Taichi kernels of the geometric multigrid and the preconditioned GMRES (the fused
solve: :mod:`tcallus.linsolve.krylov.taichi_gmres` on these products).

Storage (built by :class:`tcallus.linsolve.multigrid.gmres.MGStore`), a few ndarrays
(a launch costs ~15 us per ndarray argument on this project's CPUs):

``iv`` (i32): a header (below), the level table (``LV``: 6 ints per level:
    rows, vector offset, matrix A, prolongation P (-1 on the coarsest),
    restriction R = P^T, coarse-inverse offset), the matrix table (``MM``: 2
    ints per matrix: row-pointer offset in ``iv``, rows), the CSR row
    pointers (absolute positions in the value array) and, from ``IDX``, the
    column indices;
``fv`` (f64): the values of the f64 matrices (K, Q, Q^T, C), the dense
    coarsest-level inverses (from ``CINV``) and the Chebyshev (theta, delta)
    of each level (from ``LP``);
``gv`` (f32): the values of the level matrices A_l, P_l, R_l (they only
    define the preconditioner: stored in f32, computed in f64);
``W`` (f64, 5 rows of the total level size nv, flat): rows X (solution),
    B (right-hand side), R (residual), D (Chebyshev direction), DINV
    (inverse diagonal); level l from its vector offset;
``V`` (f64, m + 4 rows of n, flat): the Krylov basis v_0..v_m, then z
    (preconditioned vector), x and b of the GMRES solve;
``Hs`` (f64, (m + 1) x (m + 5)): the Hessenberg matrix H (m columns), then
    the Givens cosines, sines, the rotated right-hand side g, a Gram-Schmidt
    scratch column and the solution y of the small least-squares problem.

Header of ``iv``: 0 n_u, 1 n, 2-3 levels [l0, l1) of the displacement
hierarchy, 4-5 of the pressure hierarchy, 6-9 matrices K, Q, Q^T, C (the step
matrix is [[K, -Q], [-Q^T, -C]]), 10 LV, 11 MM, 12 column indices of the
level matrices (f32 values in ``gv``), 13 CINV, 14 LP, 15 m (GMRES restart),
16-19 the (pre, post) smoothing steps of the displacement and the pressure
V-cycles, 20 column indices of the f64 matrices (values in ``fv``), 21 nv.

Vectors are flat 1-D arrays with row offsets computed once per pass: 2-D
ndarray indexing cost ~30 % more per matrix entry in the serial loops here.

Two execution forms share the ``ti.func`` passes:

* ``*_fused`` kernels wrap everything in one serialised loop: on this
  project's CPUs serial loops beat the thread pool per element, and
  ``gmres_fused`` runs a whole solve (restarts, Givens rotations, true
  residual checks) in one launch;
* the ``k_*`` kernels run one pass per top-level loop, so every pass is a
  parallel loop, the level loop driven from Python and GMRES by the numpy
  :func:`tcallus.linsolve.krylov.gmres`: the form for GPU backends (tested on the
  CPU backend against the fused form).

No ``from __future__ import annotations`` here: Taichi needs evaluated
annotations.
"""

import taichi as ti

from ..krylov.taichi_gmres import dot_rows, fused_gmres

F1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
F2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
G1 = ti.types.ndarray(dtype=ti.f32, ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
V3 = ti.types.vector(3, ti.f64)
T = ti.template()

# rows of W
XR, BR, RR, DR, DI = 0, 1, 2, 3, 4
HDR = 24  # header size of iv


# ----------------------------------------------------------------- helpers
@ti.func
def _lv(iv: T, l, c):
    return iv[iv[10] + 6 * l + c]


@ti.func
def _mp(iv: T, m):
    """Row-pointer offset of matrix m."""
    return iv[iv[11] + 2 * m]


@ti.func
def _rowdot(iv: T, fv: T, p0, i, a: T, base):
    """Row i of the f64 CSR matrix at row-pointer offset p0 times a[base:]."""
    s = 0.0
    ci = iv[20]
    for k in range(iv[p0 + i], iv[p0 + i + 1]):
        s += fv[k] * a[base + iv[ci + k]]
    return s


@ti.func
def _rowdot_g(iv: T, gv: T, p0, i, a: T, base):
    """Row i of a level matrix (f32 values, f64 arithmetic) times a[base:]."""
    s = 0.0
    ci = iv[12]
    for k in range(iv[p0 + i], iv[p0 + i + 1]):
        s += ti.cast(gv[k], ti.f64) * a[base + iv[ci + k]]
    return s


# ----------------------------------------------------------- V-cycle passes
@ti.func
def _smooth(iv: T, fv: T, gv: T, W: T, l, zero: T, deg: T):
    """``deg`` Chebyshev steps on level l for A X = B (Saad, Alg. 12.1, on
    D^-1 A over [theta - delta, theta + delta]); zero: X starts at 0.
    Compile-time ``zero`` and ``deg``: the form for one-pass-per-loop kernels."""
    n = _lv(iv, l, 0)
    nv = iv[21]
    o = _lv(iv, l, 1)
    xb, bb, rb, db, ib = XR * nv + o, BR * nv + o, RR * nv + o, DR * nv + o, DI * nv + o
    p0 = _mp(iv, _lv(iv, l, 2))
    theta = fv[iv[14] + 2 * l]
    delta = fv[iv[14] + 2 * l + 1]
    sigma = theta / delta
    rho = 1.0 / sigma
    for i in range(n):
        s = W[bb + i]
        if ti.static(not zero):
            s -= _rowdot_g(iv, gv, p0, i, W, xb)
        r = W[ib + i] * s
        W[rb + i] = r
        W[db + i] = r / theta
        if ti.static(zero):
            W[xb + i] = r / theta
    if ti.static(not zero and deg == 1):
        for i in range(n):
            W[xb + i] += W[db + i]
    for k in ti.static(range(deg - 1)):
        rho_new = 1.0 / (2.0 * sigma - rho)
        c1 = rho_new * rho
        c2 = 2.0 * rho_new / delta
        for i in range(n):
            W[rb + i] -= W[ib + i] * _rowdot_g(iv, gv, p0, i, W, db)
            if ti.static(not zero and k == 0):
                W[xb + i] += W[db + i]  # first step's update, deferred: X was read above
        for i in range(n):
            d = c1 * W[db + i] + c2 * W[rb + i]
            W[db + i] = d
            W[xb + i] += d
        rho = rho_new


@ti.func
def _smooth_dyn(iv: T, fv: T, gv: T, W: T, l, zero, deg):
    """:func:`_smooth` with run-time ``zero`` and ``deg`` (serial context only:
    the step loop is a plain loop), so that one compiled V-cycle serves all
    cycle shapes."""
    n = _lv(iv, l, 0)
    nv = iv[21]
    o = _lv(iv, l, 1)
    xb, bb, rb, db, ib = XR * nv + o, BR * nv + o, RR * nv + o, DR * nv + o, DI * nv + o
    p0 = _mp(iv, _lv(iv, l, 2))
    theta = fv[iv[14] + 2 * l]
    delta = fv[iv[14] + 2 * l + 1]
    sigma = theta / delta
    rho = 1.0 / sigma
    if zero != 0:
        for i in range(n):
            r = W[ib + i] * W[bb + i]
            W[rb + i] = r
            W[db + i] = r / theta
            W[xb + i] = r / theta
    else:
        for i in range(n):
            r = W[ib + i] * (W[bb + i] - _rowdot_g(iv, gv, p0, i, W, xb))
            W[rb + i] = r
            W[db + i] = r / theta
        if deg == 1:
            for i in range(n):
                W[xb + i] += W[db + i]
    for k in range(deg - 1):
        rho_new = 1.0 / (2.0 * sigma - rho)
        c1 = rho_new * rho
        c2 = 2.0 * rho_new / delta
        if zero == 0 and k == 0:
            for i in range(n):
                W[rb + i] -= W[ib + i] * _rowdot_g(iv, gv, p0, i, W, db)
                W[xb + i] += W[db + i]  # first step's update, deferred: X was read above
        else:
            for i in range(n):
                W[rb + i] -= W[ib + i] * _rowdot_g(iv, gv, p0, i, W, db)
        for i in range(n):
            d = c1 * W[db + i] + c2 * W[rb + i]
            W[db + i] = d
            W[xb + i] += d
        rho = rho_new


@ti.func
def _residual_restrict(iv: T, fv: T, gv: T, W: T, l):
    """R_l = B_l - A_l X_l; B_{l+1} = P_l^T R_l."""
    n = _lv(iv, l, 0)
    nv = iv[21]
    o = _lv(iv, l, 1)
    pa = _mp(iv, _lv(iv, l, 2))
    for i in range(n):
        W[RR * nv + o + i] = W[BR * nv + o + i] - _rowdot_g(iv, gv, pa, i, W, XR * nv + o)
    nc = _lv(iv, l + 1, 0)
    oc = _lv(iv, l + 1, 1)
    pr = _mp(iv, _lv(iv, l, 4))
    for i in range(nc):
        W[BR * nv + oc + i] = _rowdot_g(iv, gv, pr, i, W, RR * nv + o)


@ti.func
def _restrict_rhs(iv: T, fv: T, gv: T, W: T, l):
    """No pre-smoothing: X_l = 0, B_{l+1} = P_l^T B_l."""
    n = _lv(iv, l, 0)
    nv = iv[21]
    o = _lv(iv, l, 1)
    for i in range(n):
        W[XR * nv + o + i] = 0.0
    nc = _lv(iv, l + 1, 0)
    oc = _lv(iv, l + 1, 1)
    pr = _mp(iv, _lv(iv, l, 4))
    for i in range(nc):
        W[BR * nv + oc + i] = _rowdot_g(iv, gv, pr, i, W, BR * nv + o)


@ti.func
def _coarse(iv: T, fv: T, gv: T, W: T, l):
    """X_l = A_l^-1 B_l with the stored dense inverse."""
    n = _lv(iv, l, 0)
    nv = iv[21]
    o = _lv(iv, l, 1)
    c0 = iv[13] + _lv(iv, l, 5)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += fv[c0 + i * n + j] * W[BR * nv + o + j]
        W[XR * nv + o + i] = s


@ti.func
def _prolong(iv: T, fv: T, gv: T, W: T, l):
    """X_l += P_l X_{l+1}."""
    n = _lv(iv, l, 0)
    nv = iv[21]
    o = _lv(iv, l, 1)
    oc = _lv(iv, l + 1, 1)
    pp = _mp(iv, _lv(iv, l, 3))
    for i in range(n):
        W[XR * nv + o + i] += _rowdot_g(iv, gv, pp, i, W, XR * nv + oc)


@ti.func
def _vcycle(iv: T, fv: T, gv: T, W: T, l0, l1, pre, post):
    """X_l0 = M^-1 B_l0: one V-cycle on levels l0 (fine) .. l1 - 1 (coarsest),
    ``pre`` / ``post`` Chebyshev steps (run-time values). Serial context only;
    one loop over the 2 (l1 - l0) - 1 stages keeps one call site per pass
    (compile time)."""
    nl = l1 - l0
    for stage in range(2 * nl - 1):
        if stage == nl - 1:
            _coarse(iv, fv, gv, W, l1 - 1)
        else:
            down = stage < nl - 1
            l = l0 + stage
            deg = pre
            if not down:
                l = l0 + 2 * (nl - 1) - stage
                deg = post
                _prolong(iv, fv, gv, W, l)
            if deg > 0:
                _smooth_dyn(iv, fv, gv, W, l, ti.cast(down, ti.i32), deg)
            if down:
                if pre > 0:
                    _residual_restrict(iv, fv, gv, W, l)
                else:
                    _restrict_rhs(iv, fv, gv, W, l)


# ---------------------------------------------- block preconditioner passes
@ti.func
def _prec_p_rhs(iv: T, W: T, V: T, j):
    """B_p = V[j, n_u:]."""
    n_u = iv[0]
    vb = j * iv[1] + n_u
    wb = BR * iv[21] + _lv(iv, iv[4], 1)
    for i in range(iv[1] - n_u):
        W[wb + i] = V[vb + i]


@ti.func
def _prec_u_rhs(iv: T, fv: T, W: T, V: T, j):
    """z_p = -X_p; B_u = V[j, :n_u] + Q z_p (z = row m + 1 of V)."""
    n_u = iv[0]
    n = iv[1]
    zb = (iv[15] + 1) * n
    nv = iv[21]
    xp = XR * nv + _lv(iv, iv[4], 1)
    for i in range(n - n_u):
        V[zb + n_u + i] = -W[xp + i]
    bu = BR * nv + _lv(iv, iv[2], 1)
    vb = j * n
    pq = _mp(iv, iv[7])
    for i in range(n_u):
        W[bu + i] = V[vb + i] + _rowdot(iv, fv, pq, i, V, zb + n_u)


@ti.func
def _prec_u_out(iv: T, W: T, V: T):
    zb = (iv[15] + 1) * iv[1]
    xu = XR * iv[21] + _lv(iv, iv[2], 1)
    for i in range(iv[0]):
        V[zb + i] = W[xu + i]


@ti.func
def _prec(iv: T, fv: T, gv: T, W: T, V: T, j):
    """z = P^-1 V[j], P = [[K, -Q], [0, -S^]]: y_p = -S^-1 r_p, then
    y_u = K^-1 (r_u + Q y_p). Serial context only (one V-cycle call site for
    both blocks keeps the compiled kernel small)."""
    _prec_p_rhs(iv, W, V, j)
    for blk in range(2):
        if blk == 1:
            _prec_u_rhs(iv, fv, W, V, j)
        b = 4 - 2 * blk  # header slots: pressure levels 4-5, displacement 2-3
        _vcycle(iv, fv, gv, W, iv[b], iv[b + 1], iv[18 - 2 * blk], iv[19 - 2 * blk])
    _prec_u_out(iv, W, V)


@ti.func
def _matvec(iv: T, fv: T, V: T, src, dst):
    """V[dst] = A V[src], A = [[K, -Q], [-Q^T, -C]]."""
    n_u = iv[0]
    n = iv[1]
    sb = src * n
    db = dst * n
    pk = _mp(iv, iv[6])
    pq = _mp(iv, iv[7])
    pt = _mp(iv, iv[8])
    pc = _mp(iv, iv[9])
    for i in range(n_u):
        V[db + i] = _rowdot(iv, fv, pk, i, V, sb) - _rowdot(iv, fv, pq, i, V, sb + n_u)
    for i in range(n - n_u):
        V[db + n_u + i] = -_rowdot(iv, fv, pt, i, V, sb) - _rowdot(iv, fv, pc, i, V, sb + n_u)


@ti.func
def _residual(iv: T, fv: T, V: T, dst, w2):
    """V[dst] = b - A x (x, b: rows m + 2, m + 3); returns its weighted norm."""
    m = iv[15]
    n = iv[1]
    _matvec(iv, fv, V, m + 2, dst)
    bb = (m + 3) * n
    db = dst * n
    for i in range(n):
        V[db + i] = V[bb + i] - V[db + i]
    return ti.sqrt(dot_rows(V, n, iv[0], w2, dst, dst))


@ti.func
def _scales(iv: T, fv: T, V: T, xr, br):
    """Block norms for x = V[xr], b = V[br]: (|r_u|, |r_p|, s_u, s_p) with
    r = b - A x and s the size of the terms that balance in each block:
    s_u = |K u| + |Q p| + |b_u|, s_p = |Q^T u| + |C p| + |b_p|."""
    n_u = iv[0]
    n = iv[1]
    xb = xr * n
    bb = br * n
    pk = _mp(iv, iv[6])
    pq = _mp(iv, iv[7])
    pt = _mp(iv, iv[8])
    pc = _mp(iv, iv[9])
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    for i in range(n_u):
        t1 = _rowdot(iv, fv, pk, i, V, xb)
        t2 = _rowdot(iv, fv, pq, i, V, xb + n_u)
        bi = V[bb + i]
        r = bi - t1 + t2
        a0 += r * r
        a1 += t1 * t1
        a2 += t2 * t2
        a3 += bi * bi
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    c3 = 0.0
    for i in range(n - n_u):
        t1 = _rowdot(iv, fv, pt, i, V, xb)
        t2 = _rowdot(iv, fv, pc, i, V, xb + n_u)
        bi = V[bb + n_u + i]
        r = bi + t1 + t2
        c0 += r * r
        c1 += t1 * t1
        c2 += t2 * t2
        c3 += bi * bi
    return ti.Vector([ti.sqrt(a0), ti.sqrt(c0), ti.sqrt(a1) + ti.sqrt(a2) + ti.sqrt(a3),
                      ti.sqrt(c1) + ti.sqrt(c2) + ti.sqrt(c3)])


# ------------------------------------------------------------ fused (CPU)
@ti.kernel
def vcycle_fused(iv: I1, fv: F1, gv: G1, W: F1, l0: ti.i32, l1: ti.i32, pre: ti.i32,
                 post: ti.i32):
    ti.loop_config(serialize=True)
    for _ in range(1):
        _vcycle(iv, fv, gv, W, l0, l1, pre, post)


@ti.kernel
def prec_fused(iv: I1, fv: F1, gv: G1, W: F1, V: F1, j: ti.i32):
    """V[m + 1] = P^-1 V[j]."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        _prec(iv, fv, gv, W, V, j)


@ti.func
def _residual_op(iv: T, fv: T, gv: T, W: T, V: T, w2):
    return _residual(iv, fv, V, 0, w2)


@ti.func
def _matvec_op(iv: T, fv: T, gv: T, W: T, V: T, src, dst):
    _matvec(iv, fv, V, src, dst)


_gmres = fused_gmres(_matvec_op, _prec, _residual_op)


@ti.kernel
def gmres_fused(iv: I1, fv: F1, gv: G1, W: F1, V: F1, Hs: F2, tol: ti.f64, maxit: ti.i32,
                passes: ti.i32, w2: ti.f64) -> V3:
    """Restarted right-preconditioned GMRES for A x = b from x (rows m + 2,
    m + 3 of V; x is updated in place) in the inner product u.v + w2 p.q
    (:func:`tcallus.linsolve.krylov.taichi_gmres.fused_gmres` on the step matrix and
    the block preconditioner). Stops when |b - A x| <= tol (true residual, checked at
    every restart) or after ``maxit`` iterations. Returns (iterations, final residual,
    initial residual), weighted norms."""
    out = V3(0.0, 0.0, 0.0)
    ti.loop_config(serialize=True)
    for _ in range(1):
        out = _gmres(iv, fv, gv, W, V, Hs, iv[0], tol, maxit, passes, w2)
    return out


# ------------------------------------------------ one pass per kernel (GPU)
@ti.kernel
def k_smooth(iv: I1, fv: F1, gv: G1, W: F1, l: ti.i32, zero: T, deg: T):
    _smooth(iv, fv, gv, W, l, zero, deg)


@ti.kernel
def k_residual_restrict(iv: I1, fv: F1, gv: G1, W: F1, l: ti.i32):
    _residual_restrict(iv, fv, gv, W, l)


@ti.kernel
def k_restrict_rhs(iv: I1, fv: F1, gv: G1, W: F1, l: ti.i32):
    _restrict_rhs(iv, fv, gv, W, l)


@ti.kernel
def k_coarse(iv: I1, fv: F1, gv: G1, W: F1, l: ti.i32):
    _coarse(iv, fv, gv, W, l)


@ti.kernel
def k_prolong(iv: I1, fv: F1, gv: G1, W: F1, l: ti.i32):
    _prolong(iv, fv, gv, W, l)


@ti.kernel
def k_prec_p_rhs(iv: I1, W: F1, V: F1, j: ti.i32):
    _prec_p_rhs(iv, W, V, j)


@ti.kernel
def k_prec_u_rhs(iv: I1, fv: F1, W: F1, V: F1, j: ti.i32):
    _prec_u_rhs(iv, fv, W, V, j)


@ti.kernel
def k_prec_u_out(iv: I1, W: F1, V: F1):
    _prec_u_out(iv, W, V)


@ti.kernel
def k_matvec(iv: I1, fv: F1, V: F1, src: ti.i32, dst: ti.i32):
    _matvec(iv, fv, V, src, dst)


@ti.kernel
def k_scales(iv: I1, fv: F1, V: F1, xr: ti.i32, br: ti.i32) -> ti.types.vector(4, ti.f64):
    return _scales(iv, fv, V, xr, br)


# ------------------------------------------------------- vector transfers
@ti.kernel
def set_row(A: F1, base: ti.i32, x: F1):
    """A[base:base + len(x)] = x."""
    for i in range(x.shape[0]):
        A[base + i] = x[i]


@ti.kernel
def get_row(A: F1, base: ti.i32, x: F1):
    for i in range(x.shape[0]):
        x[i] = A[base + i]
