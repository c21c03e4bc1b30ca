"""The large-strain element kernel as it was before the assembly speed-up: the
reference of :func:`tcallus.poro.large_strain_kernels.element_residual_tangent`.

It accumulates each Gauss point's contribution straight into the global element
arrays (``Ke[e, a, b] +=``) and zeroes every element's blocks, inactive ones
included; the kernel of :mod:`~tcallus.poro.large_strain_kernels` sums the same
terms in the same order in local registers and writes each block once. Kept (with
the bincount scatter of :class:`~tcallus.poro.assembly._Scatter`) as the oracle of
the tests and the baseline of ``bench/large_strain_assembly.py``
(``LargeStrain(..., assembly="reference")``). Same arguments, same outputs.
"""
import taichi as ti

from .large_strain_kernels import (F64_1D, F64_2D, F64_3D, I32_1D, LAW_SVK, TWO_PI, _delta,
                                   _det_minus_one, _gi, _gJ, _log1p, _sx, _sy)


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
                xi = _sx(q) * gq
                eta = _sy(q) * gq
                R = r0 + 0.5 * (1.0 + xi) * hr
                w = TWO_PI * R * 0.25 * hr * hz
                Nv = ti.Vector([0.0, 0.0, 0.0, 0.0])
                dR = ti.Vector([0.0, 0.0, 0.0, 0.0])
                dZ = ti.Vector([0.0, 0.0, 0.0, 0.0])
                for a in range(4):
                    xa = _sx(a)
                    ya = _sy(a)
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
                jm1 = _det_minus_one(Hm)
                djn = jm1 - _det_minus_one(Hn)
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
                    lnJ = _log1p(jm1)
                Eg = 0.5 * (Hm + Hm.transpose() + Hm.transpose() @ Hm)
                S = ti.Matrix.zero(ti.f64, 3, 3)
                if law == LAW_SVK:
                    trE = Eg[0, 0] + Eg[1, 1] + Eg[2, 2]
                    S = lam * trE * ti.Matrix.identity(ti.f64, 3) + 2.0 * mu * Eg
                else:  # I - C^-1 = 2 C^-1 E
                    S = 2.0 * mu * (Ci @ Eg) + lam * lnJ * Ci
                Ps = F @ S
                # J F^-T and the gradient components of P_s, as 5-vectors
                jv = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                ps = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                for g in range(5):
                    ii = _gi(g)
                    JJ = _gJ(g)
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
                        ii = _gi(g)
                        JJ = _gJ(g)
                        for h in range(5):
                            kk = _gi(h)
                            LL = _gJ(h)
                            # geometric part + sum_IK F_iI F_kK dS_IJ/dE_KL in closed form:
                            # SVK lam F_iJ F_kL + mu (b_ik d_JL + F_iL F_kJ), b = F F^T;
                            # neo-Hookean (F C^-1 = F^-T, F C^-1 F^T = I)
                            # lam Fi_Ji Fi_Lk + (mu - lam ln J)(d_ik Ci_JL + Fi_Li Fi_Jk)
                            v = _delta(ii, kk) * S[JJ, LL]
                            if law == LAW_SVK:
                                v += lam * F[ii, JJ] * F[kk, LL] + mu * (
                                    bm[ii, kk] * _delta(JJ, LL) + F[ii, LL] * F[kk, JJ])
                            else:
                                v += lam * Fi[JJ, ii] * Fi[LL, kk] + (mu - lam * lnJ) * (
                                    _delta(ii, kk) * Ci[JJ, LL] + Fi[LL, ii] * Fi[JJ, kk])
                            v -= pg * Jq * (Fi[LL, kk] * Fi[JJ, ii] - Fi[JJ, kk] * Fi[LL, ii])
                            A[g, h] = v
                    # dK0_IJ / dF_h (I, J in R, Z) contracted: Grad N_a . dK0/dF_h . Grad p
                    dKg = ti.Matrix.zero(ti.f64, 4, 5)
                    for h in range(5):
                        kk = _gi(h)
                        LL = _gJ(h)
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
                            Ba = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                            if c == 0:
                                Ba = ti.Vector([dR[a], dZ[a], 0.0, 0.0, Nv[a] / R])
                            else:
                                Ba = ti.Vector([0.0, 0.0, dR[a], dZ[a], 0.0])
                            ABa = A @ Ba  # A[g, :] . B[:, ac]
                            for b in range(4):
                                for d in range(2):
                                    Bb = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
                                    if d == 0:
                                        Bb = ti.Vector([dR[b], dZ[b], 0.0, 0.0, Nv[b] / R])
                                    else:
                                        Bb = ti.Vector([0.0, 0.0, dR[b], dZ[b], 0.0])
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
