"""The 3D hexahedral Q1-Q1 step matrix applied on the fly (matrix-free), element by element.

The 3D counterpart of :mod:`tcallus.poro.axisym_operator`: y = A x for the step matrix
of :class:`~tcallus.poro.structured_model.StructuredPoroModel`,
A = [[K, -Q], [-Q^T, -(dt H + L + M)]], from the formulas of
:func:`tcallus.poro.hex8.element_matrices` applied to the element's 32 unknowns at the
2 x 2 x 2 Gauss points (strain -> stress written out): no element matrix (1,024 values
per element) is stored, only the geometry, 5 materials per element and the node-to-
unknown map. Each element gathers its 32 unknowns once into local arrays, keeps each Gauss
point's shape values for the scatter pass and adds its 32 sums to the rows once (2.3-3x
faster than gathering and scattering at every Gauss point, as before; bench/mf_mg_3d.py).
Eight colours ((i, j, k) mod 2: elements of one colour share no node)
scattered one after another, each in parallel (on the CPU from :data:`SERIAL_BELOW`
elements; one thread below): no atomics; the parallel form repeats bitwise and agrees with
the serial (one-thread) form to round-off.
Vectors have n + 1 entries; prescribed unknowns point to the last (read as 0, never
written).
"""
import numpy as np
import taichi as ti

from .axisym_operator import COUPLING, FULL, MODES, P_BLOCK, U_BLOCK
from .hex8 import _box, _shape, _stabilisation
from .operator_base import OnTheFlyOperator

ARR = ti.types.ndarray()
#: on the CPU, elements below which one thread beats the thread pool (python
#: bench/mf_mg_3d.py, the full product: 3.1k elements 1.9 ms on one thread against 4.0 on
#: the pool; 9.5k: 5.7-8.8 against 6.7-9.5; 76k: 53 against 36)
SERIAL_BELOW = 20_000


@ti.func
def _element(e, xn: ti.template(), yn: ti.template(), zn: ti.template(),
             node_dof: ti.template(), lam_e: ti.template(), mu_e: ti.template(),
             perm: ti.template(), alpha: ti.template(), storage: ti.template(), stab: ti.f64,
             dt: ti.f64, x: ti.template(), y: ti.template(), mode: ti.template()):
    ny = yn.shape[0] - 1
    nz = zn.shape[0] - 1
    n = y.shape[0] - 1
    i = e // (ny * nz)
    j = (e // nz) % ny
    k = e % nz
    hx, hy, hz = _box(e, xn, yn, zn)
    lam, mu, bx, by, bz = _stabilisation(e, lam_e, mu_e, stab, hx, hy, hz)
    al = alpha[e]
    kk = perm[e] * dt
    s_ = storage[e]
    w = 0.125 * hx * hy * hz
    g = 1.0 / ti.sqrt(3.0)
    # runtime loops only (no static unrolls: the kernel compiles in seconds); the element's
    # 32 unknowns are gathered once into local arrays, each Gauss point's shape values are
    # kept for its scatter pass, and the element's 32 sums are added to the rows once at
    # the end (the colouring makes the writes race-free)
    ue = ti.Vector.zero(ti.f64, 24)
    pe = ti.Vector.zero(ti.f64, 8)
    fu = ti.Vector.zero(ti.f64, 24)
    fpe = ti.Vector.zero(ti.f64, 8)
    nds = ti.Vector.zero(ti.i32, 8)
    for a in range(8):
        nd = ((i + (a & 1)) * (ny + 1) + j + ((a >> 1) & 1)) * (nz + 1) + k + ((a >> 2) & 1)
        nds[a] = nd
        if ti.static(mode != P_BLOCK and mode != COUPLING):
            for c in range(3):
                ue[3 * a + c] = x[node_dof[4 * nd + c]]
        if ti.static(mode != U_BLOCK):
            pe[a] = x[node_dof[4 * nd + 3]]
    Nq = ti.Vector.zero(ti.f64, 8)
    Ax = ti.Vector.zero(ti.f64, 8)
    Ay = ti.Vector.zero(ti.f64, 8)
    Az = ti.Vector.zero(ti.f64, 8)
    for q in range(8):
        xi = (2.0 * ti.cast(q & 1, ti.f64) - 1.0) * g
        eta = (2.0 * ti.cast((q >> 1) & 1, ti.f64) - 1.0) * g
        zeta = (2.0 * ti.cast((q >> 2) & 1, ti.f64) - 1.0) * g
        exx = 0.0
        eyy = 0.0
        ezz = 0.0
        gxy = 0.0
        gyz = 0.0
        gxz = 0.0
        pg = 0.0
        px = 0.0
        py = 0.0
        pz = 0.0
        for a in range(8):
            Na, ax, ay, az = _shape(a, xi, eta, zeta, hx, hy, hz)
            Nq[a] = Na
            Ax[a] = ax
            Ay[a] = ay
            Az[a] = az
            if ti.static(mode != P_BLOCK and mode != COUPLING):
                ux = ue[3 * a]
                uy = ue[3 * a + 1]
                uz = ue[3 * a + 2]
                exx += ax * ux
                eyy += ay * uy
                ezz += az * uz
                gxy += ay * ux + ax * uy
                gyz += az * uy + ay * uz
                gxz += az * ux + ax * uz
            if ti.static(mode != U_BLOCK):
                pv = pe[a]
                pg += Na * pv
                if ti.static(mode == FULL or mode == P_BLOCK):
                    px += ax * pv
                    py += ay * pv
                    pz += az * pv
        div = exx + eyy + ezz
        sxx = lam * div + 2.0 * mu * exx
        syy = lam * div + 2.0 * mu * eyy
        szz = lam * div + 2.0 * mu * ezz
        txy = mu * gxy
        tyz = mu * gyz
        txz = mu * gxz
        for a in range(8):
            Na = Nq[a]
            ax = Ax[a]
            ay = Ay[a]
            az = Az[a]
            if ti.static(mode == FULL or mode == U_BLOCK):
                fu[3 * a] += w * (ax * sxx + ay * txy + az * txz)
                fu[3 * a + 1] += w * (ax * txy + ay * syy + az * tyz)
                fu[3 * a + 2] += w * (ax * txz + ay * tyz + az * szz)
            if ti.static(mode == FULL or mode == COUPLING):
                fu[3 * a] -= w * al * ax * pg
                fu[3 * a + 1] -= w * al * ay * pg
                fu[3 * a + 2] -= w * al * az * pg
            if ti.static(mode == FULL):
                fpe[a] -= w * al * Na * div
            if ti.static(mode == FULL or mode == P_BLOCK):
                fpe[a] -= w * ((kk + bx) * ax * px + (kk + by) * ay * py + (kk + bz) * az * pz
                               + s_ * Na * pg)
    for a in range(8):
        nd = nds[a]
        if ti.static(mode != P_BLOCK):
            for c in range(3):
                dd = node_dof[4 * nd + c]
                if dd < n:
                    y[dd] += fu[3 * a + c]
        if ti.static(mode == FULL or mode == P_BLOCK):
            dd = node_dof[4 * nd + 3]
            if dd < n:
                y[dd] += fpe[a]


@ti.kernel
def apply_step(xn: ARR, yn: ARR, zn: ARR, elements: ARR, colour_ptr: ARR, node_dof: ARR,
               lam: ARR, mu: ARR, perm: ARR, alpha: ARR, storage: ARR, stab: ti.f64,
               dt: ti.f64, x: ARR, y: ARR, serial: ti.template(), mode: ti.template()):
    """y = A x or one block of it (``mode`` as :func:`tcallus.poro.axisym_operator.apply_step`);
    ``elements`` sorted by colour, colour c at ``colour_ptr[c] : colour_ptr[c + 1]``."""
    ti.loop_config(serialize=serial)
    for i in range(y.shape[0]):
        y[i] = 0.0
    for c in ti.static(range(8)):
        ti.loop_config(serialize=serial)
        for kk in range(colour_ptr[c], colour_ptr[c + 1]):
            _element(elements[kk], xn, yn, zn, node_dof, lam, mu, perm, alpha, storage, stab,
                     dt, x, y, mode)


class HexStepOperator(OnTheFlyOperator):
    """The step matrix of a :class:`~tcallus.poro.structured_model.StructuredPoroModel`
    applied on the fly (:func:`apply_step`); the same interface as
    :class:`~tcallus.poro.axisym_operator.AxisymStepOperator`."""

    def __init__(self, model, serial=None):
        from ..runtime import ensure_init, on_cpu

        ensure_init()
        g = model.grid
        self.n = int(model.n_u + model.n_p)
        self.n_u = int(model.n_u)
        nd = np.asarray(model.hints.node_dofs).reshape(-1)
        nd = np.where(nd >= 0, nd, self.n).astype(np.int32)
        e = np.flatnonzero(g.active.ravel())
        nx, ny, nz = g.shape
        i, j, k = e // (ny * nz), (e // nz) % ny, e % nz
        colour = (i % 2) * 4 + (j % 2) * 2 + (k % 2)
        order = np.argsort(colour, kind="stable")
        ptr = np.concatenate([[0], np.cumsum(np.bincount(colour, minlength=8))])
        f64, i32 = ti.f64, ti.i32
        self._axes = []
        for a in g.axes:
            arr = ti.ndarray(f64, a.size)
            arr.from_numpy(np.asarray(a, dtype=np.float64))
            self._axes.append(arr)
        self._elements = ti.ndarray(i32, max(e.size, 1))
        self._elements.from_numpy(np.resize(e[order].astype(np.int32), max(e.size, 1)))
        self._ptr = ti.ndarray(i32, 9)
        self._ptr.from_numpy(ptr.astype(np.int32))
        self._node_dof = ti.ndarray(i32, nd.size)
        self._node_dof.from_numpy(nd)
        self._mat = {name: ti.ndarray(f64, g.n_elements)
                     for name in ("lam", "mu", "perm", "alpha", "storage")}
        self._version = None
        self._load_materials(model)
        self.stab = float(model.stab_factor)
        cpu = on_cpu()
        self.serial = (cpu and e.size < SERIAL_BELOW) if serial is None else bool(serial)
        self._host = cpu
        self.x = ti.ndarray(f64, self.n + 1)
        self.y = ti.ndarray(f64, self.n + 1)
        self._xe = np.zeros(self.n + 1)
        self.dt = 0.0

    def _load_materials(self, model) -> None:
        """Copy the model's materials onto the device (its buffers, allocated once)."""
        from .elasticity import lame

        lam, mu = lame(model.E, model.nu)
        for name, val in (("lam", lam), ("mu", mu), ("perm", model.perm),
                          ("alpha", model.alpha), ("storage", model.storage)):
            self._mat[name].from_numpy(np.ascontiguousarray(val, dtype=np.float64))
        self._version = getattr(model, "version", None)

    def load(self, model, dt=None) -> None:
        """The time step ``dt`` (s), and the model's materials when they changed (its
        ``version``: a new day's)."""
        if getattr(model, "version", None) != self._version:
            self._load_materials(model)
        if dt is not None:
            self.dt = float(dt)

    def step_call(self, x, y, block: str = "full"):
        m = self._mat
        return apply_step, (*self._axes, self._elements, self._ptr, self._node_dof, m["lam"],
                            m["mu"], m["perm"], m["alpha"], m["storage"], self.stab, self.dt,
                            x, y, self.serial, MODES[block])
