"""Fill-reducing orderings of the u-p unknowns for the direct solver.

Geometric nested dissection on the structured node grid: split the grid by a
line (2-D) or plane (3-D) of nodes across its longest side, order both halves
recursively, the separator last. On 2-D grids this gives O(n log n) fill (3-D:
O(n^(4/3))), and because the
step matrix [[K, -Q], [-Q^T, -C]] is symmetric quasi-definite (K positive
definite, C positive definite thanks to the stabilisation term) it can be
factorised in this order without pivoting (Vanderbei 1995).

Where only part of the grid's box holds unknowns (the 3D callus: a quarter cylinder,
narrower beyond the callus, in its bounding box), :func:`box_tree_active` shrinks each
box to its nodes with unknowns and cuts it by the plane with the fewest of them; the
multifrontal analysis keeps that tree where it saves enough work
(:data:`~tcallus.linsolve.direct.multifrontal.ACTIVE_TREE_GAIN`).
"""
from __future__ import annotations

import numpy as np


def _flat_nodes(ranges, shape) -> np.ndarray:
    """Flat node indices (C order over ``shape``) of the box ``ranges``."""
    grids = np.meshgrid(*[np.arange(a, b) for a, b in ranges], indexing="ij")
    return np.ravel_multi_index(tuple(g.ravel() for g in grids), shape)


def _dissect(ranges, d: int, m: int, shape, build, fronts) -> int:
    """Split the box ``ranges`` by the node plane m of axis d: both halves built first
    (``build``), then the separator appended to ``fronts``; its front id."""
    a, b = ranges[d]
    lo = [r if k != d else (a, m) for k, r in enumerate(ranges)]
    hi = [r if k != d else (m + 1, b) for k, r in enumerate(ranges)]
    kids = [build(lo), build(hi)]
    sep = [r if k != d else (m, m + 1) for k, r in enumerate(ranges)]
    fronts.append((_flat_nodes(sep, shape), [k for k in kids if k >= 0]))
    return len(fronts) - 1


def box_tree(n_i: int, n_j: int, leaf: int):
    """Geometric nested dissection of an n_i x n_j node grid as a tree
    (:func:`box_tree_nd` of the 2-D shape)."""
    return box_tree_nd((n_i, n_j), leaf)


def box_tree_nd(shape, leaf: int):
    """Geometric nested dissection of a node grid of ``shape`` (2 or 3 axes) as a tree.

    Returns fronts in postorder as (node indices (flat, C order over ``shape``), child
    front ids): a box of at most ``leaf`` nodes (or under 3 nodes along every axis) is
    a leaf front; a larger box is split by the middle plane of nodes across its longest
    side (the first such axis on a tie; the separator front) into two boxes, ordered
    first. Nodes of a box or separator are listed in C order.
    """
    shape = tuple(int(n) for n in shape)
    fronts: list[tuple[np.ndarray, list[int]]] = []

    def build(ranges) -> int:
        sizes = [b - a for a, b in ranges]
        if int(np.prod(sizes)) <= leaf or all(n < 3 for n in sizes):
            fronts.append((_flat_nodes(ranges, shape), []))
            return len(fronts) - 1
        d = int(np.argmax(sizes))
        return _dissect(ranges, d, sum(ranges[d]) // 2, shape, build, fronts)

    build([(0, n) for n in shape])
    return fronts


def box_tree_active(active: np.ndarray, leaf: int, balance: float = 0.4):
    """Nested dissection of the nodes where ``active`` (a bool array of the node grid's
    shape) holds, as a tree in the form of :func:`box_tree_nd` (fronts in postorder as
    (flat node indices, child front ids)).

    Each box is first shrunk to the bounding box of its active nodes; a box of at most
    ``leaf`` active nodes (or under 3 nodes along every axis) is a leaf front; a larger
    one is split by the plane of nodes, across any axis, with the fewest active nodes
    among the planes that leave at least ``balance`` of the box's active nodes on each
    side (the most balanced on a tie; the first axis on a tie of both). On a grid whose
    active nodes fill only part of the box (the quarter cylinder of the 3D callus in its
    bounding box) the separators follow the active region instead of the box: on the 3D
    callus 11-14 % fewer flops at 1-0.5 mm. A box without active nodes makes no front;
    inactive nodes outside every shrunk box belong to none.
    """
    act = np.asarray(active, dtype=bool)
    shape = act.shape
    nd = act.ndim
    fronts: list[tuple[np.ndarray, list[int]]] = []

    def profile(sub, d):
        return sub.sum(axis=tuple(k for k in range(nd) if k != d))

    def build(ranges) -> int:
        sub = act[tuple(slice(a, b) for a, b in ranges)]
        total = int(sub.sum())
        if total == 0:
            return -1
        shrunk = []
        for d, (a, _) in enumerate(ranges):
            nz = np.flatnonzero(profile(sub, d))
            shrunk.append((a + int(nz[0]), a + int(nz[-1]) + 1))
        ranges = shrunk
        sub = act[tuple(slice(a, b) for a, b in ranges)]
        sizes = [b - a for a, b in ranges]
        if total <= leaf or all(n < 3 for n in sizes):
            fronts.append((_flat_nodes(ranges, shape), []))
            return len(fronts) - 1
        best = None
        for d in range(nd):
            if sizes[d] < 3:
                continue
            prof = profile(sub, d)
            above = total - np.cumsum(prof)
            below = total - above - prof
            planes = np.arange(1, sizes[d] - 1)
            side = np.minimum(below[planes], above[planes])
            ok = planes[side >= balance * total]
            if ok.size == 0:  # nothing that balanced: the most balanced plane
                ok = planes[[int(np.argmax(side))]]
            for m in ok:
                key = (int(prof[m]), abs(int(below[m]) - int(above[m])))
                if best is None or key < best[0]:
                    best = (key, d, int(m))
        _, d, m = best
        return _dissect(ranges, d, ranges[d][0] + m, shape, build, fronts)

    build([(0, n) for n in shape])
    return fronts


def node_grid(hints) -> tuple[int, ...]:
    """Nodes along each axis of the step system's grid (2 or 3 axes)."""
    if len(hints.shape) not in (2, 3):
        raise ValueError(f"nested dissection: a 2-D or 3-D node grid is needed, got shape "
                         f"{hints.shape}")
    return tuple(hints.shape)


def node_grid_2d(hints) -> tuple[int, int]:
    """(n_i, n_j) nodes of a 2-D step system's grid (the SuperLU nested-dissection
    ordering below is 2-D)."""
    if len(hints.shape) != 2:
        raise ValueError(f"nested dissection: a 2-D node grid is needed, got shape {hints.shape}")
    return hints.shape


def grid_nested_dissection(n_i: int, n_j: int, leaf: int = 16) -> np.ndarray:
    """Flat node indices (i * n_j + j) of an n_i x n_j node grid in ND order:
    the nodes of :func:`box_tree`'s fronts in postorder."""
    return np.concatenate([nodes for nodes, _ in box_tree(n_i, n_j, leaf)])


def dof_nested_dissection(hints, n: int) -> np.ndarray:
    """Permutation of the ``n`` unknowns following the node ND order.

    Each node contributes its fields' unknowns in turn (``hints.node_dofs``);
    an unknown shared by several nodes (the rigid-platen u_z) takes the place
    of its last node.
    """
    nodes = grid_nested_dissection(*node_grid_2d(hints))
    d = hints.node_dofs[nodes].ravel()
    d = d[d >= 0]
    rev = d[::-1]
    _, first_rev = np.unique(rev, return_index=True)
    order = rev[np.sort(first_rev)][::-1]
    if order.size != n:
        raise RuntimeError("nested dissection missed unknowns")  # pragma: no cover
    return order
