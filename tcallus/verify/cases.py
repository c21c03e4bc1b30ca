"""Built-in analytic verification cases of the poroelastic core.

Each case builds a small axisymmetric model with tcallus's own grid, boundary
conditions and solver, runs it and compares with the closed-form solution of
:mod:`tcallus.verify.analytic`. A history error is
``max_t |numerical - exact| / max_t |exact|`` over the recorded steps.

Parameters (overridable with ``--set key=value`` for every case, or
``--set case.key=value`` for one): ``E`` (MPa), ``nu``, ``k`` (m^4/(N s), SI,
converted to mm^4/(N s) inside), ``size`` (mm: layer height or cylinder
radius), ``load`` (MPa), ``ramp_time`` (s), ``steps``, ``grid`` (elements
along the size), ``solver``.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InputError
from . import analytic as an
from .models import K_SI_TO_MM, confined_model, unconfined_model

log = logging.getLogger(__name__)


@dataclass
class Row:
    case: str
    quantity: str
    rel_error: float
    tolerance: float
    value: float | None = None
    reference: float | None = None

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.rel_error) and self.rel_error < self.tolerance)

    def as_dict(self) -> dict:
        return {"case": self.case, "quantity": self.quantity, "rel_error": float(self.rel_error),
                "tolerance": self.tolerance, "passed": self.passed,
                "value": self.value, "reference": self.reference}


def history_error(num, ex) -> float:
    num, ex = np.asarray(num), np.asarray(ex)
    return float(np.max(np.abs(num - ex)) / np.max(np.abs(ex)))


def _lame(E, nu):
    lam, mu = an.lame(E, nu)
    return lam, mu, lam + 2 * mu


def _step_times(tau: float, steps: int, t_end: float) -> np.ndarray:
    return np.geomspace(1e-4 * tau, t_end * tau, int(steps))


# ---------------------------------------------------------------------- cases
def case_terzaghi(p: dict) -> list[Row]:
    """Confined compression creep, step load: top settlement and base pressure."""
    model, g = confined_model(p)
    E, nu, k, h, s0 = p["E"], p["nu"], p["k"] * K_SI_TO_MM, p["size"], p["load"]
    _, _, Ha = _lame(E, nu)
    T = h * h / (k * Ha)
    t = _step_times(T, p["steps"], 2.0)
    F = s0 * np.pi * g.r_nodes[-1] ** 2

    def rec(_, x):
        ur, uz, pp = model.nodal(x)
        return -uz[0, -1], pp[0, 0], pp[0, g.nz // 2]

    res = model.run(t, np.full_like(t, F), record=rec)
    w, pb, pm = np.array(res.records).T
    kw = dict(E=E, nu=nu, k=k, h=h, sigma0=s0)
    we = an.terzaghi_top_displacement(t, **kw)
    pbe = an.terzaghi_pressure(0.0, t, **kw)
    pme = an.terzaghi_pressure(g.z_nodes[g.nz // 2], t, **kw)
    tol = p["tolerance"]
    return [Row("terzaghi", "top displacement history", history_error(w, we), tol),
            Row("terzaghi", "base pressure history", history_error(pb, pbe), tol),
            Row("terzaghi", "mid-height pressure history", history_error(pm, pme), tol)]


def case_unconfined_creep(p: dict) -> list[Row]:
    """Unconfined creep (Armstrong 1984): strain, rim displacement, centre pressure."""
    model, g = unconfined_model(p)
    E, nu, k, a, s0 = p["E"], p["nu"], p["k"] * K_SI_TO_MM, p["size"], p["load"]
    _, _, Ha = _lame(E, nu)
    tau = a * a / (Ha * k)
    t = _step_times(tau, p["steps"], 3.0)
    hgt = g.z_nodes[-1]

    def rec(_, x):
        ur, uz, pp = model.nodal(x)
        return -uz[0, -1] / hgt, ur[-1, 0] / a, pp[0, 0]

    res = model.run(t, np.full_like(t, s0 * np.pi * a * a), record=rec)
    eps, urim, pc = np.array(res.records).T
    kw = dict(E=E, nu=nu, k=k, a=a, sigma0=s0)
    epse = an.unconfined_axial_strain(t, **kw)
    ure = an.unconfined_rim_displacement(t, **kw)
    pce = an.unconfined_pressure(0.0, t, n_terms=400, **kw)
    tol = p["tolerance"]
    i = int(np.argmax(pc))
    tf = np.geomspace(1e-4 * tau, 3 * tau, 4000)
    pf = an.unconfined_pressure(0.0, tf, n_terms=400, **kw)
    return [Row("unconfined_creep", "axial strain history", history_error(eps, epse), tol),
            Row("unconfined_creep", "rim displacement history", history_error(urim, ure), tol),
            Row("unconfined_creep", "centre pressure history", history_error(pc, pce), tol),
            Row("unconfined_creep", "centre pressure overshoot peak (Mandel-Cryer)",
                abs(pc[i] - pf.max()) / pf.max(), tol, value=float(pc[i] / s0),
                reference=float(pf.max() / s0))]


def case_unconfined_ramp(p: dict) -> list[Row]:
    """Unconfined compression under a load ramp, then hold (the paper's loading)."""
    model, g = unconfined_model(p)
    E, nu, k, a, s0, t0 = p["E"], p["nu"], p["k"] * K_SI_TO_MM, p["size"], p["load"], p["ramp_time"]
    n = int(p["steps"])
    t_ramp = np.linspace(0.0, t0, n + 1)[1:]
    t_hold = t0 + np.linspace(0.0, t0, n + 1)[1:]
    t = np.concatenate([t_ramp, t_hold])
    F = np.minimum(t / t0, 1.0) * s0 * np.pi * a * a
    hgt = g.z_nodes[-1]

    def rec(_, x):
        ur, uz, pp = model.nodal(x)
        return -uz[0, -1] / hgt, ur[-1, 0] / a, pp[0, 0]

    res = model.run(t, F, record=rec)
    eps, urim, pc = np.array(res.records).T
    kw = dict(E=E, nu=nu, k=k, a=a, sigma0=s0, t0=t0)
    tol = p["tolerance"]
    return [Row("unconfined_ramp", "axial strain history", history_error(
                eps, an.unconfined_axial_strain_ramp(t, **kw)), tol),
            Row("unconfined_ramp", "rim displacement history", history_error(
                urim, an.unconfined_rim_displacement_ramp(t, **kw)), tol),
            Row("unconfined_ramp", "centre pressure history", history_error(
                pc, an.unconfined_pressure_ramp(0.0, t, n_terms=400, **kw)), tol)]


def undrained_step(p: dict, stab_factor: float | None = None) -> dict:
    """One tiny backward-Euler step of unconfined compression.

    dt is chosen so that dt c / h^2 = ``dt_ratio`` (default 2.6e-4): the
    near-undrained regime of the callus. The exact pressure is sigma0/3 away
    from a drained-rim boundary layer of width sqrt(c dt) << h, so any
    node-to-node oscillation there is spurious. Returns the checkerboard
    amplitude over nodes more than 3 elements from the rim, the largest of
    |p_(i-1) - 2 p_i + p_(i+1)| / 4 in r and in z and |p00 - p10 + p11 - p01| / 4
    (each equals A for a +-A checkerboard), and min/max p / sigma0 over the
    whole model (exact: 0 <= p <= sigma0/3).
    """
    q = dict(p)
    if stab_factor is not None:
        q["stab_factor"] = stab_factor
    model, g = unconfined_model(q)
    E, nu, k, a, s0 = q["E"], q["nu"], q["k"] * K_SI_TO_MM, q["size"], q["load"]
    _, _, Ha = _lame(E, nu)
    h = a / int(q["grid"])
    dt = q["dt_ratio"] * h * h / (k * Ha)
    res = model.run([dt], [s0 * np.pi * a * a])
    _, _, pp = model.nodal(res.x)
    inner = pp[: g.nr - 2]  # nodes i <= nr-3: more than 3 elements from the rim
    d_r = np.abs(inner[:-2] - 2 * inner[1:-1] + inner[2:]) / 4.0
    d_z = np.abs(inner[:, :-2] - 2 * inner[:, 1:-1] + inner[:, 2:]) / 4.0
    d_rz = np.abs(inner[:-1, :-1] - inner[1:, :-1] + inner[1:, 1:] - inner[:-1, 1:]) / 4.0
    cb = max(d_r.max(), d_z.max() if d_z.size else 0.0, d_rz.max())
    return {"checkerboard": float(cb / s0), "p_min": float(pp.min() / s0),
            "p_max": float(pp.max() / s0)}


def case_undrained(p: dict) -> list[Row]:
    r = undrained_step(p)
    return [Row("undrained_step", "checkerboard amplitude / sigma0", r["checkerboard"], 1e-4,
                value=r["checkerboard"]),
            Row("undrained_step", "-min p / sigma0 (no negative pressure)", max(-r["p_min"], 0.0), 1e-3,
                value=r["p_min"]),
            Row("undrained_step", "max p / sigma0 vs interior sigma0/3",
                abs(r["p_max"] - 1 / 3) / (1 / 3), 0.1, value=r["p_max"], reference=1 / 3)]


DEFAULTS = {
    "E": 1.0, "nu": 0.3, "k": 1e-12, "size": 1.0, "load": 1.0, "ramp_time": 0.5,
    "steps": 400, "grid": 40, "solver": "direct", "stab_factor": 0.25, "tolerance": 0.01,
    "dt_ratio": 2.6e-4,
}
CASES: dict[str, tuple[Callable[[dict], list[Row]], dict]] = {
    "terzaghi": (case_terzaghi, {}),
    "unconfined_creep": (case_unconfined_creep, {"nu": 0.17}),
    "unconfined_ramp": (case_unconfined_ramp, {"nu": 0.17, "k": 1e-14, "steps": 50}),
    "undrained_step": (case_undrained, {"nu": 0.17, "k": 1e-14, "grid": 20}),
}
_TYPES = {"steps": int, "grid": int, "solver": str}


def parse_overrides(items: list[str]) -> dict[str, dict]:
    """``key=value`` / ``case.key=value`` -> {case or '*': {key: value}}."""
    out: dict[str, dict] = {}
    for it in items or []:
        if "=" not in it:
            raise InputError(f"--set {it!r}: expected key=value")
        key, val = it.split("=", 1)
        case, _, name = key.rpartition(".")
        case = case or "*"
        if case != "*" and case not in CASES:
            raise InputError(f"--set {it!r}: unknown case {case!r}; allowed: {', '.join(CASES)}")
        if name not in DEFAULTS:
            raise InputError(f"--set {it!r}: unknown parameter {name!r}; allowed: {', '.join(DEFAULTS)}")
        typ = _TYPES.get(name, float)
        try:
            out.setdefault(case, {})[name] = typ(val)
        except ValueError:
            raise InputError(f"--set {it!r}: {name} must be {typ.__name__}") from None
    return out


def case_params(name: str, overrides: dict[str, dict] | None = None) -> dict:
    overrides = overrides or {}
    p = dict(DEFAULTS)
    p.update(CASES[name][1])
    p.update(overrides.get("*", {}))
    p.update(overrides.get(name, {}))
    return p


def run_cases(names=None, overrides=None) -> list[Row]:
    rows: list[Row] = []
    for name in names or CASES:
        if name not in CASES:
            raise InputError(f"unknown verification case {name!r}; allowed: {', '.join(CASES)}")
        fn, _ = CASES[name]
        p = case_params(name, overrides)
        log.info("verify %s: %s", name, p)
        rows.extend(fn(p))
    return rows


# the large-strain cases (total-Lagrangian formulation): tcallus.verify.large_strain
from .large_strain import LARGE_STRAIN_CASES  # noqa: E402

CASES.update({name: (lambda p, _fn=fn: [Row(**r) for r in _fn(p)], extra)
              for name, (fn, extra) in LARGE_STRAIN_CASES.items()})

# the hexahedral element on its own (3D structured grid): tcallus.verify.column3d
from .column3d import HEX_CASES  # noqa: E402

CASES.update({name: (lambda p, _fn=fn: [Row(**r) for r in _fn(p)], extra)
              for name, (fn, extra) in HEX_CASES.items()})

# the 3D model in bending and torsion (a voxelised cortex tube): tcallus.verify.tube3d
from .tube3d import TUBE_CASES  # noqa: E402

CASES.update({name: (lambda p, _fn=fn: [Row(**r) for r in _fn(p)], extra)
              for name, (fn, extra) in TUBE_CASES.items()})

# the 3D model's symmetry reductions against the full length (tcallus.verify.loads3d)
from .loads3d import REDUCTION_CASES  # noqa: E402

CASES.update({name: (lambda p, _fn=fn: [Row(**r) for r in _fn(p)], extra)
              for name, (fn, extra) in REDUCTION_CASES.items()})
