"""A rectilinear structured grid of dimension 2 or 3 (units: mm).

Nodes sit at the tensor product of ``axes`` (one strictly increasing coordinate array
per dimension); element ``(i, j[, k])`` spans ``[x_i, x_{i+1}] x [y_j, y_{j+1}][ x [z_k,
z_{k+1}]]``. An element mask marks the active (non-void) elements; nodes touching no
active element carry no unknowns.

Flat indices are C order over the element and node shapes: element ``e =
(i * ny + j) * nz + k`` (2D: ``i * ny + j``), node likewise over ``shape + 1``, the
same convention as :class:`tcallus.grid.AxisymGrid` (``e = i * nz + j``).

Local node numbering of an element (the element modules' convention): local node
``a`` has the offset bits ``(a & 1, (a >> 1) & 1[, (a >> 2) & 1])`` along the axes,
i.e. lexicographic with the first axis fastest. (The 2D axisymmetric element of
:mod:`tcallus.poro.elements` keeps its own counter-clockwise order.)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

AXIS_NAMES = ("x", "y", "z")


@dataclass
class StructuredGrid:
    """Tensor-product grid of ``len(axes)`` = 2 or 3 dimensions with an element mask."""

    axes: Sequence[np.ndarray]
    active: np.ndarray | None = None  # bool, shape = elements per axis
    _element_nodes: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        self.axes = tuple(np.asarray(a, dtype=float) for a in self.axes)
        if len(self.axes) not in (2, 3):
            raise ValueError(f"grid: {len(self.axes)} axes; a structured grid has 2 or 3")
        for d, x in enumerate(self.axes):
            if x.ndim != 1 or x.size < 2:
                raise ValueError(f"grid: axis {AXIS_NAMES[d]} needs at least 2 nodes")
            if np.any(np.diff(x) <= 0):
                raise ValueError(f"grid: axis {AXIS_NAMES[d]} must be strictly increasing")
        if self.active is None:
            self.active = np.ones(self.shape, dtype=bool)
        self.active = np.asarray(self.active, dtype=bool)
        if self.active.shape != self.shape:
            raise ValueError(f"grid: active mask of shape {self.active.shape}, elements "
                             f"{self.shape}")

    # sizes ------------------------------------------------------------------
    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        """Elements per axis."""
        return tuple(int(x.size - 1) for x in self.axes)

    @property
    def node_shape(self) -> tuple[int, ...]:
        return tuple(int(x.size) for x in self.axes)

    @property
    def n_elements(self) -> int:
        return int(np.prod(self.shape))

    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.node_shape))

    @property
    def nodes_per_element(self) -> int:
        return 2 ** self.ndim

    @property
    def n_active(self) -> int:
        return int(self.active.sum())

    @property
    def axis_names(self) -> tuple[str, ...]:
        return AXIS_NAMES[:self.ndim]

    def element_centres(self) -> tuple[np.ndarray, ...]:
        """The element centre coordinates, one array of the element shape per axis (mm)."""
        return tuple(np.meshgrid(*[0.5 * (a[1:] + a[:-1]) for a in self.axes], indexing="ij"))

    def element_volumes(self) -> np.ndarray:
        """Element volumes (element shape; mm^3, 2D: mm^2)."""
        return np.prod(np.meshgrid(*self.spacing(), indexing="ij"), axis=0)

    def coordinate_arrays(self) -> dict[str, np.ndarray]:
        """The node coordinates per axis, as saved in each day's npz (mm)."""
        return {f"{n}_nodes": a for n, a in zip(self.axis_names, self.axes)}

    def vtk_cells(self) -> tuple[np.ndarray, str, np.ndarray]:
        """(points (n_nodes, 3) mm, the meshio cell type, the active elements' node lists
        in VTK order): the grid as ParaView reads it."""
        pts = self.node_coordinates()
        if self.ndim == 2:
            pts = np.concatenate([pts, np.zeros((pts.shape[0], 1))], axis=1)
            return pts, "quad", self.element_nodes()[self.active.ravel()][:, [0, 1, 3, 2]]
        order = [0, 1, 3, 2, 4, 5, 7, 6]  # lexicographic -> VTK_HEXAHEDRON
        return pts, "hexahedron", self.element_nodes()[self.active.ravel()][:, order]

    def spacing(self) -> tuple[np.ndarray, ...]:
        """Element sizes along each axis (one array per axis)."""
        return tuple(np.diff(x) for x in self.axes)

    # tables -----------------------------------------------------------------
    def element_nodes(self) -> np.ndarray:
        """(n_elements, 2**ndim) flat node indices in the local numbering (module docstring)."""
        if self._element_nodes is None:
            idx = np.indices(self.shape).reshape(self.ndim, -1)  # (ndim, ne), C order
            local = []
            for a in range(self.nodes_per_element):
                off = [(a >> d) & 1 for d in range(self.ndim)]
                local.append(np.ravel_multi_index(tuple(idx[d] + off[d] for d in range(self.ndim)),
                                                  self.node_shape))
            self._element_nodes = np.stack(local, axis=1).astype(np.int64)
        return self._element_nodes

    def node_coordinates(self) -> np.ndarray:
        """(n_nodes, ndim) coordinates of the nodes (mm)."""
        mesh = np.meshgrid(*self.axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def active_nodes(self) -> np.ndarray:
        """Bool (n_nodes,): nodes of at least one active element."""
        out = np.zeros(self.n_nodes, dtype=bool)
        out[self.element_nodes()[self.active.ravel()].ravel()] = True
        return out

    def boundary_nodes(self, axis: int, side: int) -> np.ndarray:
        """Bool (n_nodes,): nodes on the grid face ``axis`` = 0..ndim-1 at ``side`` 0 (low)
        or 1 (high), active ones only."""
        self._check_face(axis, side)
        mask = np.zeros(self.node_shape, dtype=bool)
        sl = [slice(None)] * self.ndim
        sl[axis] = 0 if side == 0 else -1
        mask[tuple(sl)] = True
        return mask.ravel() & self.active_nodes()

    def boundary_faces(self, axis: int, side: int) -> tuple[np.ndarray, np.ndarray]:
        """The active element faces on the grid face (``axis``, ``side``):
        :meth:`element_faces` of the active elements of the outermost layer."""
        self._check_face(axis, side)
        sl = [slice(None)] * self.ndim
        sl[axis] = 0 if side == 0 else -1
        sel = np.zeros(self.shape, dtype=bool)
        sel[tuple(sl)] = True
        return self.element_faces(sel & self.active, axis, side)

    def element_faces(self, elements: np.ndarray, axis: int, side: int
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(n_faces, 2**(ndim-1)) flat node indices of the (``axis``, ``side``) faces of
        the elements in the bool mask ``elements`` (element shape), and their areas (mm^2;
        2D: lengths)."""
        self._check_face(axis, side)
        elements = np.flatnonzero(np.asarray(elements, dtype=bool).ravel())
        local = [a for a in range(self.nodes_per_element) if ((a >> axis) & 1) == side]
        faces = self.element_nodes()[elements][:, local]
        sizes = self.spacing()
        idx = np.unravel_index(elements, self.shape)
        area = np.ones(elements.size)
        for d in range(self.ndim):
            if d != axis:
                area = area * sizes[d][idx[d]]
        return faces, area

    def _check_face(self, axis: int, side: int) -> None:
        if not 0 <= axis < self.ndim:
            raise ValueError(f"grid: axis {axis} of a {self.ndim}-D grid (allowed 0..{self.ndim - 1})")
        if side not in (0, 1):
            raise ValueError(f"grid: side {side} (allowed 0 = low, 1 = high)")
