"""Geometric multigrid on a structured 2-D node grid: prolongations, Galerkin
level operators, Chebyshev smoothing and the reference (numpy) V-cycle.

See :mod:`tcallus.linsolve.multigrid.gmres` for how they precondition the
step system; the Taichi form of the V-cycle is :mod:`.kernels`.
"""
from __future__ import annotations

import logging

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..base import SolverError

log = logging.getLogger(__name__)


# ------------------------------------------------------------ prolongations
def coarsen_axis(x: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
    """Coarse node indices (every other node, the last one kept) of an axis with
    coordinates ``x`` and the 1-D linear interpolation (len(x) x n_coarse)."""
    n = x.size
    keep = np.arange(0, n, 2)
    if keep[-1] != n - 1:
        keep = np.append(keep, n - 1)
    pos = np.full(n, -1, dtype=np.int64)
    pos[keep] = np.arange(keep.size)
    mid = np.flatnonzero(pos < 0)  # always between two kept nodes i - 1, i + 1
    wa = (x[mid + 1] - x[mid]) / (x[mid + 1] - x[mid - 1])
    rows = np.concatenate([keep, mid, mid])
    cols = np.concatenate([pos[keep], pos[mid - 1], pos[mid + 1]])
    vals = np.concatenate([np.ones(keep.size), wa, 1.0 - wa])
    return keep, sp.csr_matrix((vals, (rows, cols)), shape=(n, keep.size))


def _identity_axis(x):
    return np.arange(x.size), sp.identity(x.size, format="csr")


def coarsen_level(r: np.ndarray, z: np.ndarray, maps: list[np.ndarray], tied: int = -1):
    """Prolongation from the next coarser node grid to one level.

    ``maps``: per component, the unknown index of each node (flat ``i * nz + j``
    over the (len(r), len(z)) node grid): >= 0 free, -1 prescribed zero, -2 no
    unknown (void). ``tied``: the index of the rigid-platen unknown shared by
    several nodes (-1: none). Returns ``P`` (n_fine x n_coarse, CSR) and the
    coarse ``(r, z, maps, tied)``.
    """
    P, ((rc, zc), cmaps, tied_c) = coarsen_level_nd((r, z), maps, tied)
    return P, (rc, zc, cmaps, tied_c)


def coarsen_level_nd(axes, maps: list[np.ndarray], tied: int = -1):
    """:func:`coarsen_level` on a node grid of any dimension: ``axes`` the node
    coordinates per axis (nodes in C order); returns ``P`` and the coarse
    ``(axes, maps, tied)``. Every axis of more than 3 nodes is coarsened."""
    parts = [coarsen_axis(x) if x.size > 3 else _identity_axis(x) for x in axes]
    keeps = [k for k, _ in parts]
    Pn = parts[0][1]
    for _, P1 in parts[1:-1]:
        Pn = sp.kron(Pn, P1, format="csr")
    Pn = sp.kron(Pn, parts[-1][1], format="coo") if len(parts) > 1 else Pn.tocoo()
    ncn = int(np.prod([k.size for k in keeps]))
    # the fine node at each coarse node
    coincident = np.ravel_multi_index(tuple(np.meshgrid(*keeps, indexing="ij")),
                                      tuple(x.size for x in axes)).ravel()
    ncomp = len(maps)
    state = np.full((ncn, ncomp), -2, dtype=np.int64)  # 0 free, -1 fixed, -3 tied, -2 none
    for c, m in enumerate(maps):
        touched = np.zeros(ncn, dtype=bool)
        touched[Pn.col[m[Pn.row] >= 0]] = True
        fc = m[coincident]
        st = np.where(touched, 0, -2)
        st[fc == -1] = -1
        if tied >= 0:
            st[fc == tied] = -3
        state[:, c] = st
    flat = state.ravel()  # node-major: (node, component) interleaved like the fine dofs
    idx = np.full(flat.size, -2, dtype=np.int64)
    free = flat == 0
    idx[free] = np.arange(int(free.sum()))
    n_c = int(free.sum())
    tied_c = -1
    if (flat == -3).any():
        tied_c = n_c
        idx[flat == -3] = tied_c
        n_c += 1
    idx[flat == -1] = -1
    idx = idx.reshape(ncn, ncomp)
    cmaps = [idx[:, c].copy() for c in range(ncomp)]
    n_f = 1 + max(int(m.max()) for m in maps)
    rows, cols, vals = [], [], []
    for c, m in enumerate(maps):
        f = m[Pn.row]
        d = cmaps[c][Pn.col]
        ok = (f >= 0) & (d >= 0)
        if tied >= 0:
            ok &= f != tied
        rows.append(f[ok])
        cols.append(d[ok])
        vals.append(Pn.data[ok])
    if tied >= 0:
        rows.append(np.array([tied]))
        cols.append(np.array([tied_c]))
        vals.append(np.array([1.0]))
    P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_f, n_c))
    P.sum_duplicates()
    return P, (tuple(x[k] for x, k in zip(axes, keeps)), cmaps, tied_c)


def u_node_maps(hints) -> tuple[list[np.ndarray], int]:
    """Per-component node maps of the displacement unknowns (see
    :func:`coarsen_level`) from the step system's grid hints (every field but
    the last is a displacement component)."""
    act = hints.active
    maps = []
    for c in range(hints.n_fields - 1):
        mm = hints.node_dofs[:, c].copy()
        mm[~act] = -2
        maps.append(mm)
    return maps, int(hints.tied)


def p_node_maps(hints, n_u: int) -> list[np.ndarray]:
    """Node map of the pressure unknowns (the last field), numbered from 0
    within the p block."""
    m = hints.node_dofs[:, -1].copy()
    m[m >= 0] -= n_u
    m[~hints.active] = -2
    return [m]


def prolongations(r, z, maps, tied=-1, coarse_size: int = 400, max_levels: int = 16,
                  ) -> list[sp.csr_matrix]:
    """The prolongations of a hierarchy, fine to coarse, until at most
    ``coarse_size`` unknowns (or the grid cannot be coarsened further)."""
    Ps = []
    n = 1 + max(int(m.max()) for m in maps)
    while n > coarse_size and len(Ps) + 1 < max_levels and (r.size > 3 or z.size > 3):
        P, (r, z, maps, tied) = coarsen_level(r, z, maps, tied)
        if P.shape[1] >= 0.9 * n:  # no real coarsening left
            break
        Ps.append(P)
        n = P.shape[1]
    return Ps


def prolongations_nd(axes, maps, tied=-1, coarse_size: int = 400, max_levels: int = 16,
                     ) -> list[sp.csr_matrix]:
    """:func:`prolongations` on a node grid of any dimension (``axes``)."""
    Ps = []
    n = 1 + max(int(m.max()) for m in maps)
    axes = tuple(axes)
    while n > coarse_size and len(Ps) + 1 < max_levels and any(x.size > 3 for x in axes):
        P, (axes, maps, tied) = coarsen_level_nd(axes, maps, tied)
        if P.shape[1] >= 0.9 * n:  # no real coarsening left
            break
        Ps.append(P)
        n = P.shape[1]
    return Ps


def galerkin(A: sp.spmatrix, Ps: list[sp.csr_matrix]) -> list[sp.csr_matrix]:
    """Level operators A_0 = A, A_{l+1} = P_l^T A_l P_l."""
    As = [sp.csr_matrix(A)]
    for P in Ps:
        As.append((P.T @ (As[-1] @ P)).tocsr())
    for M in As:
        M.sort_indices()
    return As


def smoothed_galerkin(A: sp.spmatrix, Ps: list[sp.csr_matrix], lanczos_steps: int = 12
                      ) -> tuple[list[sp.csr_matrix], list[sp.csr_matrix], list[float]]:
    """(smoothed prolongations, level operators, lmax(D^-1 A) of each level but the
    coarsest): :func:`galerkin` on P_l <- (I - w D_l^-1 A_l) P_l, w = 4 / (3 lmax_l), each
    level's smoothing on the level operator just formed (:class:`Hierarchy`)."""
    A = sp.csr_matrix(A)
    A.sort_indices()
    As, out, lms = [A], [], []
    for P in Ps:
        d = 1.0 / A.diagonal()
        lm = lanczos_lmax(A, d, lanczos_steps)
        Pl = (P - sp.diags((4.0 / (3.0 * lm)) * d) @ (A @ P)).tocsr()
        Pl.eliminate_zeros()
        Pl.sort_indices()
        A = (Pl.T @ (A @ Pl)).tocsr()
        A.sort_indices()
        out.append(Pl)
        As.append(A)
        lms.append(lm)
    return out, As, lms


def lanczos_lmax(A: sp.spmatrix, dinv: np.ndarray, steps: int = 12, seed: int = 0) -> float:
    """Largest eigenvalue of D^-1 A (Lanczos on D^-1/2 A D^-1/2, deterministic start)."""
    n = A.shape[0]
    if n <= 2 * steps:
        s = np.sqrt(dinv)
        return float(np.linalg.eigvalsh((A.toarray() * s[:, None]) * s[None, :])[-1])
    s = np.sqrt(dinv)
    v = np.random.default_rng(seed).standard_normal(n)
    v /= np.linalg.norm(v)
    v_old = np.zeros(n)
    alpha, beta = [], []
    b = 0.0
    for _ in range(steps):
        w = s * (A @ (s * v)) - b * v_old
        a = float(w @ v)
        w -= a * v
        alpha.append(a)
        b = float(np.linalg.norm(w))
        if b <= 1e-14 * abs(a):
            break
        beta.append(b)
        v_old, v = v, w / b
    k = len(alpha)
    T = np.diag(alpha) + np.diag(beta[:k - 1], 1) + np.diag(beta[:k - 1], -1)
    return float(np.linalg.eigvalsh(T)[-1])


def dense_inverse(A: sp.spmatrix) -> np.ndarray:
    """Inverse of the (small, SPD) coarsest operator."""
    Ad = A.toarray()
    try:
        c = sla.cho_factor(Ad)
        return sla.cho_solve(c, np.eye(Ad.shape[0]))
    except np.linalg.LinAlgError:
        log.warning("multigrid: coarsest operator (%d unknowns) is not positive definite; "
                    "using its pseudo-inverse", Ad.shape[0])
        return np.linalg.pinv(Ad)


class Hierarchy:
    """Level operators of one SPD block and their smoother data (numpy side)."""

    def __init__(self, A: sp.spmatrix, Ps: list[sp.csr_matrix], cycle: tuple[int, int] = (2, 2),
                 ratio: float = 20.0, lanczos_steps: int = 12, smooth_prolongation: bool = False):
        """``smooth_prolongation``: each geometric prolongation is first smoothed by one
        damped Jacobi step on its level's operator, P_l <- (I - w D_l^-1 A_l) P_l with
        w = 4 / (3 lmax(D_l^-1 A_l)) (the prolongator smoothing of smoothed aggregation,
        Vanek, Mandel & Brezina 1996), so the interpolation follows the stiffness jumps
        that a bilinear / trilinear one cuts across (bone forming inside soft tissue); the
        coarse operators are still the Galerkin products, with a wider stencil."""
        if smooth_prolongation:
            Ps, As, lm = smoothed_galerkin(A, Ps, lanczos_steps)
        else:
            As, lm = galerkin(A, Ps), None
        self.Ps = Ps
        self.Rs = [P.T.tocsr() for P in Ps]
        for M in self.Rs:
            M.sort_indices()
        self.As = As
        self.dinv = []
        for M in self.As:
            d = M.diagonal()
            if not np.all(d > 0):
                raise SolverError("multigrid: a level operator has a non-positive diagonal "
                                  "(the block is not positive definite)")
            self.dinv.append(1.0 / d)
        self.pre, self.post = (int(c) for c in cycle)
        self.ratio = float(ratio)
        if lm is None:
            lm = [lanczos_lmax(M, d, lanczos_steps) for M, d in
                  zip(self.As[:-1], self.dinv[:-1])]
        self.lmax = [1.1 * v for v in lm]
        self.cinv = dense_inverse(self.As[-1])
        self.sizes = [M.shape[0] for M in self.As]
        self.nnz = [M.nnz for M in self.As]

    def release(self) -> None:
        """Drop the scipy level matrices once they live in an :class:`MGStore`
        (the reference V-cycle then no longer works)."""
        self.As = self.Rs = None

    def cheb(self, level: int) -> tuple[float, float]:
        """(theta, delta): centre and half-width of the Chebyshev interval."""
        if level >= len(self.lmax):
            return 1.0, 0.5
        hi = self.lmax[level]
        lo = hi / self.ratio
        return 0.5 * (hi + lo), 0.5 * (hi - lo)

    # reference implementation (numpy / scipy): the kernels must match it
    def reference(self, rounded: bool = True) -> "Hierarchy":
        """A copy whose level matrices are rounded to f32 like the kernels' store
        (``rounded``), for :meth:`vcycle`."""
        import copy

        h = copy.copy(self)
        if rounded:
            r = lambda M: M.astype(np.float32).astype(np.float64)
            h.As, h.Ps, h.Rs = [r(M) for M in self.As], [r(M) for M in self.Ps], \
                [r(M) for M in self.Rs]
        return h

    def smooth(self, level: int, x: np.ndarray | None, b: np.ndarray, degree: int) -> np.ndarray:
        """``degree`` Chebyshev steps from x (None: zero)."""
        if degree == 0:
            return np.zeros_like(b) if x is None else x
        A, d = self.As[level], self.dinv[level]
        theta, delta = self.cheb(level)
        sigma = theta / delta
        rho = 1.0 / sigma
        r = d * (b if x is None else b - A @ x)
        dd = r / theta
        x = dd.copy() if x is None else x + dd
        for _ in range(degree - 1):
            rho_new = 1.0 / (2.0 * sigma - rho)
            r = r - d * (A @ dd)
            dd = rho_new * rho * dd + 2.0 * rho_new / delta * r
            x = x + dd
            rho = rho_new
        return x

    def vcycle(self, b: np.ndarray, level: int = 0) -> np.ndarray:
        """One V-cycle (self.pre, self.post) for A_level x = b."""
        if level == len(self.As) - 1:
            return self.cinv @ b
        x = self.smooth(level, None, b, self.pre)
        r = b - self.As[level] @ x
        x = x + self.Ps[level] @ self.vcycle(self.Rs[level] @ r, level + 1)
        return self.smooth(level, x, b, self.post)
