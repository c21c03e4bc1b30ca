"""The trilinear hexahedral Q1-Q1 poroelastic element (3D, Taichi kernel).

The 3D counterpart of the axisymmetric element of :mod:`tcallus.poro.elements`: the
same small-strain biphasic u-p operator, the same Aguilar et al. (2008) pressure
stabilisation (beta_d = f h_d^2 / H_A on d/dx_d, on the pressure increment), on an
element of a rectilinear :class:`~tcallus.grids.structured.StructuredGrid` (axis-aligned
box, so the Jacobian is diagonal). Lean scalar form with runtime Gauss loops (no
``ti.Matrix`` algebra, no static unrolls) to keep the compile time short; ndarray
arguments, so it compiles once for every grid shape.

Local node ``a`` = 0..7 has the offset bits ``(a & 1, (a >> 1) & 1, (a >> 2) & 1)``
(the grid's convention); local displacement dof ``3 a + c`` (c = 0, 1, 2: u_x, u_y,
u_z). 2 x 2 x 2 Gauss quadrature. Inputs per element: the Lame constants (MPa),
permeability (mm^4/(N s)), Biot alpha, storage 1/M (1/MPa). Outputs per element e
(flat C-order index):

    Ke[e, 24, 24]  solid stiffness  int B^T D B dV                   (N/mm)
    Qe[e, 24, 8]   coupling         int alpha div(N_u) N_p dV        (mm^2)
    He[e, 8, 8]    Darcy            int k grad N_p . grad N_p dV     (mm^5/N/s)
    Le[e, 8, 8]    stabilisation    int sum_d beta_d dN/dx_d dN/dx_d dV (mm^5/N)
    Me[e, 8, 8]    storage          int (1/M) N_p N_p dV             (mm^5/N)

with K^{ij}_{ab} = int lam d_i N_a d_j N_b + mu (d_j N_a d_i N_b + delta_ij grad N_a .
grad N_b) (isotropic elasticity, sigma = lam tr(eps) I + 2 mu eps).
"""
import taichi as ti

from .kernel_funcs import zero_poro_element

F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
F64_2D = ti.types.ndarray(dtype=ti.f64, ndim=2)
F64_3D = ti.types.ndarray(dtype=ti.f64, ndim=3)
I64_2D = ti.types.ndarray(dtype=ti.i64, ndim=2)


@ti.func
def _shape(a: ti.i32, xi: ti.f64, eta: ti.f64, zeta: ti.f64, hx: ti.f64, hy: ti.f64,
           hz: ti.f64):
    """N_a and its x, y, z derivatives at the reference point (xi, eta, zeta)."""
    sx = 2.0 * ti.cast(a & 1, ti.f64) - 1.0
    sy = 2.0 * ti.cast((a >> 1) & 1, ti.f64) - 1.0
    sz = 2.0 * ti.cast((a >> 2) & 1, ti.f64) - 1.0
    fx = 0.5 * (1.0 + sx * xi)
    fy = 0.5 * (1.0 + sy * eta)
    fz = 0.5 * (1.0 + sz * zeta)
    return fx * fy * fz, sx / hx * fy * fz, fx * sy / hy * fz, fx * fy * sz / hz


@ti.func
def _box(e: ti.i32, x_nodes: ti.template(), y_nodes: ti.template(), z_nodes: ti.template()):
    """Edge lengths (hx, hy, hz) of element e (flat C-order index)."""
    ny = y_nodes.shape[0] - 1
    nz = z_nodes.shape[0] - 1
    i = e // (ny * nz)
    j = (e // nz) % ny
    k = e % nz
    return x_nodes[i + 1] - x_nodes[i], y_nodes[j + 1] - y_nodes[j], z_nodes[k + 1] - z_nodes[k]


@ti.func
def _stabilisation(e: ti.i32, lam_e: ti.template(), mu_e: ti.template(), stab: ti.f64,
                   hx: ti.f64, hy: ti.f64, hz: ti.f64):
    """(lam, mu, bx, by, bz) of element e: its Lame parameters and the pressure
    stabilisation's coefficients stab h_i^2 / (lam + 2 mu) along each axis."""
    lam = lam_e[e]
    mu = mu_e[e]
    Ha = lam + 2.0 * mu
    return lam, mu, stab * hx * hx / Ha, stab * hy * hy / Ha, stab * hz * hz / Ha


@ti.kernel
def element_matrices(
    x_nodes: F64_1D, y_nodes: F64_1D, z_nodes: F64_1D, elements: I32_1D,
    lam_e: F64_1D, mu_e: F64_1D, perm: F64_1D, alpha: F64_1D, storage: F64_1D,
    stab_factor: ti.f64,
    Ke: F64_3D, Qe: F64_3D, He: F64_3D, Le: F64_3D, Me: F64_3D,
):
    g = 1.0 / ti.sqrt(3.0)
    for kk in range(elements.shape[0]):  # row kk: the element elements[kk] (the active
        e = elements[kk]                 # ones: no rows for void voxels)
        zero_poro_element(kk, Ke, Qe, He, Le, Me)
        hx, hy, hz = _box(e, x_nodes, y_nodes, z_nodes)
        lam, mu, bx, by, bz = _stabilisation(e, lam_e, mu_e, stab_factor, hx, hy, hz)
        w = 0.125 * hx * hy * hz  # Gauss weight 1 x detJ
        for q in range(8):
            xi = (2.0 * ti.cast(q & 1, ti.f64) - 1.0) * g
            eta = (2.0 * ti.cast((q >> 1) & 1, ti.f64) - 1.0) * g
            zeta = (2.0 * ti.cast((q >> 2) & 1, ti.f64) - 1.0) * g
            for a in range(8):
                Na, ax, ay, az = _shape(a, xi, eta, zeta, hx, hy, hz)
                for b in range(8):
                    Nb, bx_, by_, bz_ = _shape(b, xi, eta, zeta, hx, hy, hz)
                    gg = ax * bx_ + ay * by_ + az * bz_
                    # K^{ij}_{ab}: lam d_i Na d_j Nb + mu (d_j Na d_i Nb + delta_ij gg)
                    Ke[kk, 3 * a, 3 * b] += w * (lam * ax * bx_ + mu * (ax * bx_ + gg))
                    Ke[kk, 3 * a, 3 * b + 1] += w * (lam * ax * by_ + mu * ay * bx_)
                    Ke[kk, 3 * a, 3 * b + 2] += w * (lam * ax * bz_ + mu * az * bx_)
                    Ke[kk, 3 * a + 1, 3 * b] += w * (lam * ay * bx_ + mu * ax * by_)
                    Ke[kk, 3 * a + 1, 3 * b + 1] += w * (lam * ay * by_ + mu * (ay * by_ + gg))
                    Ke[kk, 3 * a + 1, 3 * b + 2] += w * (lam * ay * bz_ + mu * az * by_)
                    Ke[kk, 3 * a + 2, 3 * b] += w * (lam * az * bx_ + mu * ax * bz_)
                    Ke[kk, 3 * a + 2, 3 * b + 1] += w * (lam * az * by_ + mu * ay * bz_)
                    Ke[kk, 3 * a + 2, 3 * b + 2] += w * (lam * az * bz_ + mu * (az * bz_ + gg))
                    Qe[kk, 3 * a, b] += w * alpha[e] * ax * Nb
                    Qe[kk, 3 * a + 1, b] += w * alpha[e] * ay * Nb
                    Qe[kk, 3 * a + 2, b] += w * alpha[e] * az * Nb
                    He[kk, a, b] += perm[e] * w * gg
                    Le[kk, a, b] += w * (bx * ax * bx_ + by * ay * by_ + bz * az * bz_)
                    Me[kk, a, b] += storage[e] * w * Na * Nb


@ti.kernel
def centroid_fields(
    x_nodes: F64_1D, y_nodes: F64_1D, z_nodes: F64_1D, active: I32_1D,
    u: F64_2D, p: F64_1D, elem_nodes: I64_2D, out: F64_2D,
):
    """Per element at its centroid: out[e] = (eps_xx, eps_yy, eps_zz, eps_xy, eps_yz,
    eps_xz (tensor shear), p, dp/dx, dp/dy, dp/dz); u (n_nodes, 3), p (n_nodes,) nodal
    values, elem_nodes (ne, 8) in the local numbering; void elements 0."""
    for e in range(out.shape[0]):
        for c in range(10):
            out[e, c] = 0.0
        if active[e] != 0:
            hx, hy, hz = _box(e, x_nodes, y_nodes, z_nodes)
            for a in range(8):
                n = elem_nodes[e, a]
                Na, dx, dy, dz = _shape(a, 0.0, 0.0, 0.0, hx, hy, hz)
                out[e, 0] += dx * u[n, 0]
                out[e, 1] += dy * u[n, 1]
                out[e, 2] += dz * u[n, 2]
                out[e, 3] += 0.5 * (dy * u[n, 0] + dx * u[n, 1])
                out[e, 4] += 0.5 * (dz * u[n, 1] + dy * u[n, 2])
                out[e, 5] += 0.5 * (dz * u[n, 0] + dx * u[n, 2])
                out[e, 6] += Na * p[n]
                out[e, 7] += dx * p[n]
                out[e, 8] += dy * p[n]
                out[e, 9] += dz * p[n]
