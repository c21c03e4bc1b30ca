"""Taichi kernels for axisymmetric Q1-Q1 poroelastic element matrices.

Lean scalar form (no ti.Matrix algebra, runtime Gauss loops) to keep compile
time well under a second. All kernels take ndarrays, so they compile once for
every grid shape.

Element (i, j) spans [r_i, r_{i+1}] x [z_j, z_{j+1}]; local nodes 0..3 are
(i, j), (i+1, j), (i+1, j+1), (i, j+1). Local displacement dof 2a + c
(c = 0: u_r, 1: u_z). 2x2 Gauss quadrature with ring weight 2 pi r.
Inputs per element: the Lame constants lam_e, mu_e (MPa; from E and nu by
:func:`tcallus.poro.elasticity.lame`, the one conversion), permeability perm
(mm^4/(N s)), Biot alpha, storage 1/M (1/MPa).

Outputs per element e (flat e = i * nz + j):
    Ke[e, 8, 8]  solid stiffness  int B^T D B dV                  (N/mm)
    Qe[e, 8, 4]  coupling         int alpha div(N_u) N_p dV       (mm^2)
    He[e, 4, 4]  Darcy            int k grad N_p . grad N_p dV    (mm^5/N/s)
    Le[e, 4, 4]  stabilisation    int beta_r dN/dr dN/dr + beta_z dN/dz dN/dz dV (mm^5/N)
    Me[e, 4, 4]  storage          int (1/M) N_p N_p dV            (mm^5/N)
"""

import math

import taichi as ti

from .kernel_funcs import zero_poro_element

F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
F64_3D = ti.types.ndarray(dtype=ti.f64, ndim=3)
TWO_PI = 2.0 * math.pi


@ti.func
def _sx(a: ti.i32) -> ti.f64:
    """Reference-node coordinate xi_a (-1 or +1) of local node a."""
    return ti.select((a == 1) | (a == 2), 1.0, -1.0)


@ti.func
def _sy(a: ti.i32) -> ti.f64:
    return ti.select(a >= 2, 1.0, -1.0)


@ti.kernel
def element_matrices(
    r_nodes: F64_1D, z_nodes: F64_1D, active: I32_1D,
    lam_e: F64_1D, mu_e: F64_1D, perm: F64_1D, alpha: F64_1D, storage: F64_1D,
    stab_factor: ti.f64,
    Ke: F64_3D, Qe: F64_3D, He: F64_3D, Le: F64_3D, Me: F64_3D,
):
    nz = z_nodes.shape[0] - 1
    ne = (r_nodes.shape[0] - 1) * nz
    g = 1.0 / ti.sqrt(3.0)
    for e in range(ne):
        zero_poro_element(e, Ke, Qe, He, Le, Me)
        if active[e] != 0:
            i = e // nz
            j = e % nz
            r0 = r_nodes[i]
            hr = r_nodes[i + 1] - r0
            z0 = z_nodes[j]
            hz = z_nodes[j + 1] - z0
            lam = lam_e[e]
            mu = mu_e[e]
            Ha = lam + 2.0 * mu
            # anisotropic Aguilar et al. (2008) term: beta_r = f hr^2 / H_A on
            # d/dr, beta_z = f hz^2 / H_A on d/dz
            beta_r = stab_factor * hr * hr / Ha
            beta_z = stab_factor * hz * hz / Ha
            for q in range(4):
                xi = _sx(q) * g
                eta = _sy(q) * g
                r = r0 + 0.5 * (1.0 + xi) * hr
                w = TWO_PI * r * 0.25 * hr * hz
                for a in range(4):
                    xa = _sx(a)
                    ya = _sy(a)
                    Na = 0.25 * (1.0 + xa * xi) * (1.0 + ya * eta)
                    dra = 0.5 * xa * (1.0 + ya * eta) / hr
                    dza = 0.5 * ya * (1.0 + xa * xi) / hz
                    Nra = Na / r
                    for b in range(4):
                        xb = _sx(b)
                        yb = _sy(b)
                        Nb = 0.25 * (1.0 + xb * xi) * (1.0 + yb * eta)
                        drb = 0.5 * xb * (1.0 + yb * eta) / hr
                        dzb = 0.5 * yb * (1.0 + xb * xi) / hz
                        Nrb = Nb / r
                        Ke[e, 2 * a, 2 * b] += w * (
                            dra * (Ha * drb + lam * Nrb) + Nra * (lam * drb + Ha * Nrb) + mu * dza * dzb)
                        Ke[e, 2 * a, 2 * b + 1] += w * (lam * (dra + Nra) * dzb + mu * dza * drb)
                        Ke[e, 2 * a + 1, 2 * b] += w * (lam * dza * (drb + Nrb) + mu * dra * dzb)
                        Ke[e, 2 * a + 1, 2 * b + 1] += w * (Ha * dza * dzb + mu * dra * drb)
                        Qe[e, 2 * a, b] += w * alpha[e] * (dra + Nra) * Nb
                        Qe[e, 2 * a + 1, b] += w * alpha[e] * dza * Nb
                        gg = w * (dra * drb + dza * dzb)
                        He[e, a, b] += perm[e] * gg
                        Le[e, a, b] += w * (beta_r * dra * drb + beta_z * dza * dzb)
                        Me[e, a, b] += storage[e] * w * Na * Nb


@ti.kernel
def element_centroid_fields(
    r_nodes: F64_1D, z_nodes: F64_1D, active: I32_1D,
    ur: F64_1D, uz: F64_1D, p: F64_1D, out: ti.types.ndarray(dtype=ti.f64, ndim=2),
):
    """Centroid strains and pressure gradient of every element.

    ``ur, uz, p`` are nodal (flat node index n = i * (nz+1) + j). Writes
    out[e, :] = (eps_rr, eps_zz, eps_tt, eps_rz (tensor), p, dp/dr, dp/dz).
    Void elements get zeros.
    """
    nz = z_nodes.shape[0] - 1
    ne = (r_nodes.shape[0] - 1) * nz
    for e in range(ne):
        for c in range(7):
            out[e, c] = 0.0
        if active[e] != 0:
            i = e // nz
            j = e % nz
            hr = r_nodes[i + 1] - r_nodes[i]
            hz = z_nodes[j + 1] - z_nodes[j]
            r = r_nodes[i] + 0.5 * hr
            m = nz + 1
            err = 0.0
            ezz = 0.0
            ett = 0.0
            gam = 0.0
            pc = 0.0
            dpr = 0.0
            dpz = 0.0
            for a in range(4):
                xa = _sx(a)
                ya = _sy(a)
                ia = i + ti.select((a == 1) | (a == 2), 1, 0)
                ja = j + ti.select(a >= 2, 1, 0)
                n = ia * m + ja
                Na = 0.25
                dra = 0.5 * xa / hr
                dza = 0.5 * ya / hz
                err += dra * ur[n]
                ezz += dza * uz[n]
                ett += Na * ur[n] / r
                gam += dza * ur[n] + dra * uz[n]
                pc += Na * p[n]
                dpr += dra * p[n]
                dpz += dza * p[n]
            out[e, 0] = err
            out[e, 1] = ezz
            out[e, 2] = ett
            out[e, 3] = 0.5 * gam
            out[e, 4] = pc
            out[e, 5] = dpr
            out[e, 6] = dpz
