"""Structured axisymmetric (r, z) tensor-product grid.

Nodes sit at ``r_nodes[i], z_nodes[j]`` (mm); element ``(i, j)`` spans
``[r_i, r_{i+1}] x [z_j, z_{j+1}]``. Spacing may be graded so that grid lines
fall on material interfaces (:func:`graded_axis`). An element mask marks the
active (non-void) elements; nodes touching no active element carry no unknowns.

Flat indices: element ``e = i * nz + j`` (``nz`` elements in z), node
``n = i * (nz + 1) + j``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np


def graded_axis(breakpoints: Sequence[float], h: float, min_cells: int = 1) -> np.ndarray:
    """Node coordinates through every breakpoint, spacing at most ``h``.

    Each segment between consecutive breakpoints is split uniformly into
    ``max(min_cells, ceil(length / h))`` cells, so every breakpoint (a
    material interface) is a grid line.
    """
    b = np.asarray(sorted(set(float(x) for x in breakpoints)), dtype=float)
    if b.size < 2:
        raise ValueError("graded_axis needs at least two distinct breakpoints")
    if not h > 0:
        raise ValueError(f"grid spacing h={h} must be > 0")
    pts = [b[:1]]
    for a, c in zip(b[:-1], b[1:]):
        n = max(min_cells, int(np.ceil((c - a) / h - 1e-9)))
        pts.append(np.linspace(a, c, n + 1)[1:])
    return np.concatenate(pts)


@dataclass
class AxisymGrid:
    """Tensor-product grid with an active-element mask (units: mm)."""

    r_nodes: np.ndarray
    z_nodes: np.ndarray
    active: np.ndarray | None = None  # bool (nr, nz) elements
    _hr: np.ndarray = field(init=False, repr=False)
    _hz: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.r_nodes = np.asarray(self.r_nodes, dtype=float)
        self.z_nodes = np.asarray(self.z_nodes, dtype=float)
        for name, x in (("r_nodes", self.r_nodes), ("z_nodes", self.z_nodes)):
            if x.ndim != 1 or x.size < 2:
                raise ValueError(f"grid: {name} needs at least 2 nodes")
            if np.any(np.diff(x) <= 0):
                raise ValueError(f"grid: {name} must be strictly increasing")
        if self.r_nodes[0] < 0:
            raise ValueError("grid: r_nodes must be >= 0 (axisymmetric radius)")
        if self.active is None:
            self.active = np.ones((self.nr, self.nz), dtype=bool)
        self.active = np.asarray(self.active, dtype=bool)
        if self.active.shape != (self.nr, self.nz):
            raise ValueError(
                f"grid: active mask shape {self.active.shape} != elements {(self.nr, self.nz)}")
        if not self.active.any():
            raise ValueError("grid: no active element")
        self._hr = np.diff(self.r_nodes)
        self._hz = np.diff(self.z_nodes)

    # sizes ---------------------------------------------------------------
    @property
    def nr(self) -> int:
        """Number of elements in r."""
        return self.r_nodes.size - 1

    @property
    def nz(self) -> int:
        """Number of elements in z."""
        return self.z_nodes.size - 1

    @property
    def n_elements(self) -> int:
        return self.nr * self.nz

    @property
    def n_nodes(self) -> int:
        return (self.nr + 1) * (self.nz + 1)

    @property
    def n_active(self) -> int:
        return int(self.active.sum())

    # geometry ------------------------------------------------------------
    @property
    def hr(self) -> np.ndarray:
        return self._hr

    @property
    def hz(self) -> np.ndarray:
        return self._hz

    def element_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(rc, zc), each (nr, nz), mm."""
        rc = 0.5 * (self.r_nodes[:-1] + self.r_nodes[1:])
        zc = 0.5 * (self.z_nodes[:-1] + self.z_nodes[1:])
        return np.meshgrid(rc, zc, indexing="ij")

    def element_volumes(self) -> np.ndarray:
        """Ring volume 2 pi r_c hr hz of each element (mm^3), exact for a ring."""
        rc, _ = self.element_centres()
        return 2.0 * np.pi * rc * np.outer(self.hr, self.hz)

    def node_coords(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, Z) nodal coordinates, each (nr+1, nz+1), mm."""
        return np.meshgrid(self.r_nodes, self.z_nodes, indexing="ij")

    def active_nodes(self) -> np.ndarray:
        """bool (nr+1, nz+1): node touches at least one active element."""
        a = self.active
        n = np.zeros((self.nr + 1, self.nz + 1), dtype=bool)
        n[:-1, :-1] |= a
        n[1:, :-1] |= a
        n[1:, 1:] |= a
        n[:-1, 1:] |= a
        return n

    def element_nodes(self) -> np.ndarray:
        """(n_elements, 4) flat node indices, counter-clockwise from (i, j)."""
        i, j = np.meshgrid(np.arange(self.nr), np.arange(self.nz), indexing="ij")
        i = i.ravel()
        j = j.ravel()
        m = self.nz + 1
        return np.stack([i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1], axis=1)

    def boundary_nodes(self, side: str) -> np.ndarray:
        """bool (nr+1, nz+1) mask of the nodes on a grid side: axis/outer/bottom/top."""
        m = np.zeros((self.nr + 1, self.nz + 1), dtype=bool)
        if side == "axis":
            m[0, :] = True
        elif side == "outer":
            m[-1, :] = True
        elif side == "bottom":
            m[:, 0] = True
        elif side == "top":
            m[:, -1] = True
        else:
            raise ValueError(f"side={side!r}; allowed: axis, outer, bottom, top")
        return m & self.active_nodes()

    # what writers and messages need of any grid (also StructuredGrid) ------------
    #: the coordinate names of the axes (messages, saved arrays)
    axis_names = ("r", "z")
    ndim = 2

    def coordinate_arrays(self) -> dict[str, np.ndarray]:
        """The node coordinates per axis, as saved in each day's npz (mm)."""
        return {"r_nodes": self.r_nodes, "z_nodes": self.z_nodes}

    def vtk_cells(self) -> tuple[np.ndarray, str, np.ndarray]:
        """(points (n_nodes, 3) mm with r -> x, z -> y, the meshio cell type, the active
        elements' node lists): the grid as ParaView reads it."""
        R, Z = self.node_coords()
        pts = np.stack([R.ravel(), Z.ravel(), np.zeros(R.size)], axis=1)
        return pts, "quad", self.element_nodes()[self.active.ravel()]

    def exposed_faces(self) -> dict[str, np.ndarray]:
        """Faces of active elements not shared with another active element.

        Returns bool arrays per side of the element: ``'r-'`` (inner radial
        face), ``'r+'``, ``'z-'``, ``'z+'``, each (nr, nz).
        """
        a = self.active
        pad = np.pad(a, 1, constant_values=False)
        return {
            "r-": a & ~pad[:-2, 1:-1],
            "r+": a & ~pad[2:, 1:-1],
            "z-": a & ~pad[1:-1, :-2],
            "z+": a & ~pad[1:-1, 2:],
        }
