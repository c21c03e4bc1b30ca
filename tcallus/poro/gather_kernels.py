"""Taichi kernels that sum element arrays into CSR data and dof vectors by a gather.

Deterministic and in the order of :class:`~tcallus.poro.assembly._Scatter`'s
``np.bincount``: output slot s is ``((0 + v[src[ptr[s]]]) + v[src[ptr[s] + 1]]) + ...``
over its contributions in ascending flat element-array index (the plan of
:meth:`~tcallus.poro.assembly._Scatter.gather_plan`), one thread per slot, no
atomics: the sums are bitwise those of the bincount, run after run. ``values``
are the element arrays flattened (a contiguous ``reshape(-1)`` view).
"""
import taichi as ti

F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)


@ti.func
def _sum(values: ti.template(), src: ti.template(), ptr: ti.template(), s: ti.i32) -> ti.f64:
    acc = 0.0
    for k in range(ptr[s], ptr[s + 1]):
        acc += values[src[k]]
    return acc


@ti.kernel
def gather_residual(fs: F64_1D, fp: F64_1D, mj: F64_1D, md: F64_1D,
                    src_u: I32_1D, ptr_u: I32_1D, src_p: I32_1D, ptr_p: I32_1D,
                    out_fs: F64_1D, out_fp: F64_1D, out_mj: F64_1D, out_md: F64_1D):
    """The four residual vectors: fs, fp on the u dofs, mj, md on the p dofs."""
    for s in range(out_fs.shape[0]):
        out_fs[s] = _sum(fs, src_u, ptr_u, s)
        out_fp[s] = _sum(fp, src_u, ptr_u, s)
    for s in range(out_mj.shape[0]):
        out_mj[s] = _sum(mj, src_p, ptr_p, s)
        out_md[s] = _sum(md, src_p, ptr_p, s)


@ti.kernel
def gather_tangent(Ke: F64_1D, Qe: F64_1D, He: F64_1D, Ge: F64_1D,
                   src_k: I32_1D, ptr_k: I32_1D, src_q: I32_1D, ptr_q: I32_1D,
                   src_p: I32_1D, ptr_p: I32_1D, l_data: F64_1D,
                   out_k: F64_1D, out_q: F64_1D, out_c: F64_1D, out_g: F64_1D):
    """CSR data of K (pattern of K), Q and G (pattern of Q), C = H + L (pattern of the
    pressure blocks; ``l_data`` the stabilisation's data on it, added after the sum)."""
    for s in range(out_k.shape[0]):
        out_k[s] = _sum(Ke, src_k, ptr_k, s)
    for s in range(out_q.shape[0]):
        out_q[s] = _sum(Qe, src_q, ptr_q, s)
        out_g[s] = _sum(Ge, src_q, ptr_q, s)
    for s in range(out_c.shape[0]):
        out_c[s] = _sum(He, src_p, ptr_p, s) + l_data[s]


@ti.kernel
def take(values: F64_1D, idx: I32_1D, out: F64_1D):
    """out[k] = values[idx[k]] (the few contributions of the long slots, read from an
    element array on a device)."""
    for k in range(out.shape[0]):
        out[k] = values[idx[k]]
