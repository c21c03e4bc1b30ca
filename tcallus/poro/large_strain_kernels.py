"""Taichi kernel of the total-Lagrangian axisymmetric Q1-Q1 biphasic element.

Element layout, local node order (0: (i, j), 1: (i+1, j), 2: (i+1, j+1),
3: (i, j+1)), local displacement dof 2a + c (c = 0: u_r, 1: u_z), the 2x2
Gauss rule and the ring weight 2 pi R are those of
:mod:`tcallus.poro.elements`, on the reference configuration (R, Z), so that
at u = 0 the tangent below is entry for entry the small-strain element.

Kinematics at a Gauss point (axisymmetric, torsionless): the deformation
gradient has five non-zero components, numbered g = 0..4 as
(rR, rZ, zR, zZ, tT)::

    F = [[1 + du_r/dR, du_r/dZ, 0], [du_z/dR, 1 + du_z/dZ, 0], [0, 0, 1 + u_r/R]]

and the variation of F by the shape function of node a in direction c is
the row B[g, 2a + c] (c = r: (dN/dR, dN/dZ, 0, 0, N/R), c = z: (0, 0, dN/dR,
dN/dZ, 0)).

Per element e the kernel writes (units mm-N-MPa-s, dV0 = 2 pi R dR dZ; the element
arrays are flat, row-major: fs[e, a] is fs[8 e + a], Qe[e, a, b] is Qe[4 (8 e + a) + b],
so that the gathers read them as they are, on the host or on a device), when
``want_tangent`` is 0::

    fs[e, 8]     int B^T P_s dV0,  P_s = F S(E)                     (N)
    fp[e, 8]     int B^T (-J p F^-T) dV0                            (N)
    mj[e, 4]     int N (J - J_n) dV0                                 (mm^3)
    md[e, 4]     dt int Grad N . K0 Grad p dV0,  K0 = J F^-1 k F^-T  (mm^3)
    jmin[e]      min over the Gauss points of J (> 0 required)

or, when ``want_tangent`` is 1 (a compile-time argument: the residual and the tangent
kernel are compiled separately), jmin and the consistent tangent blocks (fs, fp, mj, md
are left as they are)::

    Ke[e, 36]    int B^T A B dV0,  A = dP/dF (material + geometric + pressure parts),
                 symmetric: its lower triangle, packed (KE_PACKED)
    Qe[e, 8, 4]  int B^T (J F^-T) N dV0     (= d fp / d p = d mj / d u, symmetric coupling)
    He[e, 4, 4]  dt int Grad N . K0 Grad N dV0
    Ge[e, 8, 4]  Ge[e, 2b + c, a] = dt int Grad N_a . (dK0 / du_bc) Grad p dV0
                 (the only non-symmetric part of the tangent: d md / d u)

Solid laws (``law``, compile-time): 0 St Venant-Kirchhoff, S = lam tr(E) I + 2 mu E; 1
compressible neo-Hookean of FEBio, S = mu (I - C^-1) + lam ln(J) C^-1. The
push-forward F F : dS/dE of each is written in closed form (see the kernel).

Runtime loops over the Gauss points and the nodes; the index loops of the
5-component gradient are static (their indices fold to constants, and with them
the structural zeros of F, F^-1, C^-1 and B); the element blocks are summed in
registers and written once; inactive elements are skipped (their blocks are left as they
are: the assembly ignores them). Cold compile on the 2-vCPU machine: ~2.5 s the
residual kernel, ~4 s the tangent kernel (one law each).
"""
import math

import numpy as np
import taichi as ti

from .elements import _sx, _sy  # reference-node coordinates of the Q1 element: one definition

F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
TWO_PI = 2.0 * math.pi

LAW_SVK = 0
LAW_NEO_HOOKEAN = 1


#: the packed lower triangle of the symmetric element stiffness: Ke[e, KE_PACKED[a, b]]
#: is K_e[a, b] (row >= column at a(a+1)/2 + b), 36 of 64 entries
KE_PACKED = np.array([[max(a, b) * (max(a, b) + 1) // 2 + min(a, b) for b in range(8)]
                      for a in range(8)])
KE_PACKED_SIZE = 36

#: compile-time tables of gradient component g (for the static loops): its spatial index
#: i (0 r, 1 z, 2 theta), its material index J (0 R, 1 Z, 2 Theta), and the Kronecker delta
GI = (0, 0, 1, 1, 2)
GJ = (0, 1, 0, 1, 2)
DELTA = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


# The row B[:, 2a + c] of node a is (dN/dR, dN/dZ, 0, 0, N/R) for u_r (c = 0) and
# (0, 0, dN/dR, dN/dZ, 0) for u_z (c = 1); the products with it are written with its
# non-zero entries only (c static), in the order of the full dot products (the zero
# terms add exactly nothing), which keeps the compiler's work small.
@ti.func
def _brow_dot(c: ti.template(), dNR: ti.f64, dNZ: ti.f64, NR: ti.f64, v) -> ti.f64:
    """B[:, 2a + c] . v for a 5-vector v."""
    s = 0.0
    if ti.static(c == 0):
        s = dNR * v[0] + dNZ * v[1] + NR * v[4]
    else:
        s = dNR * v[2] + dNZ * v[3]
    return s


@ti.func
def _a_brow(A, c: ti.template(), dNR: ti.f64, dNZ: ti.f64, NR: ti.f64):
    """A @ B[:, 2a + c] for the 5 x 5 A."""
    v = ti.Vector.zero(ti.f64, 5)
    for g in ti.static(range(5)):
        if ti.static(c == 0):
            v[g] = A[g, 0] * dNR + A[g, 1] * dNZ + A[g, 4] * NR
        else:
            v[g] = A[g, 2] * dNR + A[g, 3] * dNZ
    return v


@ti.func
def _det_minus_one(H) -> ti.f64:
    """det(I + H) - 1 of the axisymmetric gradient H (rz block + hoop), without
    cancellation."""
    a = H[0, 0]
    b = H[0, 1]
    c = H[1, 0]
    d = H[1, 1]
    t = H[2, 2]
    d2 = a + d + a * d - b * c  # det of the rz block - 1
    return d2 + t + d2 * t


@ti.func
def _log1p(x: ti.f64) -> ti.f64:
    v = 0.0
    if ti.abs(x) < 1e-4:
        v = x * (1.0 - x * (0.5 - x * (1.0 / 3.0 - 0.25 * x)))
    else:
        v = ti.log(1.0 + x)
    return v


@ti.kernel
def element_residual_tangent(
    r_nodes: F64_1D, z_nodes: F64_1D, active: I32_1D,
    lam_e: F64_1D, mu_e: F64_1D, perm: F64_1D, law: ti.template(), dt: ti.f64,
    ur: F64_1D, uz: F64_1D, p: F64_1D, ur_n: F64_1D, uz_n: F64_1D,
    want_tangent: ti.template(),
    fs: F64_1D, fp: F64_1D, mj: F64_1D, md: F64_1D, jmin: F64_1D,
    Ke: F64_1D, Qe: F64_1D, He: F64_1D, Ge: F64_1D,
):
    nz = z_nodes.shape[0] - 1
    ne = (r_nodes.shape[0] - 1) * nz
    m = nz + 1
    gq = 1.0 / ti.sqrt(3.0)
    for e in range(ne):
        jlow = 1.0
        if active[e] != 0:
            i = e // nz
            j = e % nz
            r0 = r_nodes[i]
            hr = r_nodes[i + 1] - r0
            z0 = z_nodes[j]
            hz = z_nodes[j + 1] - z0
            # the tangent kernel multiplies by reciprocals (~25 divisions a Gauss point
            # fewer); the residual kernel divides, as the reference (its cancelling
            # element forces of the stiff cortex would carry the difference: 2e-13)
            ihr = 1.0 / hr
            ihz = 1.0 / hz
            lam = lam_e[e]
            mu = mu_e[e]
            k = perm[e]
            # nodal values
            vr = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vz = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vp = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vrn = ti.Vector([0.0, 0.0, 0.0, 0.0])
            vzn = ti.Vector([0.0, 0.0, 0.0, 0.0])
            for sa in ti.static(range(4)):  # static node loops: values in registers
                n = (i + ti.static(1 if sa in (1, 2) else 0)) * m + j + ti.static(sa // 2)
                vr[sa] = ur[n]
                vz[sa] = uz[n]
                vp[sa] = p[n]
                vrn[sa] = ur_n[n]
                vzn[sa] = uz_n[n]
            # the element's blocks, summed over the Gauss points in registers (0 + q0 +
            # q1 + q2 + q3, the order of the reference kernel) and written once
            fsl = ti.Vector.zero(ti.f64, 8)
            fpl = ti.Vector.zero(ti.f64, 8)
            mjl = ti.Vector.zero(ti.f64, 4)
            mdl = ti.Vector.zero(ti.f64, 4)
            Kl = ti.Matrix.zero(ti.f64, 8, 8)
            Ql = ti.Matrix.zero(ti.f64, 8, 4)
            Gl = ti.Matrix.zero(ti.f64, 8, 4)
            Hl = ti.Matrix.zero(ti.f64, 4, 4)
            jlow = 1e300
            for q in range(4):
                xi = _sx(q) * gq
                eta = _sy(q) * gq
                R = r0 + 0.5 * (1.0 + xi) * hr
                w = TWO_PI * R * 0.25 * hr * hz
                iR = 1.0 / R
                Nv = ti.Vector([0.0, 0.0, 0.0, 0.0])
                dR = ti.Vector([0.0, 0.0, 0.0, 0.0])
                dZ = ti.Vector([0.0, 0.0, 0.0, 0.0])
                for sa in ti.static(range(4)):
                    xa = _sx(sa)
                    ya = _sy(sa)
                    Nv[sa] = 0.25 * (1.0 + xa * xi) * (1.0 + ya * eta)
                    dR[sa] = 0.5 * xa * (1.0 + ya * eta) * ihr if ti.static(want_tangent) \
                        else 0.5 * xa * (1.0 + ya * eta) / hr
                    dZ[sa] = 0.5 * ya * (1.0 + xa * xi) * ihz if ti.static(want_tangent) \
                        else 0.5 * ya * (1.0 + xa * xi) / hz
                # displacement gradients H = F - I accumulated as such (forming F
                # first would round H to 1e-16 absolute: 1e-9 N of noise in the
                # 20 GPa cortex, above the small-load limit's residuals)
                Hm = ti.Matrix.zero(ti.f64, 3, 3)
                Hn = ti.Matrix.zero(ti.f64, 3, 3)
                pg = 0.0
                gpR = 0.0
                gpZ = 0.0
                for sa in ti.static(range(4)):
                    Hm[0, 0] += dR[sa] * vr[sa]
                    Hm[0, 1] += dZ[sa] * vr[sa]
                    Hm[1, 0] += dR[sa] * vz[sa]
                    Hm[1, 1] += dZ[sa] * vz[sa]
                    Hm[2, 2] += Nv[sa] * vr[sa] * iR if ti.static(want_tangent) \
                        else Nv[sa] * vr[sa] / R
                    Hn[0, 0] += dR[sa] * vrn[sa]
                    Hn[0, 1] += dZ[sa] * vrn[sa]
                    Hn[1, 0] += dR[sa] * vzn[sa]
                    Hn[1, 1] += dZ[sa] * vzn[sa]
                    Hn[2, 2] += Nv[sa] * vrn[sa] * iR if ti.static(want_tangent) \
                        else Nv[sa] * vrn[sa] / R
                    pg += Nv[sa] * vp[sa]
                    gpR += dR[sa] * vp[sa]
                    gpZ += dZ[sa] * vp[sa]
                F = ti.Matrix.identity(ti.f64, 3) + Hm
                J2 = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
                Jq = J2 * F[2, 2]
                # J - 1 and J - J_n from the displacement gradients (no cancellation
                # at small strain: the small-load limit needs them to round-off)
                jm1 = _det_minus_one(Hm)
                djn = jm1 - _det_minus_one(Hn)
                jlow = ti.min(jlow, Jq)
                # F^-1 (zero where J <= 0 would divide by zero: the caller stops there)
                Fi = ti.Matrix.zero(ti.f64, 3, 3)
                if J2 != 0.0 and F[2, 2] != 0.0:
                    if ti.static(want_tangent):
                        iJ2 = 1.0 / J2
                        Fi[0, 0] = F[1, 1] * iJ2
                        Fi[0, 1] = -F[0, 1] * iJ2
                        Fi[1, 0] = -F[1, 0] * iJ2
                        Fi[1, 1] = F[0, 0] * iJ2
                    else:
                        Fi[0, 0] = F[1, 1] / J2
                        Fi[0, 1] = -F[0, 1] / J2
                        Fi[1, 0] = -F[1, 0] / J2
                        Fi[1, 1] = F[0, 0] / J2
                    Fi[2, 2] = 1.0 / F[2, 2]
                Ci = Fi @ Fi.transpose()
                lnJ = 0.0
                if Jq > 0.0:
                    lnJ = _log1p(jm1)
                Eg = 0.5 * (Hm + Hm.transpose() + Hm.transpose() @ Hm)
                S = ti.Matrix.zero(ti.f64, 3, 3)
                if ti.static(law == LAW_SVK):
                    trE = Eg[0, 0] + Eg[1, 1] + Eg[2, 2]
                    S = lam * trE * ti.Matrix.identity(ti.f64, 3) + 2.0 * mu * Eg
                else:  # I - C^-1 = 2 C^-1 E
                    S = 2.0 * mu * (Ci @ Eg) + lam * lnJ * Ci
                Ps = F @ S
                # J F^-T and the gradient components of P_s, as 5-vectors
                jv = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                ps = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                for g in ti.static(range(5)):
                    jv[g] = Jq * Fi[GJ[g], GI[g]]
                    ps[g] = Ps[GI[g], GJ[g]]
                # pulled-back permeability K0 = J k F^-1 F^-T (R, Z block)
                K0 = ti.Matrix([[Jq * k * Ci[0, 0], Jq * k * Ci[0, 1]],
                                [Jq * k * Ci[1, 0], Jq * k * Ci[1, 1]]])
                qR = K0[0, 0] * gpR + K0[0, 1] * gpZ
                qZ = K0[1, 0] * gpR + K0[1, 1] * gpZ
                if ti.static(want_tangent == 0):  # the tangent kernel leaves them
                    for sa in ti.static(range(4)):
                        Br = ti.Vector([dR[sa], dZ[sa], 0.0, 0.0, Nv[sa] / R])
                        Bz = ti.Vector([0.0, 0.0, dR[sa], dZ[sa], 0.0])
                        fsl[2 * sa] += w * Br.dot(ps)
                        fsl[2 * sa + 1] += w * Bz.dot(ps)
                        fpl[2 * sa] -= w * pg * Br.dot(jv)
                        fpl[2 * sa + 1] -= w * pg * Bz.dot(jv)
                        mjl[sa] += w * Nv[sa] * djn
                        mdl[sa] += dt * w * (dR[sa] * qR + dZ[sa] * qZ)
                if ti.static(want_tangent != 0):
                    # A[g, h] = dP_g / dF_h: geometric part + sum_IK F_iI F_kK dS_IJ/dE_KL
                    # in closed form: SVK lam F_iJ F_kL + mu (b_ik d_JL + F_iL F_kJ),
                    # b = F F^T; neo-Hookean (F C^-1 = F^-T, F C^-1 F^T = I)
                    # lam Fi_Ji Fi_Lk + (mu - lam ln J)(d_ik Ci_JL + Fi_Li Fi_Jk); minus
                    # the pressure part p J (Fi_Lk Fi_Ji - Fi_Jk Fi_Li). The indices are
                    # compile-time constants (static loops): the structural zeros of F,
                    # F^-1 and C^-1 fold away
                    A = ti.Matrix.zero(ti.f64, 5, 5)
                    bm = F @ F.transpose()
                    if ti.static(law == LAW_SVK):
                        for g, h in ti.static(ti.ndrange(5, 5)):
                            ii, JJ, kk, LL = ti.static(GI[g], GJ[g], GI[h], GJ[h])
                            v = DELTA[ii][kk] * S[JJ, LL]
                            v += lam * F[ii, JJ] * F[kk, LL] + mu * (
                                bm[ii, kk] * DELTA[JJ][LL] + F[ii, LL] * F[kk, JJ])
                            v -= pg * Jq * (Fi[LL, kk] * Fi[JJ, ii] - Fi[JJ, kk] * Fi[LL, ii])
                            A[g, h] = v
                    else:
                        for g, h in ti.static(ti.ndrange(5, 5)):
                            ii, JJ, kk, LL = ti.static(GI[g], GJ[g], GI[h], GJ[h])
                            v = DELTA[ii][kk] * S[JJ, LL]
                            v += lam * Fi[JJ, ii] * Fi[LL, kk] + (mu - lam * lnJ) * (
                                DELTA[ii][kk] * Ci[JJ, LL] + Fi[LL, ii] * Fi[JJ, kk])
                            v -= pg * Jq * (Fi[LL, kk] * Fi[JJ, ii] - Fi[JJ, kk] * Fi[LL, ii])
                            A[g, h] = v
                    # dK0_IJ / dF_h (I, J in R, Z), then contracted:
                    # dKg[a, h] = Grad N_a . dK0/dF_h . Grad p
                    dk = ti.Matrix.zero(ti.f64, 5, 4)  # dk[h, 2 I + J]
                    for h, I, J in ti.static(ti.ndrange(5, 2, 2)):
                        kk, LL = ti.static(GI[h], GJ[h])
                        cLJ = Ci[LL, J] if ti.static(LL < 2) else 0.0
                        cIL = Ci[I, LL] if ti.static(LL < 2) else 0.0
                        dk[h, 2 * I + J] = Jq * k * (Fi[LL, kk] * Ci[I, J] - Fi[I, kk] * cLJ
                                                     - cIL * Fi[J, kk])
                    dKg = ti.Matrix.zero(ti.f64, 4, 5)
                    for a in range(4):
                        for h in ti.static(range(5)):
                            s = 0.0
                            for I, J in ti.static(ti.ndrange(2, 2)):
                                ga = dR[a] if ti.static(I == 0) else dZ[a]
                                gpJ = gpR if ti.static(J == 0) else gpZ
                                s += ga * dk[h, 2 * I + J] * gpJ
                            dKg[a, h] = s
                    for a in range(4):
                        NRa = Nv[a] * iR
                        for c in ti.static(range(2)):
                            ABa = _a_brow(A, c, dR[a], dZ[a], NRa)  # A[g, :] . B[:, ac]
                            # the lower triangle (row >= column) of the symmetric
                            # K_T = B^T A B (A = dP/dF has the major symmetry of a
                            # hyperelastic law and of d(J F^-T)/dF); mirrored on writing
                            for b in range(a, 4):
                                for d in ti.static(range(2)):
                                    if ti.static(d >= c) or b > a:
                                        Kl[2 * b + d, 2 * a + c] += w * _brow_dot(
                                            d, dR[b], dZ[b], Nv[b] * iR, ABa)
                            bj = _brow_dot(c, dR[a], dZ[a], NRa, jv)
                            for b in range(4):
                                Ql[2 * a + c, b] += w * bj * Nv[b]
                                s = 0.0
                                if ti.static(c == 0):
                                    s = dKg[b, 0] * dR[a] + dKg[b, 1] * dZ[a] + dKg[b, 4] * NRa
                                else:
                                    s = dKg[b, 2] * dR[a] + dKg[b, 3] * dZ[a]
                                Gl[2 * a + c, b] += dt * w * s
                    for a in range(4):
                        for b in range(4):
                            Hl[a, b] += dt * w * (
                                dR[a] * (K0[0, 0] * dR[b] + K0[0, 1] * dZ[b])
                                + dZ[a] * (K0[1, 0] * dR[b] + K0[1, 1] * dZ[b]))
            if ti.static(want_tangent == 0):
                for a in range(8):
                    fs[e * 8 + a] = fsl[a]
                    fp[e * 8 + a] = fpl[a]
                for a in range(4):
                    mj[e * 4 + a] = mjl[a]
                    md[e * 4 + a] = mdl[a]
            else:
                for a in range(8):
                    for b in range(a + 1):
                        Ke[e * KE_PACKED_SIZE + a * (a + 1) // 2 + b] = Kl[a, b]
                    for b in range(4):
                        Qe[(e * 8 + a) * 4 + b] = Ql[a, b]
                        Ge[(e * 8 + a) * 4 + b] = Gl[a, b]
                for a in range(4):
                    for b in range(4):
                        He[(e * 4 + a) * 4 + b] = Hl[a, b]
        jmin[e] = jlow
