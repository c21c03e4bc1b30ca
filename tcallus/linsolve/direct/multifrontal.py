"""Multifrontal signed-Cholesky factorisation of the step matrix on the grid's
nested-dissection tree.

The step matrix of a backward-Euler step::

    A = [ K      -Q ]      K symmetric positive definite (displacements)
        [ -Q^T   -C ]      C symmetric positive definite (pressures, thanks to
                           the stabilisation term)

is symmetric quasi-definite, so every symmetric permutation of it has a
factorisation ``A = L J L^T`` with J = +1 on the displacement and -1 on the
pressure unknowns and no pivoting (Vanderbei 1995). This module computes it
with dense frontal matrices on the geometric nested-dissection tree of the
structured node grid (George 1973; Duff & Reid 1983):

* symbolic phase (once per grid and boundary conditions): the tree of node
  boxes and separator lines, each tree node a *front* that eliminates its own
  unknowns; its boundary (the unknowns of enclosing separators it couples to),
  the positions of the matrix entries it assembles, and where its update
  matrix goes in its parent;
* numeric phase (once per day: materials and dt): in postorder, each front
  assembles its entries of A and its children's update matrices into two dense
  blocks, its own columns (the panel, nf x s) and the update block (b x b) of its
  boundary, eliminates its own unknowns (displacements first: Cholesky of the
  displacement block; then Cholesky of minus the pressure Schur complement:
  a *signed* Cholesky, LAPACK through numpy/scipy), keeps the factor columns
  and passes the update block, now ``F22 - L21 J L21^T``, to its parent as it
  is (one front matrix of nf^2 with a copy of its trailing block before: the
  same bits, 5-10 % less time on the 3D callus and about a third less memory in
  flight at the top of the tree);
* solves: forward and backward substitution front by front.

Why not SuperLU (the ``superlu`` method of :class:`DirectSolver`): SuperLU
stores L and U of the symmetric matrix and runs its own dense kernels; the
signed Cholesky stores one packed triangle and runs its dense work in BLAS-3
(measured on the callus, bench/solver.py: half the factor memory, a day of
factorisation + 10 solves 1.4x / 1.9x faster at L2 / L3). The BLAS and LAPACK
calls go through scipy's Cython pointers without the GIL
(:mod:`tcallus.linsolve.direct._lapack`), so independent subtrees can be eliminated on
several threads; BLAS itself runs single-threaded (threadpoolctl). Threads
gained ~1.0-1.2x on the factorisation on the 2-core machine (the per-front
Python work holds the GIL); worker processes (``team``,
:mod:`tcallus.linsolve.direct.mf_team`) gain 1.6x and are what the direct solver uses.
"""
from __future__ import annotations

import functools

import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas

from . import _lapack as lp
from .ordering import box_tree_active, box_tree_nd, node_grid

log = logging.getLogger(__name__)


class FactorisationError(RuntimeError):
    """A front's block was not definite (the matrix is not quasi-definite)."""


@dataclass
class Front:
    own: np.ndarray        # global unknowns eliminated here: displacements, then pressures
    n_own_u: int           # how many of ``own`` are displacements
    bnd: np.ndarray        # global unknowns of enclosing separators it couples to (by position)
    children: list[int]    # fronts whose update matrices it assembles
    ptr: np.ndarray        # positions in A.data of the entries it assembles (rows own)
    flat: np.ndarray       # their flat index in the lower triangle of the Fortran-order
                           # front matrix (row + col * nf, row >= col)
    runs: list[list[tuple[int, int, int]]]  # per child: (child pos, front pos, length) of
                                            # the contiguous runs of the child's bnd here,
                                            # split where the front's own unknowns end
    maps: list[np.ndarray]  # per child: the front position of each unknown of its bnd

    @property
    def size(self) -> int:
        return self.own.size + self.bnd.size


# ------------------------------------------------------------------- symbolic
def _runs(m: np.ndarray, split: int | None = None) -> list[tuple[int, int, int]]:
    """Contiguous runs of an increasing index map: (source start, target start, length);
    ``split``: a run also ends before the target ``split``."""
    if m.size == 0:
        return []
    brk = np.diff(m) != 1
    if split is not None:
        brk |= m[1:] == split
    brk = np.flatnonzero(brk) + 1
    starts = np.concatenate([[0], brk])
    ends = np.concatenate([brk, [m.size]])
    return [(int(a), int(m[a]), int(e - a)) for a, e in zip(starts, ends)]


@functools.lru_cache(maxsize=4096)
def _packed_lower(s: int, ld: int) -> np.ndarray:
    """Flat Fortran-order indices (leading dimension ``ld``) of the lower
    triangle of an s x s block, column by column: LAPACK's packed 'L' order.
    Cached per (s, ld) in this process (read-only; the fronts' shapes repeat every
    factorisation, and building the index took ~15 % of a level-0 factorisation)."""
    lengths = s - np.arange(s)
    starts = np.arange(s) * (ld + 1)  # the diagonal entries
    first = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    idx = np.repeat(starts - first, lengths) + np.arange(s * (s + 1) // 2)
    idx = idx.astype(np.int32 if ld * ld < 2 ** 31 else np.int64)
    idx.flags.writeable = False
    return idx


def _row_positions(indptr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Positions in a CSR matrix's data of all entries of ``rows``."""
    starts = indptr[rows]
    counts = indptr[rows + 1] - starts
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return offs + np.arange(total)


#: the share of the dense work (flops) that the active-node tree
#: (:func:`~.ordering.box_tree_active`) must save to replace the box tree: another tree
#: is another order of the arithmetic (the factor's bits change) and, at the same work,
#: more fronts cost more Python per front; measured ratios of active to box tree: 2D L0
#: 0.92, L1 0.97, L2 1.00; 3D callus 2 mm 1.02, 1.5 mm 0.94, 1 mm 0.89, 0.75 mm 0.86,
#: 0.5 mm 0.86
ACTIVE_TREE_GAIN = 0.10


class _TreePlan:
    """One front tree's elimination: per front (postorder) its own unknowns (displacements
    first, each part sorted), children and boundary, the elimination positions and the
    dense work (flops) of each front."""

    def __init__(self, boxes, comp: np.ndarray, n: int, n_u: int, indptr, indices):
        # the unknowns of each box's nodes; an unknown of several nodes (the
        # rigid-platen u_z) goes to the root so that every front touching it
        # passes it upwards
        count = np.bincount(comp[comp >= 0], minlength=n)
        shared = np.flatnonzero(count > 1)
        raw = []
        for nodes, _ in boxes:
            d = comp[nodes].ravel()
            d = d[d >= 0]
            if shared.size:
                d = d[count[d] == 1]
            raw.append(d)
        raw[-1] = np.concatenate([raw[-1], shared])
        if raw[-1].size == 0:
            raise ValueError("multifrontal: the tree's root front has no unknowns")

        # drop fronts without unknowns, handing their children to the parent
        keep_id: dict[int, int] = {}
        orphans: dict[int, list[int]] = {}
        fronts_src = []
        for b, (nodes, kids) in enumerate(boxes):
            kk = []
            for k in kids:
                kk.extend([keep_id[k]] if k in keep_id else orphans[k])
            if raw[b].size == 0 and b != len(boxes) - 1:
                orphans[b] = kk
                continue
            keep_id[b] = len(fronts_src)
            fronts_src.append((raw[b], kk))

        # elimination positions: front by front in postorder, u before p
        pos = np.full(n, -1, dtype=np.int64)
        nxt = 0
        owns = []
        for d, _ in fronts_src:
            d = np.concatenate([np.sort(d[d < n_u]), np.sort(d[d >= n_u])])
            pos[d] = np.arange(nxt, nxt + d.size)
            nxt += d.size
            owns.append(d)
        if nxt != n or np.any(pos < 0):
            raise RuntimeError("multifrontal: the tree missed unknowns")  # pragma: no cover
        order = np.argsort(pos)  # position -> unknown
        bnds: list[np.ndarray] = []
        for own, (_, kids) in zip(owns, fronts_src):
            last = pos[own].max()
            p = _row_positions(indptr, own)
            # later unknowns coupled to the front, by elimination position
            cand = pos[np.concatenate([indices[p]] + [bnds[c] for c in kids])]
            bnds.append(order[np.unique(cand[cand > last])])
        self.fronts_src, self.owns, self.pos, self.bnds = fronts_src, owns, pos, bnds
        s_ = np.array([o.size for o in owns], dtype=float)
        b_ = np.array([b.size for b in bnds], dtype=float)
        self.flops = s_ ** 3 / 3 + s_ ** 2 * b_ + s_ * b_ ** 2  # dense elimination work


class Symbolic:
    """The front tree of one (grid, dof map) and one matrix pattern."""

    def __init__(self, hints, n_u: int, pattern, leaf: int = 48):
        """``hints``: the step system's :class:`~tcallus.linsolve.base.GridHints`
        (a 2-D or 3-D node grid); ``n_u``: the displacement unknowns, eliminated
        first in each front; ``pattern``: the step matrix (CSR)."""
        grid_shape = node_grid(hints)
        n = pattern.shape[0]
        indptr = pattern.indptr.astype(np.int64)
        indices = pattern.indices.astype(np.int64)
        self.n = n
        self.n_u = n_u
        # references, not copies: the step systems of one structure hand out the same pattern
        # arrays every day, so matches() is mostly an identity check
        self.indptr, self.indices = pattern.indptr, pattern.indices

        comp = hints.node_dofs
        plan = _TreePlan(box_tree_nd(grid_shape, leaf), comp, n, n_u, indptr, indices)
        self.tree = "box"
        has_unknowns = (comp >= 0).any(axis=1).reshape(grid_shape)
        if not has_unknowns.all():
            # separators that follow the nodes with unknowns: kept where they save at
            # least ACTIVE_TREE_GAIN of the dense work (the 3D callus from 1 mm down)
            try:
                alt = _TreePlan(box_tree_active(has_unknowns, leaf), comp, n, n_u, indptr,
                                indices)
            except ValueError:  # e.g. a root separator without unknowns: the box tree
                alt = None
            if alt is not None and alt.flops.sum() <= (1 - ACTIVE_TREE_GAIN) * plan.flops.sum():
                plan, self.tree = alt, "active"
        fronts_src, owns, pos, bnds = plan.fronts_src, plan.owns, plan.pos, plan.bnds
        self.pos = pos

        loc = np.full(n, -1, dtype=np.int64)
        order = np.argsort(pos)  # position -> unknown
        row_count = np.diff(indptr)
        self.fronts: list[Front] = []
        for f, (own, kids) in enumerate(zip(owns, (k for _, k in fronts_src))):
            p = _row_positions(indptr, own)
            bnd = bnds[f]
            idx = np.concatenate([own, bnd])
            nf = idx.size
            loc[idx] = np.arange(nf)
            rows = np.repeat(np.arange(own.size), row_count[own])
            cols = loc[indices[p]]
            # the front is used through its lower triangle only (Fortran order,
            # row >= col): entries of descendants' columns came in through the
            # updates; own-own entries appear twice in a symmetric matrix
            ok = (cols >= 0) & ((cols >= own.size) | (rows >= cols))
            p, rows, cols = p[ok], rows[ok], cols[ok]
            hi, lo = np.maximum(rows, cols), np.minimum(rows, cols)
            cmap = [loc[self.fronts[c].bnd] for c in kids]
            for m in cmap:
                if np.any(m < 0):
                    raise RuntimeError("multifrontal: a child's update escapes its parent")  # pragma: no cover
            if nf * nf >= 2 ** 31:
                raise ValueError(f"multifrontal: a front of {nf} unknowns is too large")
            self.fronts.append(Front(
                own=own, n_own_u=int(np.count_nonzero(own < n_u)), bnd=bnd,
                children=list(kids), ptr=p.astype(np.int32),
                flat=(hi + lo * nf).astype(np.int32),
                runs=[_runs(m, own.size) for m in cmap],
                maps=[m.astype(np.intp) for m in cmap]))
            loc[idx] = -1
        if self.fronts[-1].bnd.size:
            raise RuntimeError("multifrontal: the root front has a boundary")  # pragma: no cover
        self.sign = np.ones(n)
        self.sign[n_u:] = -1.0
        # the solves work in elimination order: own unknowns are a slice there
        self.order = order
        self.sign_pos = self.sign[self.order]
        self.own_start = [int(pos[f.own[0]]) for f in self.fronts]
        self.own_size = [int(f.own.size) for f in self.fronts]
        # the factor lives in one buffer, front after front (packed own
        # triangle, then the bnd x own block): one allocation, read in order
        sz = [f.own.size * (f.own.size + 1) // 2 + f.bnd.size * f.own.size for f in self.fronts]
        self.factor_offset = np.concatenate([[0], np.cumsum(sz)]).astype(np.int64)
        self.bnd_pos = [pos[f.bnd].astype(np.intp) for f in self.fronts]
        # first front of each front's subtree (postorder: the subtree is a range)
        self.first = np.arange(len(self.fronts))
        for f, fr in enumerate(self.fronts):
            if fr.children:
                self.first[f] = min(self.first[c] for c in fr.children)
        self.flops = plan.flops  # dense elimination work per front

    def matches(self, A) -> bool:
        if A.indptr is self.indptr and A.indices is self.indices:
            return True
        return (A.indptr.size == self.indptr.size and A.indices.size == self.indices.size
                and np.array_equal(A.indptr, self.indptr) and np.array_equal(A.indices, self.indices))

    @property
    def factor_entries(self) -> int:
        """Stored factor entries (packed own triangle + bnd x own per front)."""
        return int(self.factor_offset[-1])



# -------------------------------------------------------------------- numeric
_controller = None


def _blas_single_thread():
    """A context running BLAS single-threaded (threads come from the tree)."""
    return blas_threads(1)


def blas_threads(n: int):
    """A context running BLAS on ``n`` threads."""
    global _controller
    from threadpoolctl import ThreadpoolController

    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=int(n), user_api="blas")


def task_roots(symbolic: Symbolic, n_tasks: int) -> tuple[list[int], list[int]]:
    """Split the tree into ``n_tasks`` (or more) independent subtrees.

    Returns (subtree roots, top fronts): the top fronts are the ancestors
    that remain, to eliminate after the subtrees. The costliest subtree is
    split first.
    """
    fronts = symbolic.fronts
    cost = np.zeros(len(fronts))
    for f, fr in enumerate(fronts):  # postorder: children first
        cost[f] = symbolic.flops[f] + sum(cost[c] for c in fr.children)
    roots, tops = [len(fronts) - 1], []
    while len(roots) < n_tasks:
        splittable = [r for r in roots if fronts[r].children]
        if not splittable:
            break
        r = max(splittable, key=lambda f: cost[f])
        roots.remove(r)
        tops.append(r)
        roots.extend(fronts[r].children)
    roots.sort(key=lambda f: -cost[f])
    return roots, sorted(tops)


class MultifrontalFactor:
    """``A = L J L^T`` of a quasi-definite matrix with the pattern of ``symbolic``.

    ``threads`` > 1: independent subtrees are eliminated in a thread pool
    (the dense kernels release the GIL); BLAS itself runs single-threaded.
    """

    def __init__(self, symbolic: Symbolic, A, threads: int = 1, team=None):
        if not symbolic.matches(A):
            raise ValueError("multifrontal: the matrix pattern differs from the symbolic analysis")
        self.symbolic = symbolic
        self.threads = max(1, int(threads))
        self.team = team
        fronts = symbolic.fronts
        self.M: list[np.ndarray | None] = [None] * len(fronts)    # packed lower own x own
        self.L21: list[np.ndarray | None] = [None] * len(fronts)  # bnd x own
        data = np.ascontiguousarray(A.data, dtype=np.float64)
        if team is not None:
            # the team's shared buffer: valid until the team's next factorisation;
            # holding its SharedMemory keeps it mapped after the team is closed
            self.buf = team.shared.arrays["buf"]
            self._shm = team.shared.blocks["buf"]
            with _blas_single_thread():
                team.factor(self, data)
            return
        # one buffer for the whole factor, front after front: one allocation,
        # streamed in order by the solves
        self.buf = np.empty(int(symbolic.factor_offset[-1]))
        updates: dict[int, np.ndarray] = {}
        with _blas_single_thread():
            if self.threads == 1:
                for f in range(len(fronts)):
                    self._eliminate(f, data, updates)
            else:
                roots, tops = task_roots(symbolic, 2 * self.threads)

                def run(r):
                    for f in range(symbolic.first[r], r + 1):
                        self._eliminate(f, data, updates)

                with ThreadPoolExecutor(self.threads) as pool:
                    for fut in [pool.submit(run, r) for r in roots]:
                        fut.result()
                for f in tops:
                    self._eliminate(f, data, updates)
        if updates:
            raise RuntimeError("multifrontal: update matrices left over")  # pragma: no cover

    def lower(self, fid: int) -> np.ndarray:
        """The dense lower-triangular own x own factor block of front ``fid``."""
        s = self.symbolic.fronts[fid].own.size
        out = np.zeros((s, s), order="F")
        out.reshape(-1, order="F")[_packed_lower(s, s)] = self.M[fid]
        return out

    def _eliminate(self, fid: int, data: np.ndarray, updates: dict) -> None:
        """Eliminate front ``fid``: its columns (the panel P, nf x s) and its update
        block (U, b x b) are separate Fortran arrays, so that U goes to the parent as it
        is (no copy of the front's trailing block) and the front's nf^2 is never
        allocated; both are used through their lower triangles only."""
        fr = self.symbolic.fronts[fid]
        s, n_u = fr.own.size, fr.n_own_u
        npp = s - n_u
        nf = fr.size
        b = nf - s
        P = np.zeros((nf, s), order="F")
        U = np.zeros((b, b), order="F")
        Pr = P.reshape(-1, order="F")
        Pr[fr.flat] = data[fr.ptr]  # the matrix's entries all lie in the own columns
        for c, runs, m in zip(fr.children, fr.runs, fr.maps):
            Uc = updates.pop(c)
            # extend-add by column runs of the child's update: each run's rows from its
            # diagonal down (the lower triangle and the run's own diagonal block)
            for ca, pa, la in runs:
                if pa < s:
                    P[m[ca:], pa:pa + la] += Uc[ca:, ca:ca + la]
                else:
                    U[m[ca:] - s, pa - s:pa - s + la] += Uc[ca:, ca:ca + la]
        # signed Cholesky of the own block: displacements, then minus the
        # pressure Schur complement
        info = lp.potrf_lower(P, 0, n_u)
        if info == 0 and npp:
            lp.trsm_right_lower_t(P, 0, n_u, (n_u, 0), npp)        # X^T = F_pu Lu^-T
            lp.syrk_lower(P, n_u, npp, (n_u, 0), n_u, 1.0, -1.0)    # X^T X - F_pp
            info = lp.potrf_lower(P, n_u, npp)
            if info:
                info += n_u
        if info:
            raise FactorisationError(
                f"front {fid} ({s} unknowns): leading minor {info} not definite "
                "(the matrix is not quasi-definite)")
        o = int(self.symbolic.factor_offset[fid])
        M = self.M[fid] = self.buf[o:o + s * (s + 1) // 2]
        M[:] = Pr[_packed_lower(s, nf)]  # column-major packed lower ('L' of dtpsv)
        if b:
            lp.trsm_right_lower_t(P, 0, s, (s, 0), b)             # G = F21 M^-T
            lp.syrk_into(U, P, (s, 0), n_u, -1.0, 1.0)             # F22 - G_u G_u^T
            lp.syrk_into(U, P, (s, n_u), npp, 1.0, 1.0)            #     + G_p G_p^T
            o += s * (s + 1) // 2
            L21 = self.buf[o:o + b * s].reshape((b, s), order="F")
            L21[:, :n_u] = P[s:, :n_u]
            np.negative(P[s:, n_u:s], out=L21[:, n_u:])             # L21 = G J
            self.L21[fid] = L21
            updates[fid] = U

    @property
    def nbytes(self) -> int:
        return int(self.buf.nbytes)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x = A^-1 b (forward substitution, J, backward substitution), in
        elimination order so that every front's own unknowns are a slice.
        BLAS single-threaded: the products are matrix-vector, where OpenBLAS's
        threads cost more than they bring."""
        with _blas_single_thread():
            if self.team is not None:
                return self.team.solve(self, b)
            return self._solve(b)

    def _solve(self, b: np.ndarray) -> np.ndarray:
        sym = self.symbolic
        y = np.asarray(b, dtype=np.float64)[sym.order]
        nfr = len(sym.fronts)
        self._forward_fronts(range(nfr), y)
        y *= sym.sign_pos
        self._backward_fronts(range(nfr - 1, -1, -1), y)
        x = np.empty_like(y)
        x[sym.order] = y
        return x

    def _forward_fronts(self, fronts, y: np.ndarray) -> None:
        """For each front in ``fronts`` (children before parents): y_own =
        L11^-1 y_own, then y_bnd -= L21 y_own; ``y`` in elimination order."""
        sym = self.symbolic
        M, L21s = self.M, self.L21
        starts, sizes, bnds = sym.own_start, sym.own_size, sym.bnd_pos
        tpsv = blas.dtpsv
        for fid in fronts:
            a = starts[fid]
            e = a + sizes[fid]
            yo = tpsv(sizes[fid], M[fid], y[a:e], lower=1)
            y[a:e] = yo
            L21 = L21s[fid]
            if L21 is not None:
                y[bnds[fid]] -= L21 @ yo

    def _backward_fronts(self, fronts, y: np.ndarray) -> None:
        """For each front in ``fronts`` (parents before children): y_own =
        L11^-T (y_own - L21^T y_bnd)."""
        sym = self.symbolic
        M, L21s = self.M, self.L21
        starts, sizes, bnds = sym.own_start, sym.own_size, sym.bnd_pos
        tpsv = blas.dtpsv
        for fid in fronts:
            a = starts[fid]
            e = a + sizes[fid]
            L21 = L21s[fid]
            zo = y[a:e] if L21 is None else y[a:e] - L21.T @ y[bnds[fid]]
            y[a:e] = tpsv(sizes[fid], M[fid], zo, lower=1, trans=1)
