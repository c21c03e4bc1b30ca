"""Verification cases of the cell models (``tcallus verify``; tests/test_cells_*.py).

Each case returns :class:`~tcallus.verify.cases.Row` s (relative error and
tolerance):

* ``cells_zero_rates``: the proliferation model with s = k = 0 equals the
  diffusion model bit for bit on the paper's callus (max |difference| = 0);
* ``cells_exponential``: no diffusion, constant s and k: the logistic with death
  ``n' = s n (1 - n/n_max) - k n`` (and pure decay ``n' = -k n``) is solved
  exactly per substep, so the error is round-off for any step; with a decaying
  growth factor (s(c(t)) varies within a step) the Lie splitting's error falls
  with the observed order ~1 in the substep;
* ``fisher_kpp``: a front from a saturated source in a 1-D channel (planar
  strip) travels at ``2 sqrt(D s)`` (measured between two times, within 2 %);
* ``growth_factor_steady``: the steady growth factor with decay and production
  on ``[0, a)`` against the analytic 1-D profile
  (:func:`tcallus.healing.proliferation.steady_profile_1d`) and, around the
  axis, the Bessel profile (:func:`~tcallus.healing.proliferation.steady_profile_axisym`),
  both second order in h;
* ``lineages_balance``: total cell number change = origin inflow + divisions -
  deaths, to round-off, over days with every differentiation target.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from ..grid import AxisymGrid
from .cases import Row

log = logging.getLogger(__name__)


def _callus(h: float = 1.0):
    from ..config import Config
    from ..healing import geometry as geo

    c = Config.default().replace({"model.element_size": h})
    m = c.model
    return c, geo.build_callus_model(
        geo.CallusDimensions(**c.geometry_dims_dict()), h=m.element_size, level=m.level,
        far_field_factor=m.far_field_factor, drained=tuple(c.geometry.drained_faces))


def zero_rates_difference(days: int = 5, origin: str = "soft_tissue", h: float = 1.0) -> float:
    """max |n_proliferation - n_diffusion| over ``days`` days with s = k = 0 (growth factor on)."""
    from ..healing.cells import DiffusionCells
    from ..healing.proliferation import ProliferationCells

    config, gm = _callus(h)
    config = config.replace({"model.origin": origin, "cells.model": "proliferation",
                             "cells.proliferation.mitosis_rate": 0.0,
                             "cells.proliferation.basal_rate": 0.0,
                             "cells.proliferation.death_rate": 0.0})
    a = DiffusionCells.from_config(config, gm)
    b = ProliferationCells.from_config(config, gm)
    sa, sb = a.initial_arrays(), b.initial_arrays()
    worst = float(np.max(np.abs(sa["cells"] - sb["cells"])))
    for _ in range(days):
        sa = a.step(sa, 1.0)
        sb = b.step(sb, 1.0)
        worst = max(worst, float(np.max(np.abs(sa["cells"] - sb["cells"]))))
    return worst


def case_zero_rates(p: dict) -> list[Row]:
    d = zero_rates_difference()
    return [Row("cells_zero_rates", "max |n_prolif(s=k=0) - n_diffusion| (bit for bit)", d,
                1e-300, value=d, reference=0.0)]


def _point_solver(reaction_step: float):
    from ..healing.reaction_diffusion import ProliferationSolver

    g = AxisymGrid(np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
    dom = np.ones((1, 2), bool)
    return ProliferationSolver(g, dom, np.zeros((1, 2), bool), planar=True,
                               reaction_step=reaction_step)


def logistic_death(t, n0, s, k, n_max=1.0):
    """Exact n(t) of n' = s n (1 - n/n_max) - k n."""
    r = s - k
    E = np.exp(r * t)
    phi = t if r == 0 else np.expm1(r * t) / r
    return n0 * E / (1.0 + s / n_max * n0 * phi)


def exponential_errors(T: float = 5.0):
    """Relative errors of growth (s = 0.6, k = 0.05, logistic) and of decay (s = 0,
    k = 0.3) after T days, no diffusion, c constant (D_c = decay = 0): round-off."""
    out = {}
    for label, s, k, n0 in (("growth", 0.6, 0.05, 1e-3), ("decay", 0.0, 0.3, 0.8)):
        sol = _point_solver(0.1)
        n = np.full((1, 2), n0)  # constant s: the basal rate, no growth-factor term
        n_new, _ = sol.step(n, np.zeros((1, 2)), T, D=0.0, s0=s, s1=0.0, K=1.0, k=k, D_c=0.0,
                            decay=0.0, production=0.0)
        ex = logistic_death(T, n0, s, k)
        out[label] = float(np.max(np.abs(n_new - ex)) / ex)
    return out


def splitting_order(steps=(0.2, 0.1, 0.05, 0.025), T: float = 4.0):
    """Errors and observed order with a decaying growth factor c = c0 e^{-d t}, k = 0.

    Exact: n = n_max / (1 + (n_max/n0 - 1) e^{-S}), S = s0 t + s1/d ln((K + c0)/(K + c0 e^{-dt})).
    """
    s0, s1, K, d, c0, n0 = 0.1, 1.0, 0.5, 1.0, 2.0, 0.01
    S = s0 * T + s1 / d * math.log((K + c0) / (K + c0 * math.exp(-d * T)))
    ex = 1.0 / (1.0 + (1.0 / n0 - 1.0) * math.exp(-S))
    errs = []
    for rs in steps:
        sol = _point_solver(rs)
        n, _ = sol.step(np.full((1, 2), n0), np.full((1, 2), c0), T, D=0.0, s0=s0, s1=s1, K=K,
                        k=0.0, D_c=0.0, decay=d, production=0.0)
        errs.append(float(abs(n[0, 0] - ex) / ex))
    order = float(np.polyfit(np.log(steps), np.log(errs), 1)[0])
    return errs, order


def case_exponential(p: dict) -> list[Row]:
    e = exponential_errors()
    errs, order = splitting_order()
    return [Row("cells_exponential", "logistic growth with death, no diffusion (exact)",
                e["growth"], 1e-12, value=e["growth"]),
            Row("cells_exponential", "exponential decay n' = -k n (exact)", e["decay"], 1e-12,
                value=e["decay"]),
            Row("cells_exponential", "observed order, decaying growth factor (Lie: 1)",
                abs(order - 1.0), 0.1, value=order, reference=1.0)]


def fisher_front(D: float = 1.0, s: float = 1.0, h: float = 0.25, t1: float = 50.0,
                 t2: float = 100.0):
    """Front speed (mm/day) between t1 and t2 in a planar channel from a source at n_max.

    The front is where n = n_max/2 (linear interpolation between element centres).
    """
    from ..healing.reaction_diffusion import ProliferationSolver

    L = 2.0 * math.sqrt(D * s) * t2 * 1.2 + 20.0
    ne = int(round(L / h))
    z = np.arange(ne + 1) * h - 0.5 * h
    g = AxisymGrid(np.array([0.0, 1.0]), z)
    src = np.zeros((1, ne), bool)
    src[0, 0] = True
    sol = ProliferationSolver(g, np.ones((1, ne), bool), src, planar=True)
    xc = 0.5 * (z[:-1] + z[1:])
    n = np.zeros((1, ne))
    c = np.zeros((1, ne))
    kw = dict(D=D, s0=s, s1=0.0, K=1.0, k=0.0, D_c=0.0, decay=0.0, production=0.0)

    def front(n):
        v = n[0]
        i = int(np.argmax(v < 0.5))
        return xc[i - 1] + (v[i - 1] - 0.5) / (v[i - 1] - v[i]) * h

    n, c = sol.step(n, c, t1, **kw)
    x1 = front(n)
    n, c = sol.step(n, c, t2 - t1, **kw)
    x2 = front(n)
    return (x2 - x1) / (t2 - t1), 2.0 * math.sqrt(D * s)


def case_fisher(p: dict) -> list[Row]:
    v, ref = fisher_front()
    return [Row("fisher_kpp", "front speed vs 2 sqrt(D s) (t = 50..100 d)", abs(v - ref) / ref,
                0.02, value=v, reference=ref)]


def growth_factor_profile_error(h: float = 0.1, a: float = 2.0, L: float = 20.0,
                                D_c: float = 1.0, decay: float = 1.0, P: float = 1.0,
                                days: float = 30.0) -> float:
    """max |c - c_exact| / (P/d) of the steady growth factor on a planar strip [0, L]."""
    from ..healing.proliferation import steady_profile_1d
    from ..healing.reaction_diffusion import ProliferationSolver

    ne = int(round(L / h))
    z = np.arange(ne + 1) * h
    g = AxisymGrid(np.array([0.0, 1.0]), z)
    xc = 0.5 * (z[:-1] + z[1:])
    src = (xc < a)[None, :]  # cells held at n_max there: production P n/n_max = P
    sol = ProliferationSolver(g, np.ones((1, ne), bool), src, planar=True)
    n = np.where(src, 1.0, 0.0)
    c = np.zeros((1, ne))
    _, c = sol.step(n, c, days, D=0.0, s0=0.0, s1=0.0, K=1.0, k=0.0, D_c=D_c, decay=decay,
                    production=P)
    ex = steady_profile_1d(xc, a, D_c, decay, P)
    return float(np.max(np.abs(c[0] - ex)) / (P / decay))


def growth_factor_bessel_error(h: float = 0.1, a: float = 2.0, R: float = 15.0,
                               D_c: float = 1.0, decay: float = 1.0, P: float = 1.0,
                               days: float = 30.0) -> float:
    """max |c - c_exact| / (P/d) of the axisymmetric steady growth factor (r-weighted FV)
    on 0 <= r <= R (no flux at R: ~e^{-R/l} off the unbounded solution), production in r < a."""
    from ..healing.proliferation import steady_profile_axisym
    from ..healing.reaction_diffusion import ProliferationSolver

    ne = int(round(R / h))
    r = np.arange(ne + 1) * h
    g = AxisymGrid(r, np.array([0.0, 1.0]))
    rc = 0.5 * (r[:-1] + r[1:])
    src = (rc < a)[:, None]
    sol = ProliferationSolver(g, np.ones((ne, 1), bool), src)
    n = np.where(src, 1.0, 0.0)
    _, c = sol.step(n, np.zeros((ne, 1)), days, D=0.0, s0=0.0, s1=0.0, K=1.0, k=0.0, D_c=D_c,
                    decay=decay, production=P)
    ex = steady_profile_axisym(rc, a, D_c, decay, P)
    return float(np.max(np.abs(c[:, 0] - ex)) / (P / decay))


def case_growth_factor(p: dict) -> list[Row]:
    e1 = growth_factor_profile_error(0.2)
    e2 = growth_factor_profile_error(0.1)
    order = math.log(e1 / e2) / math.log(2.0)
    b1 = growth_factor_bessel_error(0.2)
    b2 = growth_factor_bessel_error(0.1)
    border = math.log(b1 / b2) / math.log(2.0)
    return [Row("growth_factor_steady", "max |c - c_exact| / (P/d), h = 0.1 mm", e2, 5e-3,
                value=e2),
            Row("growth_factor_steady", "observed order in h (2)", abs(order - 2.0), 0.2,
                value=order, reference=2.0),
            Row("growth_factor_steady", "axisymmetric (Bessel I0/K0), h = 0.1 mm", b2, 5e-3,
                value=b2),
            Row("growth_factor_steady", "axisymmetric: observed order in h (2)",
                abs(border - 2.0), 0.2, value=border, reference=2.0)]


def lineage_balance(days: int = 5, seed: int = 0, moving_origin: bool = True):
    """Worst |delta total - (inflow + divisions - deaths)| / total over ``days`` days on
    the callus, with random rule codes each day (every differentiation target)."""
    from ..healing.lineages import LineageCells
    from ..healing.materials import TissueHistory
    from ..healing.tissues import DIFFERENTIATED_CODES

    config, gm = _callus(1.0)
    config = config.replace({"model.origin": "all", "cells.model": "lineages",
                             "cells.moving_origin": moving_origin})
    model = LineageCells.from_config(config, gm)
    hist = TissueHistory(gm.grid.n_elements, 3)
    arrays = dict(model.initial_arrays())
    rng = np.random.default_rng(seed)
    codes = np.array([int(c) for c in DIFFERENTIATED_CODES])
    worst = 0.0
    for _ in range(days):
        hist.push(rng.choice(codes, gm.grid.n_elements))
        arrays.update({"history." + k: v for k, v in hist.arrays.items()})
        before = model.total(arrays)
        arrays.update(model.step(arrays, 1.0))
        after = model.total(arrays)
        b = model.balance_log[-1]
        expected = b["pinned"] + b["origin_flux"] + b["divisions"] - b["deaths"]
        worst = max(worst, abs((after - before) - expected) / after)
    return worst, arrays


def case_lineages(p: dict) -> list[Row]:
    w, _ = lineage_balance()
    return [Row("lineages_balance", "|dN - (inflow + divisions - deaths)| / N", w, 1e-12,
                value=w)]


#: name -> (case function, parameters) as in :data:`tcallus.verify.cases.CASES`
CELL_CASES = {
    "cells_zero_rates": (case_zero_rates, {}),
    "cells_exponential": (case_exponential, {}),
    "fisher_kpp": (case_fisher, {}),
    "growth_factor_steady": (case_growth_factor, {}),
    "lineages_balance": (case_lineages, {}),
}
