"""Vector kernels of the device-resident Krylov and multigrid passes (``mf-mg`` on a GPU).

Every vector is a flat f64 Taichi ndarray; a Krylov basis is one flat ndarray of rows
of a fixed stride. Ranges are given as (offset, count). Reductions are summed per fixed
chunk of :data:`CHUNK` entries, then the chunks in order (two loops of one kernel), so
a result does not depend on the thread count or the backend's scheduling: reproducible
bit for bit, as the products of the on-the-fly operators (coloured, no atomics).

No ``from __future__ import annotations`` here: Taichi needs evaluated annotations.
"""
import taichi as ti

ARR = ti.types.ndarray()
#: entries summed serially per reduction chunk (then the chunks in order)
CHUNK = 2048


def chunks(count: int) -> int:
    """Reduction chunks of ``count`` entries (>= 1)."""
    return max(1, -(-int(count) // CHUNK))


@ti.kernel
def scaled_copy(src: ARR, soff: ti.i32, dst: ARR, doff: ti.i32, count: ti.i32, alpha: ti.f64):
    """dst[doff:doff + count] = alpha src[soff:soff + count]."""
    for i in range(count):
        dst[doff + i] = alpha * src[soff + i]


@ti.kernel
def axpy(dst: ARR, doff: ti.i32, alpha: ti.f64, src: ARR, soff: ti.i32, count: ti.i32):
    """dst[doff:doff + count] += alpha src[soff:soff + count]."""
    for i in range(count):
        dst[doff + i] += alpha * src[soff + i]


@ti.kernel
def fill(dst: ARR, doff: ti.i32, count: ti.i32, value: ti.f64):
    """dst[doff:doff + count] = value."""
    for i in range(count):
        dst[doff + i] = value


@ti.kernel
def block_scale(src: ARR, soff: ti.i32, dst: ARR, doff: ti.i32, n_u: ti.i32, n: ti.i32,
                wu: ti.f64, wp: ti.f64):
    """dst[doff + i] = src[soff + i] x (wu for i < n_u, wp for n_u <= i < n); the entry
    dst[doff + n] (the operators' zero of the prescribed unknowns) set to 0."""
    for i in range(n):
        w = wu
        if i >= n_u:
            w = wp
        dst[doff + i] = w * src[soff + i]
    dst[doff + n] = 0.0


@ti.kernel
def weighted_residual(b: ARR, Ax: ARR, dst: ARR, doff: ti.i32, n_u: ti.i32, n: ti.i32,
                      wu: ti.f64, wp: ti.f64):
    """dst[doff + i] = w_i (b_i - (A x)_i) (the block weights wu, wp); dst[doff + n] = 0."""
    for i in range(n):
        w = wu
        if i >= n_u:
            w = wp
        dst[doff + i] = w * (b[i] - Ax[i])
    dst[doff + n] = 0.0


@ti.kernel
def difference(a: ARR, b: ARR, dst: ARR, lo: ti.i32, count: ti.i32):
    """dst[lo + t] = a[lo + t] - b[lo + t], t < count."""
    for t in range(count):
        dst[lo + t] = a[lo + t] - b[lo + t]


@ti.kernel
def dot(a: ARR, aoff: ti.i32, b: ARR, boff: ti.i32, count: ti.i32, part: ARR) -> ti.f64:
    """sum a[aoff + i] b[boff + i], i < count (chunked: ``part`` >= chunks(count))."""
    nc = (count + CHUNK - 1) // CHUNK
    for c in range(nc):
        s = 0.0
        for i in range(c * CHUNK, ti.min(count, (c + 1) * CHUNK)):
            s += a[aoff + i] * b[boff + i]
        part[c] = s
    total = 0.0
    ti.loop_config(serialize=True)
    for c in range(nc):
        total += part[c]
    return total


@ti.kernel
def multi_dot(V: ARR, stride: ti.i32, rows: ti.i32, w: ARR, woff: ti.i32, count: ti.i32,
              part: ARR, out: ARR):
    """out[k] = V[k stride : k stride + count] . w[woff : woff + count], k < rows
    (chunked: ``part`` >= rows x chunks(count))."""
    nc = (count + CHUNK - 1) // CHUNK
    for t in range(rows * nc):
        k = t // nc
        c = t % nc
        s = 0.0
        base = k * stride
        for i in range(c * CHUNK, ti.min(count, (c + 1) * CHUNK)):
            s += V[base + i] * w[woff + i]
        part[t] = s
    for k in range(rows):
        s = 0.0
        for c in range(nc):
            s += part[k * nc + c]
        out[k] = s


@ti.kernel
def combine_rows(V: ARR, stride: ti.i32, rows: ti.i32, y: ARR, dst: ARR, doff: ti.i32,
                 count: ti.i32, keep: ti.f64, sign: ti.f64):
    """dst[doff + i] = keep dst[doff + i] + sign sum_k y[k] V[k stride + i], k < rows
    (i < count): the Gram-Schmidt subtraction (keep 1, sign -1) and the update's
    combination of the basis (keep 0, sign 1). keep 0 does not read dst."""
    for i in range(count):
        s = 0.0
        for k in range(rows):
            s += y[k] * V[k * stride + i]
        if keep == 0.0:
            dst[doff + i] = sign * s
        else:
            dst[doff + i] = keep * dst[doff + i] + sign * s


@ti.kernel
def block_sums(b: ARR, Au: ARR, Ap: ARR, n_u: ti.i32, n: ti.i32, part: ARR
               ) -> ti.types.vector(8, ti.f64):
    """The squared norms (|r_u|, |r_p|, |(A u)_u|, |(A p)_u|, |b_u|, |(A u)_p|,
    |(A p)_p|, |b_p|)^2 of r = b - A u - A p, u and p the two blocks of x applied
    separately (``Au``, ``Ap``), per block of rows (chunked: ``part`` >= 8 chunks(n))."""
    nc = (n + CHUNK - 1) // CHUNK
    for c in range(nc):
        s = ti.Vector.zero(ti.f64, 8)
        for i in range(c * CHUNK, ti.min(n, (c + 1) * CHUNK)):
            r = b[i] - Au[i] - Ap[i]
            v = ti.Vector([r * r, 0.0, Au[i] * Au[i], Ap[i] * Ap[i], b[i] * b[i], 0.0, 0.0, 0.0])
            if i >= n_u:
                v = ti.Vector([0.0, r * r, 0.0, 0.0, 0.0, Au[i] * Au[i], Ap[i] * Ap[i],
                               b[i] * b[i]])
            s += v
        for q in ti.static(range(8)):
            part[8 * c + q] = s[q]
    total = ti.Vector.zero(ti.f64, 8)
    ti.loop_config(serialize=True)
    for c in range(nc):
        for q in ti.static(range(8)):
            total[q] += part[8 * c + q]
    return total


@ti.kernel
def csr_apply(indptr: ARR, indices: ARR, data: ARR, rows: ti.i32, src: ARR, soff: ti.i32,
              dst: ARR, doff: ti.i32, accumulate: ti.i32):
    """dst[doff + i] (= or +=) sum_k data[k] src[soff + indices[k]], k in row i of the CSR
    matrix (indptr, indices, data), i < rows."""
    for i in range(rows):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * src[soff + indices[k]]
        if accumulate != 0:
            dst[doff + i] += s
        else:
            dst[doff + i] = s


@ti.kernel
def chebyshev_start(x: ARR, r: ARR, d: ARR, b: ARR, Ax: ARR, dinv: ARR, lo: ti.i32,
                    count: ti.i32, theta: ti.f64, from_zero: ti.i32):
    """The first Chebyshev step of :meth:`Hierarchy.smooth` on rows lo..lo+count:
    r = D^-1 (b - A x) (b alone from zero), d = r / theta, x = d (from zero) or x + d."""
    for t in range(count):
        i = lo + t
        res = b[i]
        if from_zero == 0:
            res -= Ax[i]
        ri = dinv[i] * res
        r[i] = ri
        di = ri / theta
        d[i] = di
        if from_zero != 0:
            x[i] = di
        else:
            x[i] += di


@ti.kernel
def chebyshev_next(x: ARR, r: ARR, d: ARR, Ad: ARR, dinv: ARR, lo: ti.i32, count: ti.i32,
                   a: ti.f64, c: ti.f64):
    """A further Chebyshev step: r -= D^-1 A d, d = a d + c r, x += d (rows lo..)."""
    for t in range(count):
        i = lo + t
        ri = r[i] - dinv[i] * Ad[i]
        r[i] = ri
        di = a * d[i] + c * ri
        d[i] = di
        x[i] += di


@ti.kernel
def shifted_negate(y: ARR, x: ARR, extra: ARR, lo: ti.i32, count: ti.i32):
    """y[lo + t] = -y[lo + t] + extra[t] x[lo + t]: the pressure block's fine operator
    C p + diag(schur_mass) p from the operator's -C p."""
    for t in range(count):
        i = lo + t
        y[i] = -y[i] + extra[t] * x[i]
