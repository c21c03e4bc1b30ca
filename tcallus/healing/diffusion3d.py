r"""Progenitor-cell spreading on a 3D structured grid: dn/dt = D lap(n).

The 3D counterpart of :mod:`tcallus.healing.diffusion` (same units, same scheme): cell-
centred finite volumes on the voxels of a :class:`~tcallus.grids.structured.StructuredGrid`,
one value of ``n`` per element at its centre, six face conductances

    V_e dn_e/dt = D * sum_faces C_f (n_nb - n_e),   C_f = A_f / |x_c,nb - x_c,e|,

each shared by the two voxels it separates, so ``sum(n V)`` is conserved exactly (to
round-off) without a source. Faces to voxels outside ``domain`` (or outside the grid) are
no-flux; ``source`` voxels are held at ``n_max``. Explicit Euler substeps with
``dt_sub <= safety / (D max_e sum_f C_f / V_e)`` (the monotonicity bound; on a uniform
grid ``0.5 / (D (1/hx^2 + 1/hy^2 + 1/hz^2))``), all substeps of a call in one serial
kernel launch on the CPU (one flat-parallel launch per substep on GPUs), as in 2D.
"""
# No ``from __future__ import annotations``: Taichi 1.7 needs real annotations.
import math
from typing import Optional

import numpy as np
import taichi as ti

from tcallus.grids.structured import StructuredGrid
from tcallus.healing.diffusion import SAFETY, solver_options


def face_coefficients(grid: StructuredGrid, domain: np.ndarray):
    """Per-voxel face weights ``g[..., f] = C_f / V_e`` (1/mm^2; faces f = 2 d + s, axis
    d, side s = 0 low / 1 high) and the voxel volumes ``V_e`` (mm^3)."""
    dom = np.asarray(domain, dtype=bool)
    h = grid.spacing()
    centres = [0.5 * (a[1:] + a[:-1]) for a in grid.axes]
    H = np.meshgrid(*h, indexing="ij")
    vol = H[0] * H[1] * H[2]
    g = np.zeros(grid.shape + (6,))
    for d in range(3):
        dist = np.diff(centres[d])  # centre-to-centre distances along axis d
        shape = [1, 1, 1]
        shape[d] = dist.size
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[d] = slice(0, -1)
        hi[d] = slice(1, None)
        area = vol / H[d]  # the face area normal to axis d
        open_ = dom[tuple(lo)] & dom[tuple(hi)]
        c = area[tuple(lo)] / dist.reshape(shape) * open_  # the shared conductance
        g[tuple(hi) + (2 * d,)] = c / vol[tuple(hi)]
        g[tuple(lo) + (2 * d + 1,)] = c / vol[tuple(lo)]
    return g, vol


@ti.func
def _update(a: ti.template(), b: ti.template(), g: ti.template(), alpha: ti.f64,
            ny: ti.i32, nz: ti.i32, e: ti.i32):
    i = e // (ny * nz)
    j = (e // nz) % ny
    k = e % nz
    sz = 1
    sy = nz + 2
    sx = (ny + 2) * (nz + 2)
    m = (i + 1) * sx + (j + 1) * sy + k + 1
    c = a[m]
    b[m] = c + alpha * (g[0, e] * (a[m - sx] - c) + g[1, e] * (a[m + sx] - c)
                        + g[2, e] * (a[m - sy] - c) + g[3, e] * (a[m + sy] - c)
                        + g[4, e] * (a[m - sz] - c) + g[5, e] * (a[m + sz] - c))


@ti.kernel
def _substeps_fused(a: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    b: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    g: ti.types.ndarray(dtype=ti.f64, ndim=2),
                    alpha: ti.f64, n_sub: ti.i32, ny: ti.i32, nz: ti.i32):
    """``n_sub`` substeps a -> b -> a ... in one serial launch; the result is in ``a``
    for even ``n_sub``, in ``b`` for odd."""
    ti.loop_config(serialize=True)
    for s in range(n_sub):
        for e in range(g.shape[1]):
            if s % 2 == 0:
                _update(a, b, g, alpha, ny, nz, e)
            else:
                _update(b, a, g, alpha, ny, nz, e)


@ti.kernel
def _substep_parallel(a: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      b: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      g: ti.types.ndarray(dtype=ti.f64, ndim=2),
                      alpha: ti.f64, ny: ti.i32, nz: ti.i32):
    """One substep a -> b, flat parallel loop (GPUs)."""
    for e in range(g.shape[1]):
        _update(a, b, g, alpha, ny, nz, e)


class CellDiffusion3D:
    """Explicit finite-volume cell diffusion on a 3D grid (module docstring); the buffers
    are allocated once per grid, the kernels compile once for every shape."""

    def __init__(self, grid: StructuredGrid, domain, source, *, n_max: float = 1.0,
                 safety: float = SAFETY, loop: Optional[str] = None):
        if grid.ndim != 3:
            raise ValueError(f"CellDiffusion3D: a {grid.ndim}-D grid (3 needed; 2D: "
                             "tcallus.healing.diffusion.CellDiffusion)")
        loop = solver_options(n_max, safety, loop)
        self.grid, self.n_max, self.safety, self.loop = grid, float(n_max), float(safety), loop
        halo = tuple(n + 2 for n in grid.shape)
        self._g = ti.ndarray(ti.f64, (6, grid.n_elements))
        self._a = ti.ndarray(ti.f64, (int(np.prod(halo)),))
        self._b = ti.ndarray(ti.f64, (int(np.prod(halo)),))
        self._host = np.zeros(halo)  # the halo stays 0
        self.set_masks(domain, source)

    def _mask(self, m, name: str) -> np.ndarray:
        m = np.asarray(m, dtype=bool)
        if m.shape != self.grid.shape:
            raise ValueError(f"{name} mask shape {m.shape} != voxels {self.grid.shape}")
        return m & self.grid.active

    def set_masks(self, domain, source) -> None:
        """Replace the domain and source masks (no new kernels or buffers)."""
        self.source = self._mask(source, "source")
        self.domain = self._mask(domain, "domain") | self.source
        g, self.volumes = face_coefficients(self.grid, self.domain)
        self._gmax = float(face_coefficients(self.grid, self.grid.active)[0].sum(-1).max())
        g[self.source] = 0.0  # pinned at n_max
        self._g.from_numpy(np.ascontiguousarray(g.reshape(-1, 6).T))

    def stable_dt(self, D: float) -> float:
        """The largest explicit substep (days) for ``D`` (mm^2/day), times ``safety``."""
        if not (D >= 0.0 and math.isfinite(D)):
            raise ValueError(f"diffusion coefficient D={D} must be finite and >= 0 (mm^2/day)")
        return math.inf if D == 0.0 or self._gmax == 0.0 else self.safety / (D * self._gmax)

    def total(self, n: np.ndarray) -> float:
        """``sum(n V)`` over the domain (mm^3 x the unit of n)."""
        return float(np.sum(np.asarray(n)[self.domain] * self.volumes[self.domain]))

    def step(self, n: np.ndarray, D: float, dt: float) -> np.ndarray:
        """Advance ``n`` (voxel shape) by ``dt`` days in ``ceil(dt / stable_dt)`` equal
        substeps (any ``dt`` is stable); returns a new array, sources at ``n_max``."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt={dt} must be finite and >= 0 (days)")
        dts = self.stable_dt(D)
        n_sub = 0 if (dt == 0.0 or D == 0.0) else max(1, math.ceil(dt / dts - 1e-12))
        return self.advance_substeps(n, D, dt / n_sub if n_sub else 0.0, n_sub)

    def advance_substeps(self, n: np.ndarray, D: float, dt_sub: float, n_sub: int) -> np.ndarray:
        """Low level: ``n_sub`` substeps of ``dt_sub`` days, NO stability check."""
        n = np.asarray(n, dtype=float)
        if n.shape != self.grid.shape:
            raise ValueError(f"n shape {n.shape} != voxels {self.grid.shape}")
        inner = self._host[1:-1, 1:-1, 1:-1]
        inner[...] = n
        inner[self.source] = self.n_max
        if int(n_sub) <= 0:
            return inner.copy()
        flat = self._host.ravel()
        self._a.from_numpy(flat)
        self._b.from_numpy(flat)
        alpha = float(D) * float(dt_sub)
        _, ny, nz = self.grid.shape
        if self.loop == "fused":
            _substeps_fused(self._a, self._b, self._g, alpha, int(n_sub), ny, nz)
        else:
            for s in range(int(n_sub)):
                src, dst = (self._a, self._b) if s % 2 == 0 else (self._b, self._a)
                _substep_parallel(src, dst, self._g, alpha, ny, nz)
        out = self._a if int(n_sub) % 2 == 0 else self._b
        return out.to_numpy().reshape(self._host.shape)[1:-1, 1:-1, 1:-1].copy()
