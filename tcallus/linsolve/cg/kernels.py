"""Taichi kernels for Jacobi-preconditioned CG on a CSR matrix.

Two variants with the same arithmetic:

* ``pcg_fused``: the whole iteration loop in one kernel launch with
  serialised inner loops. On this project's CPUs serial loops beat the
  2-thread pool per element and the launch cost (~0.1-0.2 ms per parallel
  kernel) disappears (measured on the 2-core development machine: a parallel
  loop over the 2-thread pool costs ~0.1 ms, a Python-scope kernel call
  13-20 us; a CG with fused passes ran ~3x faster than scipy's CG with the
  same preconditioner on a 1024^2 Poisson problem).
* ``spmv_dot`` / ``update_residual`` / ``update_direction``: one parallel
  kernel per pass, driven from Python; this is the variant for GPU backends.
"""

import taichi as ti

F1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
V2 = ti.types.vector(2, ti.f64)


@ti.kernel
def pcg_fused(indptr: I1, indices: I1, data: F1, dinv: F1, b: F1, x: F1,
              r: F1, z: F1, p: F1, q: F1, tol2: ti.f64, maxit: ti.i32) -> V2:
    """Solve A x = b in place from the initial x. Returns (iterations, |r|^2)."""
    n = b.shape[0]
    it = 0
    rr = 0.0
    ti.loop_config(serialize=True)
    for _ in range(1):
        rz = 0.0
        rr = 0.0
        for i in range(n):
            s = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                s += data[k] * x[indices[k]]
            r[i] = b[i] - s
            z[i] = dinv[i] * r[i]
            p[i] = z[i]
            rz += r[i] * z[i]
            rr += r[i] * r[i]
        while it < maxit and rr > tol2:
            pq = 0.0
            for i in range(n):
                s = 0.0
                for k in range(indptr[i], indptr[i + 1]):
                    s += data[k] * p[indices[k]]
                q[i] = s
                pq += p[i] * s
            a = rz / pq
            rz_new = 0.0
            rr = 0.0
            for i in range(n):
                x[i] += a * p[i]
                r[i] -= a * q[i]
                z[i] = dinv[i] * r[i]
                rz_new += r[i] * z[i]
                rr += r[i] * r[i]
            beta = rz_new / rz
            rz = rz_new
            for i in range(n):
                p[i] = z[i] + beta * p[i]
            it += 1
    return V2(ti.cast(it, ti.f64), rr)


@ti.kernel
def residual_init(indptr: I1, indices: I1, data: F1, dinv: F1, b: F1, x: F1,
                  r: F1, z: F1, p: F1) -> V2:
    """r = b - A x, z = D^-1 r, p = z. Returns (r.z, r.r)."""
    rz = 0.0
    rr = 0.0
    for i in range(b.shape[0]):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        ri = b[i] - s
        r[i] = ri
        z[i] = dinv[i] * ri
        p[i] = z[i]
        rz += ri * z[i]
        rr += ri * ri
    return V2(rz, rr)


@ti.kernel
def spmv_dot(indptr: I1, indices: I1, data: F1, p: F1, q: F1) -> ti.f64:
    """q = A p; returns p.q."""
    pq = 0.0
    for i in range(p.shape[0]):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * p[indices[k]]
        q[i] = s
        pq += p[i] * s
    return pq


@ti.kernel
def update_residual(a: ti.f64, dinv: F1, x: F1, r: F1, z: F1, p: F1, q: F1) -> V2:
    """x += a p, r -= a q, z = D^-1 r. Returns (r.z, r.r)."""
    rz = 0.0
    rr = 0.0
    for i in range(x.shape[0]):
        x[i] += a * p[i]
        ri = r[i] - a * q[i]
        r[i] = ri
        z[i] = dinv[i] * ri
        rz += ri * z[i]
        rr += ri * ri
    return V2(rz, rr)


@ti.kernel
def update_direction(beta: ti.f64, z: F1, p: F1):
    for i in range(p.shape[0]):
        p[i] = z[i] + beta * p[i]
