"""Fill-reducing orderings of the u-p unknowns for the direct solver.

Geometric nested dissection on the structured node grid: split the grid by a
line of nodes across its longer side, order both halves recursively, the
separator last. On 2-D grids this gives O(n log n) fill, and because the
step matrix [[K, -Q], [-Q^T, -C]] is symmetric quasi-definite (K positive
definite, C positive definite thanks to the stabilisation term) it can be
factorised in this order without pivoting (Vanderbei 1995).
"""
from __future__ import annotations

import numpy as np


def box_tree(n_i: int, n_j: int, leaf: int):
    """Geometric nested dissection of an n_i x n_j node grid as a tree.

    Returns fronts in postorder as (node indices (flat i * n_j + j), child
    front ids): a box of at most ``leaf`` nodes is a leaf front; a larger box
    is split by the middle line of nodes across its longer side (the
    separator front) into two boxes, ordered first.
    """
    fronts: list[tuple[np.ndarray, list[int]]] = []

    def build(i0, i1, j0, j1) -> int:
        if (i1 - i0) * (j1 - j0) <= leaf or (i1 - i0 < 3 and j1 - j0 < 3):
            ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
            fronts.append(((ii * n_j + jj).ravel(), []))
            return len(fronts) - 1
        if i1 - i0 >= j1 - j0:
            m = (i0 + i1) // 2
            kids = [build(i0, m, j0, j1), build(m + 1, i1, j0, j1)]
            nodes = m * n_j + np.arange(j0, j1)
        else:
            m = (j0 + j1) // 2
            kids = [build(i0, i1, j0, m), build(i0, i1, m + 1, j1)]
            nodes = np.arange(i0, i1) * n_j + m
        fronts.append((nodes, [k for k in kids if k >= 0]))
        return len(fronts) - 1

    build(0, n_i, 0, n_j)
    return fronts


def node_grid_2d(hints) -> tuple[int, int]:
    """(n_i, n_j) nodes of the step system's grid; the orderings here are 2-D."""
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
