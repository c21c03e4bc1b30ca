r"""Reaction-diffusion kernels of the cell models: proliferation (paper eq. 4) and lineages.

Units: lengths mm, time days, diffusion coefficients mm^2/day, rates 1/day;
cell densities in the unit of ``n_max``, growth factor in the unit of its
configured reference concentration (``cells.growth_factor``).

Proliferation (:class:`ProliferationSolver`), per element of the cell domain::

    dn/dt = D lap(n) + s(c) n (1 - n/n_max) - k n          (eq. 4, logistic mitosis)
    dc/dt = D_c lap(c) - d c + p n/n_max                   (growth factor)
    s(c)  = s_0 + s_1 c / (K + c)

Lineages (:class:`LineageSolver`): MSCs ``m`` migrate; fibroblasts,
chondrocytes and osteoblasts ``n_L`` do not; all share the density limit
``N = m + sum n_L <= n_max``. MSCs migrate only into free space (the mean-field
limit of a random walk with volume exclusion, Simpson et al. 2009, where the
immobile differentiated cells ``F = sum n_L`` are obstacles)::

    dm/dt   = D div[(1 - F/n_max) grad m + (m/n_max) grad F]
              + s_m m (1 - N/n_max) - k_m m - delta m
    dn_L/dt = s_L n_L (1 - N/n_max) - (k_L + k_x [target is another lineage]) n_L
              + delta m [L = target lineage]

Discretisation: the finite-volume diffusion of :mod:`tcallus.healing.diffusion`
(same face weights and explicit-Euler update ``_update``, no flux into cortex
or void, origin elements held at their value), and the reaction by operator
splitting (Lie: diffusion, then reaction over the same substep):

* proliferation: the cell reaction by its exact solution for the substep's
  ``s`` (growth factor at the substep's start), the logistic with death::

      r = s - k,  n(t+dt) = n E / (1 + (s/n_max) n phi),  E = e^{r dt},
      phi = (E - 1)/r  (= dt for r = 0)

  and the growth factor's linear reaction exactly, ``c <- c e^{-d dt} + P
  (1 - e^{-d dt})/d``, with its production ``P = p n/n_max`` of the cells at
  the substep's end. With ``s = k = 0`` the cell update is ``n * 1 / 1`` and
  the substeps are those of :class:`~tcallus.healing.diffusion.CellDiffusion`:
  the result equals the diffusion model's bit for bit (tested). The growth
  factor is sub-cycled within each cell substep when its own bound (its
  diffusion, and ``d dt <= reaction_step``) is tighter.
* lineages: the migration flux across a face between elements a and b is
  ``D g_ab [m_a (1 - N_b/n_max) - m_b (1 - N_a/n_max)]`` (hops into free room only),
  ``= D g_ab [(m_a - m_b) - (m_a F_b - m_b F_a)/n_max]`` with ``F`` the differentiated
  cells at the substep's start: antisymmetric (cells are conserved), the diffusion
  model's update bit for bit where ``F = 0``, and, under the diffusion bound
  ``dt D sum g <= 1``, it keeps ``0 <= m`` and ``N <= n_max`` (inflow into b is at most
  ``(1 - N_b/n_max)`` times a convex weight of the neighbours' ``m <= n_max``).
  Forward Euler of the reaction (positivity needs ``dt (k + delta) <= 1``; the
  substep bound below gives ``<= reaction_step``; the logistic division keeps
  ``N <= n_max`` for ``dt s <= 1``), so that the divisions, deaths and
  differentiations of each substep are explicit sums: the kernel accumulates them,
  with the inflow from the origin, for the cell number balance (tested to round-off).

Substep bound: ``dt_sub <= min(stable_dt(D), reaction_step / rate_max)``,
``rate_max`` the largest per-cell rate (proliferation: ``max s + k``; lineages:
``max(s_L + k_L + k_x)`` and ``s_m + k_m + delta``). The diffusion bound makes the
scheme monotone (:func:`tcallus.healing.diffusion.stable_dt`); the reaction
bound limits the splitting error (Lie splitting: first order in dt, observed
in :mod:`tcallus.verify.cells`) and, for lineages, keeps densities positive.
"""
# No ``from __future__ import annotations``: Taichi kernels need real annotations.
import math
from typing import Optional

import numpy as np
import taichi as ti

from tcallus.grid import AxisymGrid

from .diffusion import SAFETY, _mask, _substep_parallel, _update, face_coefficients, stable_dt

_LOOPS = ("fused", "parallel")
#: default largest (rate x substep) of the reaction: 0.1 keeps the Lie-splitting
#: error per day ~5 % of a rate's effect and forward Euler (lineages) positive
REACTION_STEP = 0.1


def n_substeps(dt: float, dt_diffusion: float, rate: float, reaction_step: float) -> int:
    """Equal substeps for ``dt`` days: the diffusion bound and ``rate * dt_sub <= reaction_step``.

    With ``rate == 0`` this is ``CellDiffusion.step``'s count (same expression).
    """
    if dt == 0.0:
        return 0
    n = 0 if not math.isfinite(dt_diffusion) else max(1, math.ceil(dt / dt_diffusion - 1e-12))
    if rate > 0.0:
        n = max(n, math.ceil(dt * rate / reaction_step - 1e-12))
    return int(n)


def growth_substeps(dt: float, dt_cells: float, rate: float, dt_factor: float, decay: float,
                    production: float, D_c: float, reaction_step: float) -> tuple[int, int]:
    """(cell substeps, growth-factor substeps per cell substep) of the proliferation model.

    ``dt_cells``/``dt_factor``: the diffusion bounds (days) of cells and growth
    factor; ``rate``: s_max + k (1/day). Shared with the preflight.
    """
    changes = D_c > 0 or decay > 0 or production > 0
    n_sub = n_substeps(dt, dt_cells, rate, reaction_step)
    if n_sub == 0 and changes and dt > 0:
        n_sub = 1
    if n_sub == 0:
        return 0, 0
    m_sub = n_substeps(dt / n_sub, dt_factor, decay, reaction_step)
    if changes:
        m_sub = max(m_sub, 1)
    return n_sub, m_sub


# --------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------
@ti.func
def _expm1_over(x: ti.f64, r: ti.f64, dt: ti.f64) -> ti.f64:
    """(e^x - 1) / r with x = r dt, accurate for small |x|; dt for x == 0."""
    out = dt
    if x != 0.0:
        em1 = ti.exp(x) - 1.0
        if ti.abs(x) < 0.5:
            t = ti.tanh(0.5 * x)
            em1 = 2.0 * t / (1.0 - t)
        out = em1 / r
    return out


@ti.func
def _logistic(n: ti.f64, s: ti.f64, k: ti.f64, n_max: ti.f64, dt: ti.f64) -> ti.f64:
    """Exact solution after dt of dn/dt = s n (1 - n/n_max) - k n (n >= 0)."""
    r = s - k
    E = ti.exp(r * dt)
    phi = _expm1_over(r * dt, r, dt)
    return n * E / (1.0 + (s / n_max) * n * phi)


@ti.func
def _react_cells(na: ti.template(), nb: ti.template(), ca: ti.template(), react: ti.template(),
                 s0: ti.f64, s1: ti.f64, K: ti.f64, kd: ti.f64, n_max: ti.f64, dt: ti.f64,
                 nz: ti.i32, e: ti.i32):
    m = nz + 2
    k = (e // nz + 1) * m + e % nz + 1
    v = nb[k]
    if react[e] != 0:
        c = ti.max(ca[k], 0.0)
        v = _logistic(v, s0 + s1 * c / (K + c), kd, n_max, dt)
    na[k] = v


@ti.func
def _react_factor(ca: ti.template(), cb: ti.template(), na: ti.template(), prod: ti.template(),
                  Ed: ti.f64, phid: ti.f64, inv_nmax: ti.f64, nz: ti.i32, e: ti.i32):
    m = nz + 2
    k = (e // nz + 1) * m + e % nz + 1
    ca[k] = cb[k] * Ed + prod[e] * na[k] * inv_nmax * phid


@ti.kernel
def _prolif_fused(na: ti.types.ndarray(dtype=ti.f64, ndim=1),
                  nb: ti.types.ndarray(dtype=ti.f64, ndim=1),
                  ca: ti.types.ndarray(dtype=ti.f64, ndim=1),
                  cb: ti.types.ndarray(dtype=ti.f64, ndim=1),
                  gn: ti.types.ndarray(dtype=ti.f64, ndim=2),
                  gc: ti.types.ndarray(dtype=ti.f64, ndim=2),
                  react: ti.types.ndarray(dtype=ti.i32, ndim=1),
                  prod: ti.types.ndarray(dtype=ti.f64, ndim=1),
                  alpha_n: ti.f64, alpha_c: ti.f64, dt: ti.f64, s0: ti.f64, s1: ti.f64,
                  K: ti.f64, kd: ti.f64, n_max: ti.f64, Ed: ti.f64, phid: ti.f64,
                  n_sub: ti.i32, m_sub: ti.i32, nr: ti.i32, nz: ti.i32):
    """``n_sub`` cell substeps (each with ``m_sub`` growth-factor substeps), serial.

    Results in ``na`` and ``ca``.
    """
    ti.loop_config(serialize=True)
    for s in range(n_sub):
        for i in range(nr):
            for j in range(nz):
                _update(na, nb, gn, alpha_n, nz, i, j)
        for e in range(nr * nz):
            _react_cells(na, nb, ca, react, s0, s1, K, kd, n_max, dt, nz, e)
        for q in range(m_sub):
            for i in range(nr):
                for j in range(nz):
                    _update(ca, cb, gc, alpha_c, nz, i, j)
            for e in range(nr * nz):
                _react_factor(ca, cb, na, prod, Ed, phid, 1.0 / n_max, nz, e)


@ti.kernel
def _react_cells_parallel(na: ti.types.ndarray(dtype=ti.f64, ndim=1),
                          nb: ti.types.ndarray(dtype=ti.f64, ndim=1),
                          ca: ti.types.ndarray(dtype=ti.f64, ndim=1),
                          react: ti.types.ndarray(dtype=ti.i32, ndim=1),
                          s0: ti.f64, s1: ti.f64, K: ti.f64, kd: ti.f64, n_max: ti.f64,
                          dt: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _react_cells(na, nb, ca, react, s0, s1, K, kd, n_max, dt, nz, e)


@ti.kernel
def _react_factor_parallel(ca: ti.types.ndarray(dtype=ti.f64, ndim=1),
                           cb: ti.types.ndarray(dtype=ti.f64, ndim=1),
                           na: ti.types.ndarray(dtype=ti.f64, ndim=1),
                           prod: ti.types.ndarray(dtype=ti.f64, ndim=1),
                           Ed: ti.f64, phid: ti.f64, inv_nmax: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _react_factor(ca, cb, na, prod, Ed, phid, inv_nmax, nz, e)


# lineages ------------------------------------------------------------------
@ti.func
def _lin_pin(ma: ti.template(), f: ti.template(), src: ti.template(), vol: ti.template(),
             tot: ti.template(), n_max: ti.f64, nz: ti.i32, e: ti.i32):
    """Origin elements: MSCs topped up to n_max minus the differentiated cells there."""
    m = nz + 2
    k = (e // nz + 1) * m + e % nz + 1
    if src[k] != 0:
        new = ti.max(n_max - (f[0, e] + f[1, e] + f[2, e]), 0.0)
        tot[0] += vol[e] * (new - ma[k])
        ma[k] = new


@ti.func
def _lin_occupied(f: ti.template(), occ: ti.template(), inv_nmax: ti.f64, nz: ti.i32,
                  e: ti.i32):
    """Differentiated cells of element e in the unit of n_max, into the halo array occ."""
    m = nz + 2
    k = (e // nz + 1) * m + e % nz + 1
    occ[k] = (f[0, e] + f[1, e] + f[2, e]) * inv_nmax


@ti.func
def _hop(a: ti.template(), occ: ti.template(), k: ti.i32, n: ti.i32) -> ti.f64:
    """Net MSC hops from neighbour n into k per unit face weight (volume exclusion)."""
    return (a[n] - a[k]) - (a[n] * occ[k] - a[k] * occ[n])


@ti.func
def _lin_flux(ma: ti.template(), g: ti.template(), src: ti.template(), occ: ti.template(),
              vol: ti.template(), tot: ti.template(), alpha: ti.f64, nz: ti.i32, e: ti.i32):
    """Inflow by migration from origin elements into element e over the substep."""
    m = nz + 2
    k = (e // nz + 1) * m + e % nz + 1
    if src[k] == 0:
        acc = 0.0
        if src[k - m] != 0:
            acc += g[0, e] * _hop(ma, occ, k, k - m)
        if src[k + m] != 0:
            acc += g[1, e] * _hop(ma, occ, k, k + m)
        if src[k - 1] != 0:
            acc += g[2, e] * _hop(ma, occ, k, k - 1)
        if src[k + 1] != 0:
            acc += g[3, e] * _hop(ma, occ, k, k + 1)
        tot[1] += vol[e] * alpha * acc


@ti.func
def _lin_migrate(a: ti.template(), b: ti.template(), g: ti.template(), occ: ti.template(),
                 alpha: ti.f64, nz: ti.i32, i: ti.i32, j: ti.i32):
    """One explicit migration substep of element (i, j), a -> b (volume exclusion)."""
    m = nz + 2
    k = (i + 1) * m + j + 1
    e = i * nz + j
    b[k] = a[k] + alpha * (g[0, e] * _hop(a, occ, k, k - m) + g[1, e] * _hop(a, occ, k, k + m)
                           + g[2, e] * _hop(a, occ, k, k - 1) + g[3, e] * _hop(a, occ, k, k + 1))


@ti.func
def _lin_react(ma: ti.template(), mb: ti.template(), f: ti.template(), target: ti.template(),
               react: ti.template(), rates: ti.template(), vol: ti.template(),
               tot: ti.template(), n_max: ti.f64, dt: ti.f64, nz: ti.i32, e: ti.i32):
    """Forward Euler of the lineage reactions; accumulates divisions and deaths.

    rates: [s_m, k_m, delta, s_f, k_f, s_c, k_c, s_b, k_b, k_x] (1/day); k_x: extra death
    of a lineage where the rule names another lineage (target > 0 and not L).
    """
    m = nz + 2
    k = (e // nz + 1) * m + e % nz + 1
    v = mb[k]
    if react[e] != 0:
        N = v + f[0, e] + f[1, e] + f[2, e]
        room = 1.0 - N / n_max
        div = dt * rates[0] * v * room
        die = dt * rates[1] * v
        dif = 0.0
        t = target[e]
        if t > 0:
            dif = dt * rates[2] * v
        for L in ti.static(range(3)):
            x = f[L, e]
            dL = dt * rates[3 + 2 * L] * x * room
            kL = dt * rates[4 + 2 * L] * x
            if t > 0 and t != L + 1:
                kL += dt * rates[9] * x
            gain = 0.0
            if t == L + 1:
                gain = dif
            f[L, e] = x + dL - kL + gain
            div += dL
            die += kL
        v = v + dt * rates[0] * v * room - dt * rates[1] * v - dif
        tot[2] += vol[e] * div
        tot[3] += vol[e] * die
    ma[k] = v


@ti.kernel
def _lin_fused(ma: ti.types.ndarray(dtype=ti.f64, ndim=1),
               mb: ti.types.ndarray(dtype=ti.f64, ndim=1),
               f: ti.types.ndarray(dtype=ti.f64, ndim=2),
               g: ti.types.ndarray(dtype=ti.f64, ndim=2),
               src: ti.types.ndarray(dtype=ti.i32, ndim=1),
               target: ti.types.ndarray(dtype=ti.i32, ndim=1),
               react: ti.types.ndarray(dtype=ti.i32, ndim=1),
               rates: ti.types.ndarray(dtype=ti.f64, ndim=1),
               vol: ti.types.ndarray(dtype=ti.f64, ndim=1),
               tot: ti.types.ndarray(dtype=ti.f64, ndim=1),
               occ: ti.types.ndarray(dtype=ti.f64, ndim=1),
               alpha: ti.f64, dt: ti.f64, n_max: ti.f64, n_sub: ti.i32, nr: ti.i32,
               nz: ti.i32):
    """``n_sub`` lineage substeps, serial; then the origin topped up once more.

    tot: [pinned inflow, migration inflow from the origin, divisions, deaths]
    (mm^3 x density); occ: halo scratch of the differentiated cells (unit n_max).
    """
    ti.loop_config(serialize=True)
    for s in range(n_sub + 1):
        for e in range(nr * nz):
            _lin_pin(ma, f, src, vol, tot, n_max, nz, e)
        if s < n_sub:
            for e in range(nr * nz):
                _lin_occupied(f, occ, 1.0 / n_max, nz, e)
            for e in range(nr * nz):
                _lin_flux(ma, g, src, occ, vol, tot, alpha, nz, e)
            for i in range(nr):
                for j in range(nz):
                    _lin_migrate(ma, mb, g, occ, alpha, nz, i, j)
            for e in range(nr * nz):
                _lin_react(ma, mb, f, target, react, rates, vol, tot, n_max, dt, nz, e)


@ti.kernel
def _lin_pin_parallel(ma: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      f: ti.types.ndarray(dtype=ti.f64, ndim=2),
                      src: ti.types.ndarray(dtype=ti.i32, ndim=1),
                      vol: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      tot: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      n_max: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _lin_pin(ma, f, src, vol, tot, n_max, nz, e)


@ti.kernel
def _lin_occupied_parallel(f: ti.types.ndarray(dtype=ti.f64, ndim=2),
                           occ: ti.types.ndarray(dtype=ti.f64, ndim=1),
                           n_max: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _lin_occupied(f, occ, 1.0 / n_max, nz, e)


@ti.kernel
def _lin_flux_parallel(ma: ti.types.ndarray(dtype=ti.f64, ndim=1),
                       g: ti.types.ndarray(dtype=ti.f64, ndim=2),
                       src: ti.types.ndarray(dtype=ti.i32, ndim=1),
                       occ: ti.types.ndarray(dtype=ti.f64, ndim=1),
                       vol: ti.types.ndarray(dtype=ti.f64, ndim=1),
                       tot: ti.types.ndarray(dtype=ti.f64, ndim=1),
                       alpha: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _lin_flux(ma, g, src, occ, vol, tot, alpha, nz, e)


@ti.kernel
def _lin_migrate_parallel(ma: ti.types.ndarray(dtype=ti.f64, ndim=1),
                          mb: ti.types.ndarray(dtype=ti.f64, ndim=1),
                          g: ti.types.ndarray(dtype=ti.f64, ndim=2),
                          occ: ti.types.ndarray(dtype=ti.f64, ndim=1),
                          alpha: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _lin_migrate(ma, mb, g, occ, alpha, nz, e // nz, e % nz)


@ti.kernel
def _lin_react_parallel(ma: ti.types.ndarray(dtype=ti.f64, ndim=1),
                        mb: ti.types.ndarray(dtype=ti.f64, ndim=1),
                        f: ti.types.ndarray(dtype=ti.f64, ndim=2),
                        target: ti.types.ndarray(dtype=ti.i32, ndim=1),
                        react: ti.types.ndarray(dtype=ti.i32, ndim=1),
                        rates: ti.types.ndarray(dtype=ti.f64, ndim=1),
                        vol: ti.types.ndarray(dtype=ti.f64, ndim=1),
                        tot: ti.types.ndarray(dtype=ti.f64, ndim=1),
                        n_max: ti.f64, dt: ti.f64, nr: ti.i32, nz: ti.i32):
    for e in range(nr * nz):
        _lin_react(ma, mb, f, target, react, rates, vol, tot, n_max, dt, nz, e)


# --------------------------------------------------------------------------
# solvers
# --------------------------------------------------------------------------
class _Base:
    """Buffers, masks and face weights shared by the two solvers (one grid)."""

    def __init__(self, grid: AxisymGrid, *, n_max: float, planar: bool, safety: float,
                 loop: Optional[str], reaction_step: float):
        from tcallus import runtime

        runtime.ensure_init()
        if not (n_max > 0 and math.isfinite(n_max)):
            raise ValueError(f"n_max={n_max} must be finite and > 0")
        if not 0.0 < safety <= 1.0:
            raise ValueError(f"safety={safety} must lie in (0, 1]")
        if not (0.0 < reaction_step <= 1.0):
            raise ValueError(f"reaction_step={reaction_step} must lie in (0, 1]")
        if loop is None:
            loop = "fused" if runtime.on_cpu() else "parallel"
        if loop not in _LOOPS:
            raise ValueError(f"loop={loop!r}; allowed: {', '.join(_LOOPS)}")
        self.grid, self.n_max, self.planar = grid, float(n_max), bool(planar)
        self.safety, self.loop, self.reaction_step = float(safety), loop, float(reaction_step)
        self.halo_size = (grid.nr + 2) * (grid.nz + 2)
        self._dt_cache = {}

    def _halo(self, a: np.ndarray) -> np.ndarray:
        h = np.zeros((self.grid.nr + 2, self.grid.nz + 2))
        h[1:-1, 1:-1] = a
        return h.ravel()

    def _inner(self, buf) -> np.ndarray:
        nr, nz = self.grid.nr, self.grid.nz
        return buf.to_numpy().reshape(nr + 2, nz + 2)[1:-1, 1:-1].copy()

    def _weights(self, domain, source):
        g, vol = face_coefficients(self.grid, domain, self.planar)
        g[source] = 0.0
        return np.ascontiguousarray(g.reshape(-1, 4).T), vol

    def stable_dt(self, D: float) -> float:
        if D not in self._dt_cache:
            self._dt_cache[D] = stable_dt(self.grid, D, self.planar, self.safety)
        return self._dt_cache[D]

    def _check(self, a, name):
        a = np.asarray(a, dtype=float)
        if a.shape != (self.grid.nr, self.grid.nz):
            raise ValueError(f"{name} shape {a.shape} != elements {(self.grid.nr, self.grid.nz)}")
        return a


class ProliferationSolver(_Base):
    """Cells with logistic mitosis and death, and a growth factor (see module docstring).

    ``domain``: elements where cells and growth factor live; ``source``: the
    origin, cells held at ``n_max`` (an empty mask: no origin). Rates per day,
    diffusion coefficients mm^2/day.
    """

    def __init__(self, grid: AxisymGrid, domain, source, *, n_max: float = 1.0,
                 planar: bool = False, safety: float = SAFETY, loop: Optional[str] = None,
                 reaction_step: float = REACTION_STEP):
        super().__init__(grid, n_max=n_max, planar=planar, safety=safety, loop=loop,
                         reaction_step=reaction_step)
        self._gn = ti.ndarray(ti.f64, (4, grid.n_elements))
        self._gc = ti.ndarray(ti.f64, (4, grid.n_elements))
        self._react = ti.ndarray(ti.i32, (grid.n_elements,))
        self._prod = ti.ndarray(ti.f64, (grid.n_elements,))
        self._bufs = [ti.ndarray(ti.f64, (self.halo_size,)) for _ in range(4)]
        self.set_masks(domain, source)

    def set_masks(self, domain, source) -> None:
        """Replace the domain and origin masks (no new kernels or buffers)."""
        self.source = _mask(self.grid, source, "source")
        self.domain = _mask(self.grid, domain, "domain") | self.source
        gn, self.volumes = self._weights(self.domain, self.source)
        gc, _ = self._weights(self.domain, np.zeros_like(self.source))
        self._gn.from_numpy(gn)
        self._gc.from_numpy(gc)
        self._react.from_numpy((self.domain & ~self.source).ravel().astype(np.int32))

    def total(self, n) -> float:
        return float(np.sum(np.asarray(n)[self.domain] * self.volumes[self.domain]))

    def substeps(self, dt: float, D: float, s_max: float, k: float, D_c: float,
                 decay: float, production: float = 0.0) -> tuple[int, int]:
        """(cell substeps, growth-factor substeps per cell substep) for ``dt`` days.

        The growth factor takes at least one substep per cell substep whenever it
        changes (D_c, decay or production > 0).
        """
        return growth_substeps(dt, self.stable_dt(D), s_max + k, self.stable_dt(D_c), decay,
                               production, D_c, self.reaction_step)

    def step(self, n, c, dt: float, *, D: float, s0: float, s1: float, K: float, k: float,
             D_c: float, decay: float, production: float):
        """Advance cells ``n`` and growth factor ``c`` by ``dt`` days; returns new (n, c)."""
        n, c = self._check(n, "n"), self._check(c, "c")
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt={dt} must be finite and >= 0 (days)")
        for name, v in (("D", D), ("s0", s0), ("s1", s1), ("k", k), ("D_c", D_c),
                        ("decay", decay), ("production", production)):
            if not (v >= 0.0 and math.isfinite(v)):
                raise ValueError(f"{name}={v} must be finite and >= 0")
        if not (K > 0 and math.isfinite(K)):
            raise ValueError(f"K={K} must be finite and > 0")
        n_sub, m_sub = self.substeps(dt, D, s0 + s1, k, D_c, decay, production)
        hn = self._halo(n)
        hn.reshape(self.grid.nr + 2, -1)[1:-1, 1:-1][self.source] = self.n_max
        if n_sub == 0:
            return hn.reshape(self.grid.nr + 2, -1)[1:-1, 1:-1].copy(), c.copy()
        hc = self._halo(c)
        na, nb, ca, cb = self._bufs
        na.from_numpy(hn)
        nb.from_numpy(hn)
        ca.from_numpy(hc)
        cb.from_numpy(hc)
        self._prod.from_numpy(np.where(self.domain, float(production), 0.0).ravel())
        dt_sub = dt / n_sub
        dt_c = dt_sub / m_sub if m_sub else 0.0
        Ed = math.exp(-decay * dt_c)
        phid = dt_c if decay == 0 else -math.expm1(-decay * dt_c) / decay
        alpha_n = float(D) * dt_sub
        alpha_c = float(D_c) * dt_c
        nr, nz = self.grid.nr, self.grid.nz
        if self.loop == "fused":
            _prolif_fused(na, nb, ca, cb, self._gn, self._gc, self._react, self._prod, alpha_n,
                          alpha_c, dt_sub, s0, s1, K, k, self.n_max, Ed, phid, n_sub, m_sub, nr, nz)
        else:
            for _ in range(n_sub):
                _substep_parallel(na, nb, self._gn, alpha_n, nr, nz)
                _react_cells_parallel(na, nb, ca, self._react, s0, s1, K, k, self.n_max, dt_sub,
                                      nr, nz)
                for _q in range(m_sub):
                    _substep_parallel(ca, cb, self._gc, alpha_c, nr, nz)
                    _react_factor_parallel(ca, cb, na, self._prod, Ed, phid, 1.0 / self.n_max,
                                           nr, nz)
        return self._inner(na), self._inner(ca)


class LineageSolver(_Base):
    """MSCs (diffusing) and three differentiated lineages (see module docstring).

    ``step`` returns the new densities and the day's balance terms
    (:attr:`last_balance`: volume integrals, ring volume / 2 pi in mm^3 times
    density): ``pinned`` (MSCs added at the origin), ``origin_flux`` (diffused
    from the origin into the rest), ``divisions``, ``deaths``.
    """

    def __init__(self, grid: AxisymGrid, domain, source, *, n_max: float = 1.0,
                 planar: bool = False, safety: float = SAFETY, loop: Optional[str] = None,
                 reaction_step: float = REACTION_STEP):
        super().__init__(grid, n_max=n_max, planar=planar, safety=safety, loop=loop,
                         reaction_step=reaction_step)
        ne = grid.n_elements
        self._g = ti.ndarray(ti.f64, (4, ne))
        self._src = ti.ndarray(ti.i32, (self.halo_size,))
        self._react = ti.ndarray(ti.i32, (ne,))
        self._target = ti.ndarray(ti.i32, (ne,))
        self._vol = ti.ndarray(ti.f64, (ne,))
        self._rates = ti.ndarray(ti.f64, (10,))
        self._tot = ti.ndarray(ti.f64, (4,))
        self._f = ti.ndarray(ti.f64, (3, ne))
        self._ma = ti.ndarray(ti.f64, (self.halo_size,))
        self._mb = ti.ndarray(ti.f64, (self.halo_size,))
        self._occ = ti.ndarray(ti.f64, (self.halo_size,))  # halo stays 0: no cells there
        self._occ.from_numpy(np.zeros(self.halo_size))
        self.last_balance = {}
        self.set_masks(domain, source)

    def set_masks(self, domain, source) -> None:
        self.source = _mask(self.grid, source, "source")
        self.domain = _mask(self.grid, domain, "domain") | self.source
        g, self.volumes = self._weights(self.domain, self.source)
        self._g.from_numpy(g)
        self._src.from_numpy(self._halo(self.source.astype(float)).astype(np.int32))
        self._react.from_numpy(self.domain.ravel().astype(np.int32))
        self._vol.from_numpy(np.where(self.domain, self.volumes, 0.0).ravel())

    def total(self, m, lineages) -> float:
        tot = np.asarray(m) + sum(np.asarray(x) for x in lineages)
        return float(np.sum(tot[self.domain] * self.volumes[self.domain]))

    def substeps(self, dt: float, D: float, rates) -> int:
        s_m, k_m, delta, s_f, k_f, s_c, k_c, s_b, k_b, k_x = rates
        rate = max(s_m + k_m + delta, s_f + k_f + k_x, s_c + k_c + k_x, s_b + k_b + k_x)
        return n_substeps(dt, self.stable_dt(D), rate, self.reaction_step)

    def step(self, m, lineages, target, dt: float, *, D: float, rates):
        """Advance MSCs ``m`` and ``lineages`` (3 arrays) by ``dt`` days.

        ``target``: int (nr, nz), 0 = MSCs do not differentiate there, 1/2/3 =
        into fibroblasts/chondrocytes/osteoblasts. ``rates``: (s_m, k_m, delta,
        s_f, k_f, s_c, k_c, s_b, k_b, k_x) per day (k_x: extra death of a lineage
        where the rule names another one). Returns (m, [f, c, b]).
        """
        m = self._check(m, "m")
        lin = [self._check(x, f"lineage {i}") for i, x in enumerate(lineages)]
        rates = [float(r) for r in rates]
        if len(rates) != 10 or not all(r >= 0 and math.isfinite(r) for r in rates):
            raise ValueError(f"rates={rates}: ten finite rates >= 0 (1/day)")
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt={dt} must be finite and >= 0 (days)")
        n_sub = self.substeps(dt, D, rates)
        dt_sub = dt / n_sub if n_sub else 0.0
        t = np.asarray(target).astype(np.int32)
        if t.shape != m.shape or t.min() < 0 or t.max() > 3:
            raise ValueError("target must be integers 0..3 of the element shape")
        self._target.from_numpy(np.where(self.domain, t, 0).ravel().astype(np.int32))
        self._rates.from_numpy(np.array(rates))
        self._tot.from_numpy(np.zeros(4))
        self._f.from_numpy(np.stack([x.ravel() for x in lin]))
        h = self._halo(m)
        self._ma.from_numpy(h)
        self._mb.from_numpy(h)
        alpha = float(D) * dt_sub
        nr, nz = self.grid.nr, self.grid.nz
        if self.loop == "fused":
            _lin_fused(self._ma, self._mb, self._f, self._g, self._src, self._target, self._react,
                       self._rates, self._vol, self._tot, self._occ, alpha, dt_sub, self.n_max,
                       n_sub, nr, nz)
        else:
            for _ in range(n_sub):
                _lin_pin_parallel(self._ma, self._f, self._src, self._vol, self._tot, self.n_max,
                                  nr, nz)
                _lin_occupied_parallel(self._f, self._occ, self.n_max, nr, nz)
                _lin_flux_parallel(self._ma, self._g, self._src, self._occ, self._vol, self._tot,
                                   alpha, nr, nz)
                _lin_migrate_parallel(self._ma, self._mb, self._g, self._occ, alpha, nr, nz)
                _lin_react_parallel(self._ma, self._mb, self._f, self._target, self._react,
                                    self._rates, self._vol, self._tot, self.n_max, dt_sub, nr, nz)
            _lin_pin_parallel(self._ma, self._f, self._src, self._vol, self._tot, self.n_max,
                              nr, nz)
        tot = self._tot.to_numpy()
        self.last_balance = {"pinned": float(tot[0]), "origin_flux": float(tot[1]),
                             "divisions": float(tot[2]), "deaths": float(tot[3]),
                             "substeps": int(n_sub)}
        f = self._f.to_numpy()
        shape = m.shape
        return self._inner(self._ma), [f[i].reshape(shape).copy() for i in range(3)]
