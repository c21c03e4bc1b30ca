r"""Progenitor-cell spreading: dn/dt = D lap(n) (Lacroix & Prendergast 2002, eq. 3).

Units: lengths mm, time days, D mm^2/day (the paper's values:
:func:`tcallus.healing.cells.diffusion_coefficient`),
cell density ``n`` in any unit (normally ``n / n_max`` with ``n_max = 1``).

Discretisation
--------------
Cell-centred finite volumes on the :class:`~tcallus.grid.AxisymGrid`: one value
of ``n`` per element, located at the element centre ``(r_c, z_c)``. The
axisymmetric Laplacian ``(1/r) d/dr(r dn/dr) + d^2n/dz^2`` is written in
conservation form over each ring element (the common factor 2 pi cancels)::

    V_e dn_e/dt = D * sum_faces C_f (n_nb - n_e)
    V_e   = r_c hr hz                       (ring volume / 2 pi, mm^3)
    C_f   = r_face hz / (r_c,nb - r_c,e)    radial face at r_face (mm)
    C_f   = r_c hr / (z_c,nb - z_c,e)       axial face (mm)

Each face conductance ``C_f`` is shared by the two elements it separates, so
``sum(n * element_volumes())`` is conserved exactly (to round-off) when no
source is present. ``planar=True`` replaces ``r_face`` and ``r_c`` by 1
(Cartesian x-z strip, used for the paper's Fig. 3 1-D channel). The face at
``r = 0`` has zero area, so the axis needs no special treatment.

Boundaries: faces to elements outside ``domain`` (or outside the grid) are
no-flux. Elements of ``source`` are held at ``n = n_max`` (Dirichlet value at
the source element's *centre*: the cell-origin boundary layer); they belong to
the domain. Elements outside ``domain | source`` keep whatever value they have.

Time stepping: explicit Euler with ``g_e = sum_f C_f / V_e`` (1/mm^2)::

    n_e <- n_e + D dt_sub sum_f (C_f / V_e) (n_nb - n_e)

It is monotone (maximum principle, hence stable in max-norm) iff every
self-weight ``1 - D dt_sub g_e >= 0``, i.e. ``dt_sub <= 1 / (D max_e g_e)``.
For a uniform grid ``g_e = 2/hr^2 + 2/hz^2`` in both the planar and the
axisymmetric case (``r_{i-1/2} + r_{i+1/2} = 2 r_c``, and the axis element has
``g = 2/hr^2`` too), giving the classical ``0.5 / (D (1/hr^2 + 1/hz^2))``; on
graded grids the r-weighting changes ``g_e`` and :func:`stable_dt` uses the
exact value (a grid refined towards the axis has a smaller bound than the
planar formula gives: there the axis element keeps ``2/(hr d)`` while a planar
boundary element has ``1/(hr d)``). The bound is sharp for positivity (one step
of a unit spike at the element with the largest ``g_e`` goes negative just
above it) and, on uniform grids, for L2 stability up to a factor
``cos^2(pi/(2N))`` (Gershgorin on the symmetric form), so steps a few per cent
above it blow up (tested); on strongly graded grids it is conservative for L2.
"""
# No ``from __future__ import annotations``: Taichi 1.7 needs real (not string)
# annotations on kernels and ti.funcs.
import logging
import math
from typing import Optional

import numpy as np
import taichi as ti

from tcallus.grid import AxisymGrid

log = logging.getLogger(__name__)

#: Fraction of the monotonicity bound used by :func:`stable_dt`. At the bound
#: itself the self-weight ``1 - D dt g`` is 0 and the checkerboard mode has an
#: amplification factor of almost -1 (undamped oscillation); 0.9 keeps the
#: self-weight >= 0.1, damps that mode (|amplification| <= 0.8) and leaves
#: margin for round-off, at the cost of ~11 % more substeps.
SAFETY = 0.9

_LOOPS = ("fused", "parallel")


# --------------------------------------------------------------------------
# geometry (numpy, once per grid / mask)
# --------------------------------------------------------------------------
def face_coefficients(grid: AxisymGrid, domain: np.ndarray, planar: bool = False):
    """Per-element face weights ``g[i, j, f] = C_f / V_e`` (1/mm^2) and ``V_e``.

    Faces ``f``: 0 = r-, 1 = r+, 2 = z-, 3 = z+. A face is open only when
    both elements are in ``domain``; grid-boundary faces are closed.
    ``V_e`` is the ring volume divided by 2 pi (planar: ``hr hz``), mm^3.
    """
    dom = _mask(grid, domain, "domain")
    rn = grid.r_nodes
    hr, hz = grid.hr, grid.hz
    rc = 0.5 * (rn[:-1] + rn[1:])
    zc = 0.5 * (grid.z_nodes[:-1] + grid.z_nodes[1:])
    w_face = np.ones(rn.size) if planar else rn  # r at radial faces
    w_c = np.ones(rc.size) if planar else rc  # r at element centres
    vol = np.outer(w_c * hr, hz)
    c_r = np.outer(w_face[1:-1] / np.diff(rc), hz) * (dom[:-1, :] & dom[1:, :])
    c_z = np.outer(w_c * hr, 1.0 / np.diff(zc)) * (dom[:, :-1] & dom[:, 1:])
    g = np.zeros((grid.nr, grid.nz, 4))
    g[1:, :, 0] = c_r / vol[1:, :]
    g[:-1, :, 1] = c_r / vol[:-1, :]
    g[:, 1:, 2] = c_z / vol[:, 1:]
    g[:, :-1, 3] = c_z / vol[:, :-1]
    return g, vol


def stable_dt(grid: AxisymGrid, D: float, planar: bool = False, safety: float = SAFETY) -> float:
    """Largest explicit-Euler substep (days) for diffusion coefficient ``D`` (mm^2/day).

    ``safety / (D * max_e sum_f C_f/V_e)`` over all faces between active
    elements of ``grid`` (any sub-domain has smaller sums, so the bound holds
    for every domain mask). ``safety=1`` is the exact monotonicity bound; the
    default :data:`SAFETY` = 0.9. Returns ``inf`` for ``D == 0``.
    """
    if not (D >= 0.0 and math.isfinite(D)):
        raise ValueError(f"diffusion coefficient D={D} must be finite and >= 0 (mm^2/day)")
    if not 0.0 < safety <= 1.0:
        raise ValueError(f"safety={safety} must lie in (0, 1]")
    g, _ = face_coefficients(grid, grid.active, planar)
    gmax = float(g.sum(axis=-1).max())
    if D == 0.0 or gmax == 0.0:
        return math.inf
    return safety / (D * gmax)


def _mask(grid: AxisymGrid, m, name: str) -> np.ndarray:
    m = np.asarray(m, dtype=bool)
    if m.shape != (grid.nr, grid.nz):
        raise ValueError(f"{name} mask shape {m.shape} != elements {(grid.nr, grid.nz)}")
    return m & grid.active


# --------------------------------------------------------------------------
# kernels (module level: compiled once for every grid shape)
# --------------------------------------------------------------------------
# Layout: a state buffer is the flat (nr+2)*(nz+2) array of the element values
# with a one-element halo of zeros (row i+1, column j+1 holds element (i, j));
# g is (4, nr*nz), g[f, i*nz + j]. Closed faces, source elements and elements
# outside the domain have g = 0, so the update needs no branch and those
# elements keep their value. The flat 1-D form ran 1.5x faster than 3-D
# ndarray indexing on the CPU (16 vs 24 ms for 224 substeps on 100 x 150).
@ti.func
def _update(a: ti.template(), b: ti.template(), g: ti.template(),
            alpha: ti.f64, nz: ti.i32, i: ti.i32, j: ti.i32):
    m = nz + 2
    k = (i + 1) * m + j + 1
    e = i * nz + j
    c = a[k]
    b[k] = c + alpha * (g[0, e] * (a[k - m] - c) + g[1, e] * (a[k + m] - c)
                        + g[2, e] * (a[k - 1] - c) + g[3, e] * (a[k + 1] - c))


@ti.func
def _sweep_serial(a: ti.template(), b: ti.template(), g: ti.template(),
                  alpha: ti.f64, nr: ti.i32, nz: ti.i32):
    for i in range(nr):
        for j in range(nz):
            _update(a, b, g, alpha, nz, i, j)


@ti.kernel
def _substeps_fused(a: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    b: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    g: ti.types.ndarray(dtype=ti.f64, ndim=2),
                    alpha: ti.f64, n_sub: ti.i32, nr: ti.i32, nz: ti.i32):
    """``n_sub`` substeps a -> b -> a ... in one serial launch (fastest on CPU).

    The result is in ``a`` for even ``n_sub``, in ``b`` for odd.
    """
    ti.loop_config(serialize=True)
    for s in range(n_sub):
        if s % 2 == 0:
            _sweep_serial(a, b, g, alpha, nr, nz)
        else:
            _sweep_serial(b, a, g, alpha, nr, nz)


@ti.kernel
def _substep_parallel(a: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      b: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      g: ti.types.ndarray(dtype=ti.f64, ndim=2),
                      alpha: ti.f64, nr: ti.i32, nz: ti.i32):
    """One substep a -> b, flat parallel loop (for GPUs; one launch per substep)."""
    for e in range(nr * nz):
        _update(a, b, g, alpha, nz, e // nz, e % nz)


# --------------------------------------------------------------------------
# solver
# --------------------------------------------------------------------------
def solver_options(n_max: float, safety: float, loop: Optional[str]) -> str:
    """Check the options shared by the 2D and 3D diffusion solvers (Taichi initialised);
    returns the loop form (default: ``fused`` on the CPU, ``parallel`` on GPUs)."""
    from tcallus import runtime

    runtime.ensure_init()
    if not (n_max > 0 and math.isfinite(n_max)):
        raise ValueError(f"n_max={n_max} must be finite and > 0")
    if not 0.0 < safety <= 1.0:
        raise ValueError(f"safety={safety} must lie in (0, 1]")
    if loop is None:
        loop = "fused" if runtime.on_cpu() else "parallel"
    if loop not in _LOOPS:
        raise ValueError(f"loop={loop!r}; allowed: {', '.join(_LOOPS)}")
    return loop


class CellDiffusion:
    """Explicit finite-volume cell diffusion on one grid (see module docstring).

    Build once per grid (after :func:`tcallus.runtime.init`); the coefficient
    and state ndarrays are allocated here and reused by every :meth:`step`.
    The kernels are module-level functions of ndarray arguments (not methods
    of a ``ti.data_oriented`` class), so one compilation serves every
    instance and grid shape.

    Parameters
    ----------
    grid : the axisymmetric grid (mm).
    domain : bool (nr, nz), elements where cells can live (callus, marrow).
    source : bool (nr, nz), elements held at ``n_max`` (cell origin layer).
    n_max : maximum cell density (same unit as ``n``; default 1).
    planar : drop the r-weighting (Cartesian strip).
    safety : fraction of the stability bound used for substeps.
    loop : ``"fused"`` (all substeps in one serial kernel launch; default on
        CPU) or ``"parallel"`` (one flat-parallel launch per substep; default
        on GPUs).
    """

    def __init__(self, grid: AxisymGrid, domain, source, *, n_max: float = 1.0,
                 planar: bool = False, safety: float = SAFETY, loop: Optional[str] = None):
        loop = solver_options(n_max, safety, loop)
        self.grid = grid
        self.n_max = float(n_max)
        self.planar = bool(planar)
        self.safety = float(safety)
        self.loop = loop
        self._g = ti.ndarray(ti.f64, (4, grid.n_elements))
        self._a = ti.ndarray(ti.f64, ((grid.nr + 2) * (grid.nz + 2),))
        self._b = ti.ndarray(ti.f64, ((grid.nr + 2) * (grid.nz + 2),))
        self._host = np.zeros((grid.nr + 2, grid.nz + 2))  # halo stays 0
        self._dt_stable = {}
        self.set_masks(domain, source)

    # masks ---------------------------------------------------------------
    def set_masks(self, domain, source) -> None:
        """Replace the domain and source masks (no new kernels or buffers)."""
        self.source = _mask(self.grid, source, "source")
        self.domain = _mask(self.grid, domain, "domain") | self.source
        g, self.volumes = face_coefficients(self.grid, self.domain, self.planar)
        g[self.source] = 0.0  # pinned at n_max
        self._g.from_numpy(np.ascontiguousarray(g.reshape(-1, 4).T))

    def stable_dt(self, D: float) -> float:
        """:func:`stable_dt` for this grid (days), cached per ``D``."""
        if D not in self._dt_stable:
            self._dt_stable[D] = stable_dt(self.grid, D, self.planar, self.safety)
        return self._dt_stable[D]

    def total(self, n: np.ndarray) -> float:
        """``sum(n * V)`` over the domain, V = ring volume / 2 pi (planar: area)."""
        return float(np.sum(np.asarray(n)[self.domain] * self.volumes[self.domain]))

    # time stepping -------------------------------------------------------
    def step(self, n: np.ndarray, D: float, dt: float) -> np.ndarray:
        """Advance ``n`` (nr, nz) by ``dt`` days with ``D`` (mm^2/day); returns a new array.

        Uses ``ceil(dt / stable_dt)`` equal substeps, so any ``dt`` is stable.
        Source elements are set to ``n_max`` first; the input is not modified.
        """
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt={dt} must be finite and >= 0 (days)")
        dts = self.stable_dt(D)
        n_sub = 0 if (dt == 0.0 or D == 0.0) else max(1, math.ceil(dt / dts - 1e-12))
        dt_sub = dt / n_sub if n_sub else 0.0
        log.debug("cell diffusion: dt=%g d, D=%g mm^2/d, %d substeps of %.4g d (bound %.4g d)",
                  dt, D, n_sub, dt_sub, dts)
        return self.advance_substeps(n, D, dt_sub, n_sub)

    def advance_substeps(self, n: np.ndarray, D: float, dt_sub: float, n_sub: int) -> np.ndarray:
        """Low level: ``n_sub`` explicit Euler substeps of ``dt_sub`` days, NO stability check.

        Use :meth:`step`; this exists to test the stability bound.
        """
        n = np.asarray(n, dtype=float)
        if n.shape != (self.grid.nr, self.grid.nz):
            raise ValueError(f"n shape {n.shape} != elements {(self.grid.nr, self.grid.nz)}")
        if not (D >= 0.0 and math.isfinite(D)):
            raise ValueError(f"diffusion coefficient D={D} must be finite and >= 0 (mm^2/day)")
        n_sub = int(n_sub)
        if n_sub < 0:
            raise ValueError(f"n_sub={n_sub} must be >= 0")
        host = self._host
        inner = host[1:-1, 1:-1]
        inner[...] = n
        inner[self.source] = self.n_max
        if n_sub == 0:
            return inner.copy()
        flat = host.ravel()
        self._a.from_numpy(flat)
        self._b.from_numpy(flat)
        alpha = float(D) * float(dt_sub)
        nr, nz = self.grid.nr, self.grid.nz
        if self.loop == "fused":
            _substeps_fused(self._a, self._b, self._g, alpha, n_sub, nr, nz)
        else:
            for s in range(n_sub):
                if s % 2 == 0:
                    _substep_parallel(self._a, self._b, self._g, alpha, nr, nz)
                else:
                    _substep_parallel(self._b, self._a, self._g, alpha, nr, nz)
        out = self._a if n_sub % 2 == 0 else self._b
        return out.to_numpy().reshape(nr + 2, nz + 2)[1:-1, 1:-1].copy()
