"""Taichi kernels of the multifrontal forward and backward substitution.

The Python solve of :class:`~tcallus.linsolve.direct.multifrontal.MultifrontalFactor`
makes two BLAS calls and a gather/scatter per front (1701 fronts at L2), so
much of its time is call overhead. These kernels run the same substitution in
compiled loops, front after front, on the factor rounded to float32 that
preconditions the large-strain GMRES, with the sums in float64.

Layouts (both at the factor buffer's offsets ``fac_off[f]``): ``buf``, the
factor's own, for the backward substitution: per front its packed lower own x
own triangle column by column (LAPACK's packed 'L'), then its bnd x own block in
Fortran order; ``fwd`` (:func:`row_layout`), for the forward substitution: the
triangle row by row, then the bnd x own block in C order. So every inner loop is
a dot product over contiguous entries. ``y`` is in elimination order, where front
f's own unknowns are ``y[own_start[f] : own_start[f] + own_size[f]]`` and its
boundary unknowns ``bnd_pos[bnd_ptr[f] : bnd_ptr[f + 1]]``.

Parallel form: the tree is split into independent subtrees (tasks, each a
postorder range of fronts) and the top fronts above them. Forward: the tasks
in parallel, updates to top unknowns going to the task's own row of
``delta`` (no two tasks write the same entry), then, in one thread, the
deltas subtracted in task order and the top fronts; backward: the top fronts
in one thread, then the tasks in parallel (they only read top unknowns). So
the result does not depend on the thread count or timing: bitwise
reproducible.
"""
import taichi as ti

ARR = ti.types.ndarray(ndim=1)
I64_1D = ti.types.ndarray(dtype=ti.i64, ndim=1)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
F64_2D = ti.types.ndarray(dtype=ti.f64, ndim=2)


@ti.func
def _backward_front(f: ti.i32, t: ti.i32, y: ti.template(), buf: ti.template(),
                    own_start: ti.template(), own_size: ti.template(), fac_off: ti.template(),
                    bnd_ptr: ti.template(), bnd_pos: ti.template(), acc: ti.template()):
    a = own_start[f]
    s = own_size[f]
    o = fac_off[f]
    b0 = bnd_ptr[f]
    b = bnd_ptr[f + 1] - b0
    if b > 0:  # z_own = y_own - L21^T y_bnd
        o2 = o + s * (s + 1) // 2
        for i in range(b):
            acc[t, i] = y[bnd_pos[b0 + i]]
        for j in range(s):
            cj = o2 + j * b
            v = 0.0
            for i in range(b):
                v += ti.cast(buf[cj + i], ti.f64) * acc[t, i]
            y[a + j] -= v
    for jj in range(s):  # L11^T y_own = z_own, last column first
        j = s - 1 - jj
        c = o + j * s - j * (j - 1) // 2
        v = y[a + j]
        for i in range(j + 1, s):
            v -= ti.cast(buf[c + i - j], ti.f64) * y[a + i]
        y[a + j] = v / ti.cast(buf[c], ti.f64)


@ti.kernel
def substitute(b: F64_1D, x: F64_1D, y: F64_1D, order: I32_1D, fwd: ARR, buf: ARR,
               own_start: I32_1D,
               own_size: I32_1D, fac_off: I64_1D, bnd_ptr: I32_1D, bnd_pos: I32_1D,
               top_index: I32_1D, task_first: I32_1D, task_end: I32_1D, tops: I32_1D,
               top_pos: I32_1D, sign: F64_1D, acc: F64_2D, delta: F64_2D,
               serial: ti.template()):
    """x = A^-1 b: y = b in elimination order; forward substitution of the tasks (in
    parallel), then in one thread the deltas subtracted in task order and the top
    fronts forward; the signs J; the top fronts backward (one thread), the tasks
    backward (in parallel); x = y in the original order. ``serial`` (one task): every
    loop in this thread, which saves the thread pool's dispatch (~0.1 ms a parallel
    loop on the 2-core machine, against ~2 ms for the whole solve at L0)."""
    ti.loop_config(serialize=serial)
    for i in range(y.shape[0]):
        y[i] = b[order[i]]
    ti.loop_config(block_dim=1, serialize=serial)
    for t in range(task_first.shape[0]):
        for k in range(delta.shape[1]):
            delta[t, k] = 0.0
        for f in range(task_first[t], task_end[t]):
            _forward_front_rows(f, t, 1, y, fwd, own_start, own_size, fac_off, bnd_ptr,
                                bnd_pos, top_index, delta)
    ti.loop_config(serialize=True)
    for _ in range(1):
        for k in range(top_pos.shape[0]):
            for t in range(delta.shape[0]):
                y[top_pos[k]] -= delta[t, k]
        for m in range(tops.shape[0]):
            _forward_front_rows(tops[m], 0, 0, y, fwd, own_start, own_size, fac_off,
                                bnd_ptr, bnd_pos, top_index, delta)
    ti.loop_config(serialize=serial)
    for i in range(y.shape[0]):
        y[i] *= sign[i]
    ti.loop_config(serialize=True)
    for _ in range(1):
        for mm in range(tops.shape[0]):
            _backward_front(tops[tops.shape[0] - 1 - mm], 0, y, buf, own_start, own_size,
                            fac_off, bnd_ptr, bnd_pos, acc)
    ti.loop_config(block_dim=1, serialize=serial)
    for t in range(task_first.shape[0]):
        for ff in range(task_end[t] - task_first[t]):
            _backward_front(task_end[t] - 1 - ff, t, y, buf, own_start, own_size, fac_off,
                            bnd_ptr, bnd_pos, acc)
    ti.loop_config(serialize=serial)
    for i in range(y.shape[0]):
        x[order[i]] = y[i]


@ti.kernel
def to_single(src: F64_1D, dst: ti.types.ndarray(dtype=ti.f32, ndim=1)):
    """dst = src rounded to float32 (in parallel)."""
    for i in range(src.shape[0]):
        dst[i] = ti.cast(src[i], ti.f32)


@ti.func
def _forward_front_rows(f: ti.i32, t: ti.i32, use_delta: ti.i32, y: ti.template(),
                        fwd: ti.template(), own_start: ti.template(), own_size: ti.template(),
                        fac_off: ti.template(), bnd_ptr: ti.template(), bnd_pos: ti.template(),
                        top_index: ti.template(), delta: ti.template()):
    """:func:`_forward_front` on the row layout of :func:`row_layout`: every sum a
    dot product over contiguous entries (no stores in the inner loops)."""
    a = own_start[f]
    s = own_size[f]
    o = fac_off[f]
    for i in range(s):  # L11 y_own = z_own, row by row
        r = o + i * (i + 1) // 2
        v = y[a + i]
        for j in range(i):
            v -= ti.cast(fwd[r + j], ti.f64) * y[a + j]
        y[a + i] = v / ti.cast(fwd[r + i], ti.f64)
    b0 = bnd_ptr[f]
    b = bnd_ptr[f + 1] - b0
    o2 = o + s * (s + 1) // 2
    for i in range(b):  # y_bnd -= L21 y_own, row by row
        r = o2 + i * s
        v = 0.0
        for j in range(s):
            v += ti.cast(fwd[r + j], ti.f64) * y[a + j]
        pos = bnd_pos[b0 + i]
        k = top_index[pos]
        if use_delta != 0 and k >= 0:
            delta[t, k] += v
        else:
            y[pos] -= v


@ti.kernel
def row_layout(buf: F64_1D, fwd: ti.types.ndarray(dtype=ti.f32, ndim=1), own_size: I32_1D,
               fac_off: I64_1D, bnd_ptr: I32_1D):
    """fwd = the factor ``buf`` rounded to float32 in the row layout of the forward
    substitution: per front (same offsets) its own triangle packed row by row (row i:
    L[i, 0..i]), then L21 row by row (b x s, C order)."""
    _row_layout(buf, fwd, own_size, fac_off, bnd_ptr, ti.f32)


@ti.kernel
def row_layout_double(buf: F64_1D, fwd: F64_1D, own_size: I32_1D, fac_off: I64_1D,
                      bnd_ptr: I32_1D):
    """:func:`row_layout` in float64 (the double-precision compiled solve)."""
    _row_layout(buf, fwd, own_size, fac_off, bnd_ptr, ti.f64)


@ti.func
def _row_layout(buf: ti.template(), fwd: ti.template(), own_size: ti.template(),
                fac_off: ti.template(), bnd_ptr: ti.template(), dt: ti.template()):
    for f in range(own_size.shape[0]):
        s = own_size[f]
        o = fac_off[f]
        b = bnd_ptr[f + 1] - bnd_ptr[f]
        for j in range(s):
            c = o + j * s - j * (j - 1) // 2
            for i in range(j, s):
                fwd[o + i * (i + 1) // 2 + j] = ti.cast(buf[c + i - j], dt)
        o2 = o + s * (s + 1) // 2
        for j in range(s):
            for i in range(b):
                fwd[o2 + i * s + j] = ti.cast(buf[o2 + j * b + i], dt)
