"""The large-strain oracle of the tests: an independent element kernel and its assembly.

The element kernel of the large-strain formulation as it was before the assembly
speed-up (Gauss-point sums straight into the element arrays, every element's blocks
zeroed), with its own shape functions, gradient-component tables, J - 1 and
ln(1 + x) (nothing from :mod:`tcallus.poro.large_strain_kernels` or
:mod:`tcallus.poro.elements`), its own Lame parameters from E and nu, and its own
assembly (``np.bincount`` for the vectors, scipy COO -> CSR for the matrices, over
its own element-to-node map). :func:`reference_step` gives the residual and the
exact tangent blocks of :class:`tcallus.poro.large_strain.LargeStrain` for a state,
to round-off: ``tests/test_large_strain_assembly.py`` checks the production kernel and
gather against it, ``bench/large_strain_assembly.py`` times it as the path of before
(it imports this module via ``sys.path`` from ``tests/oracles``). Inputs taken from
the production objects: the grid's node coordinates and active mask, the dof map, the
materials' E, nu and permeability, and the stabilisation matrix L of the small-strain
model.
"""
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import taichi as ti

F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
F64_2D = ti.types.ndarray(dtype=ti.f64, ndim=2)
F64_3D = ti.types.ndarray(dtype=ti.f64, ndim=3)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
SVK = 0
LAWS = {"svk": 0, "neo-hookean": 1}


@ti.func
def _xi(a: ti.i32) -> ti.f64:
    """xi of local node a (0: (-1, -1), 1: (1, -1), 2: (1, 1), 3: (-1, 1))."""
    return -1.0 + 2.0 * ti.cast((a == 1) | (a == 2), ti.f64)


@ti.func
def _eta(a: ti.i32) -> ti.f64:
    return -1.0 + 2.0 * ti.cast(a > 1, ti.f64)


@ti.func
def _spatial(g: ti.i32) -> ti.i32:
    """Row i of gradient component g in (rR, rZ, zR, zZ, tT)."""
    return ti.min(g // 2, 2)


@ti.func
def _material(g: ti.i32) -> ti.i32:
    """Column J of gradient component g in (rR, rZ, zR, zZ, tT)."""
    return ti.select(g == 4, 2, g & 1)


@ti.func
def _kron(a: ti.i32, b: ti.i32) -> ti.f64:
    return ti.cast(a == b, ti.f64)


@ti.func
def _jacobian_minus_one(H) -> ti.f64:
    """det(I + H) - 1 = (1 + t) det2 - 1 for the axisymmetric H, det2 - 1 of the rz
    block expanded (no cancellation at small strain)."""
    d2m1 = H[0, 0] * (1.0 + H[1, 1]) + H[1, 1] - H[0, 1] * H[1, 0]
    return H[2, 2] + d2m1 * (1.0 + H[2, 2])


@ti.func
def _ln1p(x: ti.f64) -> ti.f64:
    """ln(1 + x) accurate near 0 (Goldberg's correction of ln(u), u = 1 + x)."""
    u = 1.0 + x
    v = x
    if u != 1.0:
        v = ti.log(u) * x / (u - 1.0)
    return v


@ti.func
def _b_column(dR, dZ, Nv, R: ti.f64, a: ti.i32, c: ti.i32):
    """Column (node a, component c) of the displacement-gradient operator: the entries
    (H_rr, H_rz, H_zr, H_zz, u_r/R) that u_c = N_a gives."""
    col = ti.Vector([0.0, 0.0, dR[a], dZ[a], 0.0])
    if c == 0:
        col = ti.Vector([dR[a], dZ[a], 0.0, 0.0, Nv[a] / R])
    return col


@ti.kernel
def element_residual_tangent_reference(
    r_nodes: F64_1D, z_nodes: F64_1D, active: I32_1D,
    lam_e: F64_1D, mu_e: F64_1D, perm: F64_1D, law: ti.i32, dt: ti.f64,
    ur: F64_1D, uz: F64_1D, p: F64_1D, ur_n: F64_1D, uz_n: F64_1D,
    want_tangent: ti.i32,
    fs: F64_2D, fp: F64_2D, mj: F64_2D, md: F64_2D, jmin: F64_1D,
    Ke: F64_3D, Qe: F64_3D, He: F64_3D, Ge: F64_3D,
):
    nz = z_nodes.shape[0] - 1
    ne = (r_nodes.shape[0] - 1) * nz
    m = nz + 1
    gq = 1.0 / ti.sqrt(3.0)
    for e in range(ne):
        for a in range(8):
            fs[e, a] = 0.0
            fp[e, a] = 0.0
        for a in range(4):
            mj[e, a] = 0.0
            md[e, a] = 0.0
        jmin[e] = 1.0
        if want_tangent != 0:
            for a in range(8):
                for b in range(8):
                    Ke[e, a, b] = 0.0
                for b in range(4):
                    Qe[e, a, b] = 0.0
                    Ge[e, a, b] = 0.0
            for a in range(4):
                for b in range(4):
                    He[e, a, b] = 0.0
        if active[e] != 0:
            i = e // nz
            j = e % nz
            r0 = r_nodes[i]
            hr = r_nodes[i + 1] - r0
            z0 = z_nodes[j]
            hz = z_nodes[j + 1] - z0
            lam = lam_e[e]
            mu = mu_e[e]
            k = perm[e]
            # nodal values
            vr = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vz = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vp = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vrn = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vzn = ti.Vector([0.0, 0.0, 0.0, 0.0])
            for a in range(4):
                ia = i + ti.select((a == 1) | (a == 2), 1, 0)
                ja = j + ti.select(a >= 2, 1, 0)
                n = ia * m + ja
                vr[a] = ur[n]
                vz[a] = uz[n]
                vp[a] = p[n]
                vrn[a] = ur_n[n]
                vzn[a] = uz_n[n]
            jlow = 1e300
            for q in range(4):
                xi = _xi(q) * gq
                eta = _eta(q) * gq
                R = r0 + 0.5 * (1.0 + xi) * hr
                w = (2.0 * math.pi) * R * 0.25 * hr * hz
                Nv = ti.Vector([0.0, 0.0, 0.0, 0.0])
                dR = ti.Vector([0.0, 0.0, 0.0, 0.0])
                dZ = ti.Vector([0.0, 0.0, 0.0, 0.0])
                for a in range(4):
                    xa = _xi(a)
                    ya = _eta(a)
                    Nv[a] = 0.25 * (1.0 + xa * xi) * (1.0 + ya * eta)
                    dR[a] = 0.5 * xa * (1.0 + ya * eta) / hr
                    dZ[a] = 0.5 * ya * (1.0 + xa * xi) / hz
                # displacement gradients H = F - I accumulated as such (forming F
                # first would round H to 1e-16 absolute: 1e-9 N of noise in the
                # 20 GPa cortex, above the small-load limit's residuals)
                Hm = ti.Matrix.zero(ti.f64, 3, 3)
                Hn = ti.Matrix.zero(ti.f64, 3, 3)
                pg = 0.0
                gpR = 0.0
                gpZ = 0.0
                for a in range(4):
                    Hm[0, 0] += dR[a] * vr[a]
                    Hm[0, 1] += dZ[a] * vr[a]
                    Hm[1, 0] += dR[a] * vz[a]
                    Hm[1, 1] += dZ[a] * vz[a]
                    Hm[2, 2] += Nv[a] * vr[a] / R
                    Hn[0, 0] += dR[a] * vrn[a]
                    Hn[0, 1] += dZ[a] * vrn[a]
                    Hn[1, 0] += dR[a] * vzn[a]
                    Hn[1, 1] += dZ[a] * vzn[a]
                    Hn[2, 2] += Nv[a] * vrn[a] / R
                    pg += Nv[a] * vp[a]
                    gpR += dR[a] * vp[a]
                    gpZ += dZ[a] * vp[a]
                F = ti.Matrix.identity(ti.f64, 3) + Hm
                J2 = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
                Jq = J2 * F[2, 2]
                # J - 1 and J - J_n from the displacement gradients (no cancellation
                # at small strain: the small-load limit needs them to round-off)
                jm1 = _jacobian_minus_one(Hm)
                djn = jm1 - _jacobian_minus_one(Hn)
                jlow = ti.min(jlow, Jq)
                # F^-1 (zero where J <= 0 would divide by zero: the caller stops there)
                Fi = ti.Matrix.zero(ti.f64, 3, 3)
                if J2 != 0.0 and F[2, 2] != 0.0:
                    Fi[0, 0] = F[1, 1] / J2
                    Fi[0, 1] = -F[0, 1] / J2
                    Fi[1, 0] = -F[1, 0] / J2
                    Fi[1, 1] = F[0, 0] / J2
                    Fi[2, 2] = 1.0 / F[2, 2]
                Ci = Fi @ Fi.transpose()
                lnJ = 0.0
                if Jq > 0.0:
                    lnJ = _ln1p(jm1)
                Eg = 0.5 * (Hm + Hm.transpose() + Hm.transpose() @ Hm)
                S = ti.Matrix.zero(ti.f64, 3, 3)
                if law == SVK:
                    trE = Eg[0, 0] + Eg[1, 1] + Eg[2, 2]
                    S = lam * trE * ti.Matrix.identity(ti.f64, 3) + 2.0 * mu * Eg
                else:  # I - C^-1 = 2 C^-1 E
                    S = 2.0 * mu * (Ci @ Eg) + lam * lnJ * Ci
                Ps = F @ S
                # J F^-T and the gradient components of P_s, as 5-vectors
                jv = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                ps = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                for g in range(5):
                    ii = _spatial(g)
                    JJ = _material(g)
                    jv[g] = Jq * Fi[JJ, ii]
                    ps[g] = Ps[ii, JJ]
                # pulled-back permeability K0 = J k F^-1 F^-T (R, Z block)
                K0 = ti.Matrix([[Jq * k * Ci[0, 0], Jq * k * Ci[0, 1]],
                                [Jq * k * Ci[1, 0], Jq * k * Ci[1, 1]]])
                qR = K0[0, 0] * gpR + K0[0, 1] * gpZ
                qZ = K0[1, 0] * gpR + K0[1, 1] * gpZ
                for a in range(4):
                    Br = ti.Vector([dR[a], dZ[a], 0.0, 0.0, Nv[a] / R])
                    Bz = ti.Vector([0.0, 0.0, dR[a], dZ[a], 0.0])
                    fs[e, 2 * a] += w * Br.dot(ps)
                    fs[e, 2 * a + 1] += w * Bz.dot(ps)
                    fp[e, 2 * a] -= w * pg * Br.dot(jv)
                    fp[e, 2 * a + 1] -= w * pg * Bz.dot(jv)
                    mj[e, a] += w * Nv[a] * djn
                    md[e, a] += dt * w * (dR[a] * qR + dZ[a] * qZ)
                if want_tangent != 0:
                    # A[g, h] = dP_g / dF_h
                    A = ti.Matrix.zero(ti.f64, 5, 5)
                    bm = F @ F.transpose()
                    for g in range(5):
                        ii = _spatial(g)
                        JJ = _material(g)
                        for h in range(5):
                            kk = _spatial(h)
                            LL = _material(h)
                            # geometric part + sum_IK F_iI F_kK dS_IJ/dE_KL in closed form:
                            # SVK lam F_iJ F_kL + mu (b_ik d_JL + F_iL F_kJ), b = F F^T;
                            # neo-Hookean (F C^-1 = F^-T, F C^-1 F^T = I)
                            # lam Fi_Ji Fi_Lk + (mu - lam ln J)(d_ik Ci_JL + Fi_Li Fi_Jk)
                            v = _kron(ii, kk) * S[JJ, LL]
                            if law == SVK:
                                v += lam * F[ii, JJ] * F[kk, LL] + mu * (
                                    bm[ii, kk] * _kron(JJ, LL) + F[ii, LL] * F[kk, JJ])
                            else:
                                v += lam * Fi[JJ, ii] * Fi[LL, kk] + (mu - lam * lnJ) * (
                                    _kron(ii, kk) * Ci[JJ, LL] + Fi[LL, ii] * Fi[JJ, kk])
                            v -= pg * Jq * (Fi[LL, kk] * Fi[JJ, ii] - Fi[JJ, kk] * Fi[LL, ii])
                            A[g, h] = v
                    # dK0_IJ / dF_h (I, J in R, Z) contracted: Grad N_a . dK0/dF_h . Grad p
                    dKg = ti.Matrix.zero(ti.f64, 4, 5)
                    for h in range(5):
                        kk = _spatial(h)
                        LL = _material(h)
                        for a in range(4):
                            s = 0.0
                            for I in range(2):
                                ga = ti.select(I == 0, dR[a], dZ[a])
                                for J in range(2):
                                    gpJ = ti.select(J == 0, gpR, gpZ)
                                    cLJ = 0.0
                                    cIL = 0.0
                                    if LL < 2:
                                        cLJ = Ci[LL, J]
                                        cIL = Ci[I, LL]
                                    dk = Jq * k * (Fi[LL, kk] * Ci[I, J] - Fi[I, kk] * cLJ
                                                   - cIL * Fi[J, kk])
                                    s += ga * dk * gpJ
                            dKg[a, h] = s
                    for a in range(4):
                        for c in range(2):
                            Ba = _b_column(dR, dZ, Nv, R, a, c)
                            ABa = A @ Ba  # A[g, :] . B[:, ac]
                            for b in range(4):
                                for d in range(2):
                                    Bb = _b_column(dR, dZ, Nv, R, b, d)
                                    Ke[e, 2 * b + d, 2 * a + c] += w * Bb.dot(ABa)
                            bj = Ba.dot(jv)
                            for b in range(4):
                                Qe[e, 2 * a + c, b] += w * bj * Nv[b]
                                s = 0.0
                                for h in range(5):
                                    s += dKg[b, h] * Ba[h]
                                Ge[e, 2 * a + c, b] += dt * w * s
                    for a in range(4):
                        for b in range(4):
                            He[e, a, b] += dt * w * (
                                dR[a] * (K0[0, 0] * dR[b] + K0[0, 1] * dZ[b])
                                + dZ[a] * (K0[1, 0] * dR[b] + K0[1, 1] * dZ[b]))
            jmin[e] = jlow


@dataclass
class ReferenceStep:
    """The residual R = [F f_1 - fs - fp, mj + md + L (p - p_n)] with its block scales
    (as :class:`tcallus.poro.formulation.Residual`) and the tangent blocks K, Q,
    C = H + L, G; the element arrays (``element``) by name."""

    r: np.ndarray
    scale_u: float
    scale_p: float
    K: sp.csr_matrix
    Q: sp.csr_matrix
    C: sp.csr_matrix
    G: sp.csr_matrix
    element: dict


def _element_nodes(nr: int, nz: int) -> np.ndarray:
    i, j = np.divmod(np.arange(nr * nz), nz)
    m = nz + 1
    return np.stack([i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1], axis=1)


def element_dofs(system) -> tuple[np.ndarray, np.ndarray]:
    """(ne, 8) u dofs (2a + c) and (ne, 4) p dofs (from 0), -1 prescribed or void."""
    g, d = system.grid, system.dofs
    en = _element_nodes(g.r_nodes.size - 1, g.z_nodes.size - 1)
    act = g.active.ravel()[:, None]
    gu = np.empty((en.shape[0], 8), dtype=np.int64)
    gu[:, 0::2], gu[:, 1::2] = d.ur[en], d.uz[en]
    gp = np.where(d.p[en] >= 0, d.p[en] - d.n_u, -1)
    return np.where(act, gu, -1), np.where(act, gp, -1)


def assemble_vector(dofs: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """sum of the element ``values`` onto the ``dofs`` (np.bincount; -1 dropped)."""
    d = dofs.ravel()
    ok = d >= 0
    return np.bincount(d[ok], weights=values.ravel()[ok], minlength=n)


def assemble_matrix(rows: np.ndarray, cols: np.ndarray, values: np.ndarray,
                    shape: tuple[int, int]) -> sp.csr_matrix:
    """The element blocks ``values`` (ne, a, b) on rows[e, a], cols[e, b] (COO -> CSR)."""
    R = np.broadcast_to(rows[:, :, None], values.shape).ravel()
    C = np.broadcast_to(cols[:, None, :], values.shape).ravel()
    ok = (R >= 0) & (C >= 0)
    A = sp.coo_matrix((values.ravel()[ok], (R[ok], C[ok])), shape=shape).tocsr()
    A.sum_duplicates()
    return A


def reference_step(system, unit_load: np.ndarray, x: np.ndarray, x_n: np.ndarray,
                   dt: float, force: float, solid: str = "svk",
                   want_tangent: bool = True) -> ReferenceStep:
    """The large-strain residual and tangent of the step from ``x_n`` over ``dt`` to
    ``force`` (N) at ``x`` on the :class:`~tcallus.poro.assembly.PoroSystem` ``system``
    (incompressible constituents), by the oracle's kernel and assembly."""
    g, d, m = system.grid, system.dofs, system.materials
    ne, nn = g.n_elements, g.r_nodes.size * g.z_nodes.size
    act = g.active.ravel()
    lam = np.where(act, m.E * m.nu / ((1.0 + m.nu) * (1.0 - 2.0 * m.nu)), 0.0)
    mu = np.where(act, 0.5 * m.E / (1.0 + m.nu), 0.0)
    perm = np.where(act, m.perm, 0.0)

    def nodal(v):
        ve = np.append(v, 0.0)  # prescribed: index -1 -> 0
        return [np.ascontiguousarray(ve[idx]) for idx in (d.ur, d.uz, d.p)]

    ur, uz, p = nodal(x)
    urn, uzn, _ = nodal(x_n)
    e = {"fs": np.zeros((ne, 8)), "fp": np.zeros((ne, 8)), "mj": np.zeros((ne, 4)),
         "md": np.zeros((ne, 4)), "jmin": np.zeros(ne), "Ke": np.zeros((ne, 8, 8)),
         "Qe": np.zeros((ne, 8, 4)), "He": np.zeros((ne, 4, 4)), "Ge": np.zeros((ne, 8, 4))}
    element_residual_tangent_reference(
        np.ascontiguousarray(g.r_nodes, dtype=float), np.ascontiguousarray(g.z_nodes, dtype=float),
        act.astype(np.int32), lam, mu, perm, LAWS[solid], float(dt), ur, uz, p, urn, uzn,
        int(want_tangent), e["fs"], e["fp"], e["mj"], e["md"], e["jmin"], e["Ke"], e["Qe"],
        e["He"], e["Ge"])
    assert nn == ur.size
    gu, gp = element_dofs(system)
    n_u, n_p = d.n_u, system.n - d.n_u
    fs, fp = assemble_vector(gu, e["fs"], n_u), assemble_vector(gu, e["fp"], n_u)
    mj, md = assemble_vector(gp, e["mj"], n_p), assemble_vector(gp, e["md"], n_p)
    L = system.L
    Lp, Lpn = L @ x[n_u:], L @ x_n[n_u:]
    fext = force * unit_load
    r = np.concatenate([fext - fs - fp, mj + md + Lp - Lpn])
    nrm = np.linalg.norm
    blocks = {}
    if want_tangent:
        blocks = {"K": assemble_matrix(gu, gu, e["Ke"], (n_u, n_u)),
                  "Q": assemble_matrix(gu, gp, e["Qe"], (n_u, n_p)),
                  "C": (assemble_matrix(gp, gp, e["He"], (n_p, n_p)) + L).tocsr(),
                  "G": assemble_matrix(gu, gp, e["Ge"], (n_u, n_p))}
    return ReferenceStep(r, float(nrm(fs) + nrm(fp) + nrm(fext)),
                         float(nrm(mj) + nrm(md) + nrm(Lp) + nrm(Lpn)),
                         blocks.get("K"), blocks.get("Q"), blocks.get("C"), blocks.get("G"), e)
