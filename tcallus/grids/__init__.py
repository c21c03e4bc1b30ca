"""Grids of the engine: :class:`~tcallus.grids.structured.StructuredGrid` (rectilinear,
2 or 3 dimensions, element mask). The axisymmetric (r, z) grid of the paper's model,
:class:`tcallus.grid.AxisymGrid`, is the 2D grid of the current model; a second grid
type (e.g. an unstructured or octree one) goes here next to it."""
from .structured import StructuredGrid

__all__ = ["StructuredGrid"]
