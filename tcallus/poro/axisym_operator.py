"""The axisymmetric Q1-Q1 step matrix applied on the fly (matrix-free), element by element.

y = A x for the step matrix of :mod:`tcallus.poro.assembly`,

    A = [ K      -Q           ]
        [ -Q^T   -(dt H + L + M) ]

computed from the element geometry and materials at the 2 x 2 Gauss points of
:func:`tcallus.poro.elements.element_matrices` (the same formulas, applied to the
element's unknowns instead of formed into matrices): strain -> stress written out,
B^T sigma, the coupling alpha p div u, Darcy k grad p, the Aguilar stabilisation
beta grad p, the storage (1/M) p. No element or global matrix is stored: per element
it reads 12 unknowns and 5 material values, against 144 matrix entries for the stored
element matrices (:class:`tcallus.linsolve.matfree.ElementOperator`).

The elements are scattered in four colours ((i mod 2, j mod 2): elements of one colour
share no node), each colour a parallel loop: no atomics, and every node receives its
contributions in the same order whatever the thread count (bitwise reproducible).
Vectors have n + 1 entries; prescribed unknowns point to the last (read as 0, never
written).
"""

import math

import numpy as np
import taichi as ti

from ..kernel_arrays import host
from .operator_base import OnTheFlyOperator

ARR = ti.types.ndarray()
TWO_PI = 2.0 * math.pi
#: the products of :func:`apply_step`: the whole A, or one of its blocks
FULL, U_BLOCK, P_BLOCK, COUPLING = 0, 1, 2, 3
MODES = {"full": FULL, "u": U_BLOCK, "p": P_BLOCK, "coupling": COUPLING}


@ti.func
def _sx(a):
    return ti.select((a == 1) | (a == 2), 1.0, -1.0)


@ti.func
def _sy(a):
    return ti.select(a >= 2, 1.0, -1.0)


@ti.func
def _shape(a: ti.template(), xi, eta, hr, hz):
    """N_a, dN_a/dr, dN_a/dz of local node ``a`` (static) at (xi, eta) of an hr x hz element."""
    xa = 1.0 if a == 1 or a == 2 else -1.0
    ya = 1.0 if a >= 2 else -1.0
    return (0.25 * (1.0 + xa * xi) * (1.0 + ya * eta), 0.5 * xa * (1.0 + ya * eta) / hr,
            0.5 * ya * (1.0 + xa * xi) / hz)


@ti.func
def _element(e, F: ti.template(), I: ti.template(), nr1: ti.i32, nz1: ti.i32, ne: ti.i32,
             nd0: ti.i32, stab: ti.f64, dt: ti.f64, x: ti.template(), y: ti.template(),
             mode: ti.template()):
    nz = nz1 - 1
    n = y.shape[0] - 1
    i = e // nz
    j = e % nz
    r0 = F[i]
    hr = F[i + 1] - r0
    z0 = F[nr1 + j]
    hz = F[nr1 + j + 1] - z0
    o = nr1 + nz1 + e  # the materials: lam, mu, perm, alpha, storage, ne apart
    lam = F[o]
    mu = F[o + ne]
    Ha = lam + 2.0 * mu
    br = stab * hr * hr / Ha
    bz = stab * hz * hz / Ha
    al = F[o + 3 * ne]
    k = F[o + 2 * ne] * dt
    s_ = F[o + 4 * ne]
    m = nz + 1
    d = ti.Vector([0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], dt=ti.i32)
    v = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt=ti.f64)
    for a in ti.static(range(4)):
        ia = i + (1 if a == 1 or a == 2 else 0)
        ja = j + (1 if a >= 2 else 0)
        nd = ia * m + ja
        for c in ti.static(range(3)):
            d[3 * a + c] = I[nd0 + 3 * nd + c]
            v[3 * a + c] = x[I[nd0 + 3 * nd + c]]
    f = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt=ti.f64)
    g = 1.0 / ti.sqrt(3.0)
    for q in range(4):
        xi = _sx(q) * g
        eta = _sy(q) * g
        r = r0 + 0.5 * (1.0 + xi) * hr
        w = TWO_PI * r * 0.25 * hr * hz
        err = 0.0
        ezz = 0.0
        ett = 0.0
        gam = 0.0
        pg = 0.0
        dpr = 0.0
        dpz = 0.0
        for a in ti.static(range(4)):
            Na, dra, dza = _shape(a, xi, eta, hr, hz)
            if ti.static(mode != P_BLOCK and mode != COUPLING):
                err += dra * v[3 * a]
                ett += Na / r * v[3 * a]
                ezz += dza * v[3 * a + 1]
                gam += dza * v[3 * a] + dra * v[3 * a + 1]
            if ti.static(mode != U_BLOCK):
                pg += Na * v[3 * a + 2]
            if ti.static(mode == FULL or mode == P_BLOCK):
                dpr += dra * v[3 * a + 2]
                dpz += dza * v[3 * a + 2]
        srr = Ha * err + lam * (ezz + ett)
        szz = Ha * ezz + lam * (err + ett)
        stt = Ha * ett + lam * (err + ezz)
        tau = mu * gam
        div = err + ezz + ett
        for a in ti.static(range(4)):
            Na, dra, dza = _shape(a, xi, eta, hr, hz)
            Nra = Na / r
            if ti.static(mode == FULL or mode == U_BLOCK):
                f[3 * a] += w * (dra * srr + Nra * stt + dza * tau)
                f[3 * a + 1] += w * (dza * szz + dra * tau)
            if ti.static(mode == FULL or mode == COUPLING):
                f[3 * a] -= w * al * (dra + Nra) * pg
                f[3 * a + 1] -= w * al * dza * pg
            if ti.static(mode == FULL):
                f[3 * a + 2] -= w * al * Na * div
            if ti.static(mode == FULL or mode == P_BLOCK):
                f[3 * a + 2] -= w * ((k + br) * dra * dpr + (k + bz) * dza * dpz + s_ * Na * pg)
    for t in ti.static(range(12)):
        if d[t] < n:
            y[d[t]] += f[t]


@ti.kernel
def apply_step(F: ARR, I: ARR, nr1: ti.i32, nz1: ti.i32, ne: ti.i32, na: ti.i32,
               stab: ti.f64, dt: ti.f64, x: ARR, y: ARR, serial: ti.template(),
               mode: ti.template()):
    """y = A x (the step matrix of ``dt``; module docstring), or one block of it
    (``mode``: :data:`FULL`, :data:`U_BLOCK` K u into the u rows, :data:`P_BLOCK` -C p
    into the p rows, :data:`COUPLING` -Q p into the u rows; the other rows 0).
    Packed arguments (a launch costs ~25 us per array argument): ``F`` (f64) the node
    coordinates r (nr1) and z (nz1), then per grid element (ne each) lam, mu, perm,
    alpha, storage; ``I`` (i32) the na active elements sorted by colour, the 5 colour
    offsets, the node-to-unknown map (3 per node)."""
    ti.loop_config(serialize=serial)
    for i in range(y.shape[0]):
        y[i] = 0.0
    for c in ti.static(range(4)):
        ti.loop_config(serialize=serial)
        for kk in range(I[na + c], I[na + c + 1]):
            _element(I[kk], F, I, nr1, nz1, ne, na + 5, stab, dt, x, y, mode)


class AxisymStepOperator(OnTheFlyOperator):
    """The step matrix of a :class:`~tcallus.poro.assembly.PoroSystem` applied on the
    fly (:func:`apply_step`), in Taichi ndarrays: the geometry, the node-to-unknown map
    and the colour lists once per system; the materials per :meth:`load`."""

    def __init__(self, system, serial=None):
        from ..runtime import ensure_init, on_cpu

        ensure_init()
        g = system.grid
        self.n = int(system.n)
        self.n_u = int(system.dofs.n_u)
        d = system.dofs
        node_dof = np.stack([d.ur, d.uz, d.p], axis=1).reshape(-1)
        node_dof = np.where(node_dof >= 0, node_dof, self.n).astype(np.int32)
        act = g.active.ravel()
        e = np.flatnonzero(act)
        i, j = e // g.nz, e % g.nz
        colour = (i % 2) * 2 + (j % 2)
        order = np.argsort(colour, kind="stable")
        ptr = np.concatenate([[0], np.cumsum(np.bincount(colour, minlength=4))])
        f64, i32 = ti.f64, ti.i32
        self._nr1, self._nz1, self._ne = g.r_nodes.size, g.z_nodes.size, g.n_elements
        self._na = int(e.size)
        ints = np.concatenate([e[order], ptr, node_dof]).astype(np.int32)
        self._I = ti.ndarray(i32, ints.size)
        self._I.from_numpy(ints)
        self._F_host = np.concatenate([g.r_nodes, g.z_nodes, np.zeros(5 * g.n_elements)])
        self._F = ti.ndarray(f64, self._F_host.size)
        self.stab = float(system.stab_factor)
        self.serial = on_cpu() if serial is None else bool(serial)
        self.x = ti.ndarray(f64, self.n + 1)
        self.y = ti.ndarray(f64, self.n + 1)
        self._xe = np.zeros(self.n + 1)  # host vector, its last entry 0
        self._host = on_cpu()
        self.dt = 0.0
        self._version = None
        self.load(system)

    def load(self, system, dt=None) -> None:
        """The current materials of ``system`` (and ``dt``, s, if given)."""
        if self._version != system.version:
            o = self._nr1 + self._nz1
            for i, k in enumerate(("lam", "mu", "perm", "alpha", "storage")):
                self._F_host[o + i * self._ne:o + (i + 1) * self._ne] = host(system._mat[k])
            self._F.from_numpy(self._F_host)
            self._version = system.version
        if dt is not None:
            self.dt = float(dt)

    def step_call(self, x, y, block: str = "full"):
        """(kernel, arguments) of y = A x on vectors of n + 1 entries (``block``: "full",
        or "u" K u, "p" -C p, "coupling" -Q p, the other rows 0)."""
        return apply_step, (self._F, self._I, self._nr1, self._nz1, self._ne, self._na,
                            self.stab, self.dt, x, y, self.serial, MODES[block])
