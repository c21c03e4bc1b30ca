"""Taichi kernels of the matrix-free element operator and of preconditioned MINRES.

The operator is gathered row by row: unknown i collects, from every (element e,
local index a) with ``edof[e, a] = i`` (the incidence table: ``inc_ptr`` per row,
``inc_off`` the flat offset of row a of element e's matrix, ``inc_row`` the flat
offset of element e's unknowns), the row a of the element matrix times the
element's unknowns. The element matrices and unknowns are flat arrays; vectors
have n + 1 entries, the last one zero, where prescribed unknowns point. Every row is written by one thread and summed in a fixed order, so the
product does not depend on the thread count: no atomics, bitwise reproducible on
any backend. Reductions (dot products, norms) are summed per fixed chunk of
unknowns (``part``), then the chunks in order: reproducible as well.

MINRES (Paige & Saunders 1975, the updates of :func:`tcallus.linsolve.krylov.minres`)
keeps its scalars in the ndarray ``sc`` (slots below); one iteration is
:func:`_iteration`: three chunk-parallel loops and three one-thread scalar steps.
:func:`minres_steps` runs it once per launch with parallel loops (GPU backends and
large systems on the CPU); :func:`minres_fused` runs up to ``max_steps`` iterations in
one launch and one thread, the product scattered element by element
(:func:`_scatter_product`: each element's unknowns loaded once; no launch or dispatch
cost per iteration: small systems on the CPU). The two forms sum the product in
different orders (each is reproducible on its own).
"""
import taichi as ti

ARR = ti.types.ndarray()

# slots of sc
BETA, OLDB, ALPHA, DBAR, EPS, PHIBAR, CS, SN, PHI, GAMMA, DELTA, OLDEPS = range(12)
TARGET, DONE, ITER, MAXIT, PEND, BETA1 = range(12, 18)
N_SLOTS = 18
#: DONE: 0 running, 1 converged (phibar <= target), 2 breakdown (r^T M r < 0 or not
#: finite), 3 iteration limit
RUNNING, CONVERGED, BREAKDOWN, LIMIT = 0, 1, 2, 3


@ti.func
def _row(i, inc_ptr: ti.template(), inc_off: ti.template(), inc_row: ti.template(),
         Ae: ti.template(), edof: ti.template(), x: ti.template(), m: ti.template()):
    """(A x)_i: over the incidences k of row i, the element-matrix row at flat offset
    inc_off[k] times x at the element's unknowns edof[inc_row[k] + b] (a prescribed
    unknown points to the zero entry x[n])."""
    s = ti.cast(0.0, ti.f64)
    for k in range(inc_ptr[i], inc_ptr[i + 1]):
        o = inc_off[k]
        r = inc_row[k]
        for b in ti.static(range(m)):
            s += ti.cast(Ae[o + b], ti.f64) * x[edof[r + b]]
    return s


@ti.kernel
def apply(inc_ptr: ARR, inc_off: ARR, inc_row: ARR, Ae: ARR, edof: ARR, x: ARR, y: ARR,
          m: ti.template()):
    """y = A x."""
    for i in range(y.shape[0] - 1):
        y[i] = _row(i, inc_ptr, inc_off, inc_row, Ae, edof, x, m)


@ti.kernel
def block_norms(inc_ptr: ARR, inc_off: ARR, inc_row: ARR, Ae: ARR, edof: ARR, n_u: ti.i32,
                x: ARR, b: ARR, part: ARR, out: ARR, m: ti.template()):
    """Squared block norms of r = b - A x and of the terms that balance in each block
    equation, into out[0:8]: u rows |r|^2, |A_uu x_u|^2, |A_up x_p|^2, |b|^2, then the
    same over the p rows (chunked, summed in order)."""
    n = b.shape[0] - 1
    nch = part.shape[1]
    for c in range(nch):
        s = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt=ti.f64)
        for i in range(c * n // nch, (c + 1) * n // nch):
            tu = ti.cast(0.0, ti.f64)
            tp = ti.cast(0.0, ti.f64)
            for k in range(inc_ptr[i], inc_ptr[i + 1]):
                o = inc_off[k]
                rr = inc_row[k]
                for bb in ti.static(range(m)):
                    j = edof[rr + bb]
                    t = ti.cast(Ae[o + bb], ti.f64) * x[j]
                    if j < n_u:
                        tu += t
                    else:
                        tp += t
            r = b[i] - tu - tp
            o = 0
            if i >= n_u:
                o = 4
            s[o] += r * r
            s[o + 1] += tu * tu
            s[o + 2] += tp * tp
            s[o + 3] += b[i] * b[i]
        for q in ti.static(range(8)):
            part[q, c] = s[q]
    for _ in range(1):
        for q in range(8):
            t = ti.cast(0.0, ti.f64)
            for c in range(nch):
                t += part[q, c]
            out[q] = t


@ti.kernel
def minres_start(inc_ptr: ARR, inc_off: ARR, inc_row: ARR, Ae: ARR, edof: ARR, dinv: ARR,
                 b: ARR, x: ARR, r1: ARR, r2: ARR, y: ARR, v: ARR, w: ARR, w2: ARR,
                 sc: ARR, part: ARR, rtol: ti.f64, maxit: ti.f64, m: ti.template()):
    """r1 = r2 = b - A x, y = M r1, beta1 = sqrt(r1 . y), v = y / beta1, w = w2 = 0, the
    scalars of the first iteration; the target rtol |b|_M (|b|_M = sqrt(b . M b))."""
    n = b.shape[0] - 1
    nch = part.shape[1]
    for c in range(nch):
        s = ti.cast(0.0, ti.f64)
        sb = ti.cast(0.0, ti.f64)
        for i in range(c * n // nch, (c + 1) * n // nch):
            r = b[i] - _row(i, inc_ptr, inc_off, inc_row, Ae, edof, x, m)
            r1[i] = r
            r2[i] = r
            z = dinv[i] * r
            y[i] = z
            w[i] = 0.0
            w2[i] = 0.0
            s += r * z
            sb += b[i] * dinv[i] * b[i]
        part[0, c] = s
        part[1, c] = sb
    for _ in range(1):
        s = ti.cast(0.0, ti.f64)
        sb = ti.cast(0.0, ti.f64)
        for c in range(nch):
            s += part[0, c]
            sb += part[1, c]
        for k in range(N_SLOTS):
            sc[k] = 0.0
        sc[MAXIT] = maxit
        if not (s >= 0.0):  # negative or NaN
            sc[DONE] = BREAKDOWN
        else:
            beta1 = ti.sqrt(s)
            sc[BETA1] = beta1
            sc[BETA] = beta1
            sc[PHIBAR] = beta1
            sc[CS] = -1.0
            sc[TARGET] = rtol * ti.sqrt(sb)  # relative to |b|_M: a good start needs fewer
            if beta1 <= sc[TARGET]:
                sc[DONE] = CONVERGED
    for i in range(n):
        if sc[DONE] == RUNNING:
            v[i] = y[i] / sc[BETA]


@ti.func
def _scatter_product(Ae: ti.template(), edof: ti.template(), v: ti.template(), y: ti.template(),
                     m: ti.template()):
    """y += A v element by element (one thread: the scatter needs no atomics; each
    element's unknowns gathered once; y[n] collects the prescribed rows)."""
    ne = edof.shape[0] // m
    for e in range(ne):
        r = e * m
        for a in range(m):
            o = (r + a) * m
            s = ti.cast(0.0, ti.f64)
            for b in ti.static(range(m)):
                s += ti.cast(Ae[o + b], ti.f64) * v[edof[r + b]]
            y[edof[r + a]] += s


@ti.func
def _iteration(inc_ptr: ti.template(), inc_off: ti.template(), inc_row: ti.template(),
               Ae: ti.template(), edof: ti.template(), dinv: ti.template(), x: ti.template(),
               r1: ti.template(), r2: ti.template(), y: ti.template(), v: ti.template(),
               w: ti.template(), w2: ti.template(), sc: ti.template(), part: ti.template(),
               m: ti.template(), scatter: ti.template()):
    n = x.shape[0] - 1
    nch = part.shape[1]
    if ti.static(scatter):  # one thread: element by element, scattered
        if sc[DONE] == RUNNING:
            c1 = ti.cast(0.0, ti.f64)
            if sc[ITER] >= 1.0:
                c1 = sc[BETA] / sc[OLDB]
            for i in range(n):
                y[i] = -c1 * r1[i]
            _scatter_product(Ae, edof, v, y, m)
            y[n] = 0.0
            for c in range(nch):
                s = ti.cast(0.0, ti.f64)
                for i in range(c * n // nch, (c + 1) * n // nch):
                    s += v[i] * y[i]
                part[0, c] = s
    else:
        for c in range(nch):  # y = A v - (beta / old_beta) r1; v . y
            if sc[DONE] == RUNNING:
                c1 = ti.cast(0.0, ti.f64)
                if sc[ITER] >= 1.0:
                    c1 = sc[BETA] / sc[OLDB]
                s = ti.cast(0.0, ti.f64)
                for i in range(c * n // nch, (c + 1) * n // nch):
                    t = _row(i, inc_ptr, inc_off, inc_row, Ae, edof, v, m) - c1 * r1[i]
                    y[i] = t
                    s += v[i] * t
                part[0, c] = s
    for _ in range(1):
        if sc[DONE] == RUNNING:
            s = ti.cast(0.0, ti.f64)
            for c in range(nch):
                s += part[0, c]
            sc[ALPHA] = s
    for c in range(nch):  # y -= (alpha / beta) r2; r1 = r2; r2 = y; y = M r2; r2 . y
        if sc[DONE] == RUNNING:
            ab = sc[ALPHA] / sc[BETA]
            s = ti.cast(0.0, ti.f64)
            for i in range(c * n // nch, (c + 1) * n // nch):
                t = y[i] - ab * r2[i]
                r1[i] = r2[i]
                r2[i] = t
                z = dinv[i] * t
                y[i] = z
                s += t * z
            part[1, c] = s
    for _ in range(1):  # the rotations
        if sc[DONE] == RUNNING:
            s = ti.cast(0.0, ti.f64)
            for c in range(nch):
                s += part[1, c]
            if not (s >= 0.0):
                sc[DONE] = BREAKDOWN
            else:
                sc[OLDB] = sc[BETA]
                beta = ti.sqrt(s)
                sc[BETA] = beta
                alpha = sc[ALPHA]
                cs = sc[CS]
                sn = sc[SN]
                dbar = sc[DBAR]
                sc[OLDEPS] = sc[EPS]
                sc[DELTA] = cs * dbar + sn * alpha
                gbar = sn * dbar - cs * alpha
                sc[EPS] = sn * beta
                sc[DBAR] = -cs * beta
                gamma = ti.max(ti.sqrt(gbar * gbar + beta * beta), 2.220446049250313e-16)
                sc[GAMMA] = gamma
                sc[CS] = gbar / gamma
                sc[SN] = beta / gamma
                sc[PHI] = sc[CS] * sc[PHIBAR]
                sc[PHIBAR] = sc[SN] * sc[PHIBAR]
                if ti.abs(sc[PHIBAR]) <= sc[TARGET] or beta == 0.0:
                    sc[PEND] = 1.0
    for c in range(nch):  # w = (v - old_eps w1 - delta w2) / gamma; x += phi w; v = y / beta
        if sc[DONE] == RUNNING:
            oe = sc[OLDEPS]
            de = sc[DELTA]
            gi = 1.0 / sc[GAMMA]
            phi = sc[PHI]
            bi = ti.cast(0.0, ti.f64)
            if sc[BETA] > 0.0:
                bi = 1.0 / sc[BETA]
            for i in range(c * n // nch, (c + 1) * n // nch):
                wo = w[i]
                nw = (v[i] - oe * w2[i] - de * wo) * gi
                w2[i] = wo
                w[i] = nw
                x[i] += phi * nw
                v[i] = y[i] * bi
    for _ in range(1):
        if sc[DONE] == RUNNING:
            sc[ITER] += 1.0
            if sc[PEND] != 0.0:
                sc[DONE] = CONVERGED
            elif not (ti.abs(sc[PHIBAR]) < 1e300):
                sc[DONE] = BREAKDOWN
            elif sc[ITER] >= sc[MAXIT]:
                sc[DONE] = LIMIT


@ti.kernel
def minres_steps(inc_ptr: ARR, inc_off: ARR, inc_row: ARR, Ae: ARR, edof: ARR, dinv: ARR,
                 x: ARR, r1: ARR, r2: ARR, y: ARR, v: ARR, w: ARR, w2: ARR, sc: ARR,
                 part: ARR, m: ti.template()):
    """One MINRES iteration (nothing once sc[DONE] is set), its loops in parallel."""
    _iteration(inc_ptr, inc_off, inc_row, Ae, edof, dinv, x, r1, r2, y, v, w, w2, sc, part, m,
               False)


@ti.kernel
def minres_fused(inc_ptr: ARR, inc_off: ARR, inc_row: ARR, Ae: ARR, edof: ARR, dinv: ARR,
                 x: ARR, r1: ARR, r2: ARR, y: ARR, v: ARR, w: ARR, w2: ARR, sc: ARR,
                 part: ARR, max_steps: ti.i32, m: ti.template()):
    """Up to ``max_steps`` MINRES iterations in one launch, in one thread."""
    for _ in range(1):
        for _k in range(max_steps):
            if sc[DONE] == RUNNING:
                _iteration(inc_ptr, inc_off, inc_row, Ae, edof, dinv, x, r1, r2, y, v, w, w2,
                           sc, part, m, True)
