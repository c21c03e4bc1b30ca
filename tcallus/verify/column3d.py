"""Verification of the hexahedral Q1-Q1 element (:mod:`tcallus.poro.hex8`) on its own,
through :class:`~tcallus.poro.structured_model.StructuredPoroModel`.

* ``hex_patch``: on a non-uniform 3 x 3 x 3 grid, (1) an affine displacement u = A x + c
  prescribed on the boundary is reproduced at the interior nodes (K u = 0 with a
  Dirichlet boundary), (2) the six rigid-body modes are in the null space of K,
  (3) the coupling of an affine u is exact: Q^T u = tr(A) int N_p dV.
* ``terzaghi_3d``: a 3D column (1 x 1 elements across, N along z; rollers on the four
  sides, fixed base, drained loaded top, step load sigma0) against Terzaghi's solution:
  (a) the time-discrete analytic solution at the same backward-Euler steps, so the
  difference is the spatial error alone (modes of the series decay by 1 / (1 + b_n dt)
  per step instead of exp(-b_n dt)), at N = grid/4, grid/2, grid, and its observed order;
  (b) the continuous analytic solution (spatial + time error) at N = grid; (c) the
  axisymmetric 2D element's column (:func:`tcallus.verify.models.confined_model`, the same
  discrete 1D problem) at N = grid, to round-off. The settlement's largest error is at
  the first step (the undrained response, where the stabilisation's f h^2 / H_A term
  outweighs dt k on coarse grids), so its observed order approaches 2 from below
  (1.58, 1.81 from N = 8 -> 16 -> 32); the base pressure's is 1.99.
"""
from __future__ import annotations

import numpy as np

from ..grids.structured import StructuredGrid
from ..poro.structured_model import StructuredBC, StructuredPoroModel
from . import analytic as an
from .models import K_SI_TO_MM, confined_model


def _patch_grid() -> StructuredGrid:
    return StructuredGrid((np.array([0.0, 0.3, 1.0, 1.2]), np.array([0.0, 0.5, 0.7, 1.5]),
                           np.array([0.0, 0.2, 0.9, 1.0])))


def hex_patch(E: float = 1.0, nu: float = 0.3) -> dict:
    """The three patch checks (module docstring): relative errors."""
    g = _patch_grid()
    m = StructuredPoroModel(g, StructuredBC(), E=E, nu=nu, perm=1.0, storage=1.0)
    X = g.node_coordinates()
    A = np.array([[0.010, -0.003, 0.002], [0.004, -0.020, 0.001], [0.0015, 0.0025, 0.007]])
    c = np.array([0.1, -0.2, 0.05])
    u = (X @ A.T + c).ravel()
    boundary = np.zeros(g.n_nodes, bool)
    for axis in range(3):
        for side in (0, 1):
            boundary |= g.boundary_nodes(axis, side)
    b = np.repeat(boundary, 3)
    K = m.K.tocsr()
    Kii = K[~b][:, ~b].toarray()
    ui = np.linalg.solve(Kii, -K[~b][:, b] @ u[b])
    affine = float(np.max(np.abs(ui - u[~b])) / np.max(np.abs(u)))
    # rigid-body modes: three translations, three infinitesimal rotations
    modes = [np.tile(np.eye(3)[d], g.n_nodes) for d in range(3)]
    for W in (np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]]), np.array([[0, 0, 1], [0, 0, 0], [-1, 0, 0]]),
              np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]])):
        modes.append((X @ W.T).ravel())
    scale = abs(K).sum(axis=1).max()
    rigid = max(float(np.linalg.norm(K @ r) / (scale * np.linalg.norm(r))) for r in modes)
    vol = m.M @ np.ones(g.n_nodes)  # storage 1: M 1 = int N_p dV
    coupling = float(np.max(np.abs(m.Q.T @ u - np.trace(A) * vol)) / np.max(np.abs(np.trace(A) * vol)))
    return {"affine": affine, "rigid": rigid, "coupling": coupling}


def column_model(n: int, *, E: float, nu: float, k: float, h: float, sigma0: float,
                 stab_factor: float = 0.25, width: float = 0.1) -> StructuredPoroModel:
    """The confined column: ``n`` elements along z over height ``h`` (mm), one element of
    ``width`` across; k in mm^4/(N s); the top loaded by ``sigma0`` (MPa, compressive)."""
    g = StructuredGrid((np.array([0.0, width]), np.array([0.0, width]), np.linspace(0.0, h, n + 1)))
    bc = StructuredBC(fixed={(0, 0): (0,), (0, 1): (0,), (1, 0): (1,), (1, 1): (1,), (2, 0): (2,)},
                      drained=[(2, 1)], traction=[((2, 1), 2, -float(sigma0))])
    return StructuredPoroModel(g, bc, E=E, nu=nu, perm=k, stab_factor=stab_factor)


def terzaghi_be_series(z, steps_dt, *, E, nu, k, h, sigma0, n_terms: int = 400):
    """Terzaghi's solution of the backward-Euler-in-time problem: pressure at heights
    ``z`` and top settlement after each of the steps ``steps_dt`` (the modes of the
    continuous series decay by prod_k 1 / (1 + b_n dt_k))."""
    H_A = an.aggregate_modulus(E, nu)
    mm = (2 * np.arange(n_terms) + 1) * np.pi / 2
    b = mm ** 2 * k * H_A / h ** 2
    decay = np.cumprod(1.0 / (1.0 + np.outer(np.asarray(steps_dt, float), b)), axis=0)  # (steps, n)
    zeta = (h - np.atleast_1d(np.asarray(z, float))) / h
    p = sigma0 * decay @ ((2 / mm)[:, None] * np.sin(np.outer(mm, zeta)))  # (steps, nz)
    w = sigma0 * h / H_A * (1 - decay @ (2 / mm ** 2))
    return p, w


def terzaghi_column(n: int, times: np.ndarray, *, E, nu, k, h, sigma0, stab_factor=0.25):
    """Base pressure and top settlement histories of the 3D column with ``n`` elements."""
    model = column_model(n, E=E, nu=nu, k=k, h=h, sigma0=sigma0, stab_factor=stab_factor)
    top = np.flatnonzero(model.grid.boundary_nodes(2, 1))
    base = np.flatnonzero(model.grid.boundary_nodes(2, 0))

    def rec(_, x):
        u, p = model.nodal(x)
        return p[base].mean(), -u[top, 2].mean()

    pb, w = np.array(model.run(times, np.ones_like(times), record=rec)).T
    return pb, w


def _err(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def terzaghi_3d(p: dict) -> dict:
    """Errors of the 3D column (module docstring), with ``p`` the verify parameters."""
    E, nu, h, s0 = p["E"], p["nu"], p["size"], p["load"]
    k = p["k"] * K_SI_TO_MM
    H_A = an.aggregate_modulus(E, nu)
    T = h * h / (k * H_A)
    times = np.geomspace(1e-3 * T, 2.0 * T, int(p["steps"]))
    dts = np.diff(np.concatenate([[0.0], times]))
    kw = dict(E=E, nu=nu, k=k, h=h, sigma0=s0)
    pb_be, w_be = terzaghi_be_series(0.0, dts, **kw)
    levels = [max(2, int(p["grid"]) // 4), max(2, int(p["grid"]) // 2), int(p["grid"])]
    spatial = []
    for n in levels:
        pb, w = terzaghi_column(n, times, stab_factor=p["stab_factor"], **kw)
        spatial.append((_err(pb, pb_be[:, 0]), _err(w, w_be)))
    hs = h / np.array(levels, float)
    order_p = float(np.polyfit(np.log(hs), np.log([e[0] for e in spatial]), 1)[0])
    order_w = float(np.polyfit(np.log(hs), np.log([e[1] for e in spatial]), 1)[0])
    pe = an.terzaghi_pressure(0.0, times, **kw)
    we = an.terzaghi_top_displacement(times, **kw)
    model2, g2 = confined_model(dict(p, grid=levels[-1]))
    force = s0 * np.pi * g2.r_nodes[-1] ** 2

    def rec2(_, x):
        _, uz, pp = model2.nodal(x)
        return pp[0, 0], -uz[0, -1]

    pb2, w2 = np.array(model2.run(times, np.full_like(times, force), record=rec2).records).T
    return {"levels": levels, "spatial": spatial, "order_p": order_p, "order_w": order_w,
            "total_p": _err(pb, pe), "total_w": _err(w, we),
            "vs_2d": max(_err(pb, pb2), _err(w, w2))}


def case_hex_patch(p: dict) -> list[dict]:
    r = hex_patch(p["E"], p["nu"])
    return [dict(case="hex_patch", quantity="affine displacement at interior nodes",
                 rel_error=r["affine"], tolerance=1e-10),
            dict(case="hex_patch", quantity="rigid-body modes in the null space of K",
                 rel_error=r["rigid"], tolerance=1e-12),
            dict(case="hex_patch", quantity="coupling Q^T u = tr(A) int N_p dV (affine u)",
                 rel_error=r["coupling"], tolerance=1e-12)]


def case_terzaghi_3d(p: dict) -> list[dict]:
    r = terzaghi_3d(p)
    n = r["levels"][-1]
    e_p, e_w = r["spatial"][-1]
    rows = [dict(case="terzaghi_3d", quantity=f"base pressure vs time-discrete analytic, N = {n}",
                 rel_error=e_p, tolerance=p["tolerance"] / 2),
            dict(case="terzaghi_3d", quantity=f"top settlement vs time-discrete analytic, N = {n}",
                 rel_error=e_w, tolerance=p["tolerance"] / 2),
            dict(case="terzaghi_3d", quantity=f"base pressure vs analytic (space + time), N = {n}",
                 rel_error=r["total_p"], tolerance=p["tolerance"] / 2),
            dict(case="terzaghi_3d", quantity=f"top settlement vs analytic (space + time), N = {n}",
                 rel_error=r["total_w"], tolerance=p["tolerance"] / 2),
            dict(case="terzaghi_3d", quantity=f"3D column = 2D axisymmetric column, N = {n}",
                 rel_error=r["vs_2d"], tolerance=1e-10)]
    for name, order, least in (("base pressure", r["order_p"], 1.8),
                               ("top settlement", r["order_w"], 1.5)):
        rows.append(dict(case="terzaghi_3d",
                         quantity=f"{name}: observed spatial order, N = {r['levels']} (>= {least})",
                         rel_error=max(0.0, least - order), tolerance=1e-9, value=order,
                         reference=2.0))
    return rows


#: name -> (case function returning Row dicts, parameter overrides of the defaults)
HEX_CASES = {
    "hex_patch": (case_hex_patch, {}),
    "terzaghi_3d": (case_terzaghi_3d, {"grid": 32, "steps": 400}),
}
