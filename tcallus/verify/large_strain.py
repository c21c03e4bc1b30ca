"""Verification of the large-strain (total-Lagrangian) formulation.

Each function builds a small model with tcallus's grid, boundary conditions and
ramp driver, solves it with :class:`~tcallus.poro.large_strain.LargeStrain` and
returns the measured quantities; the cases at the end turn them into rows
(:class:`~tcallus.verify.cases.Row` fields) for ``tcallus verify`` (the tests
call the same functions):

* ``large_patch``: homogeneous confined compression to stretch 0.9 on a
  non-uniform grid (E = 1 MPa, nu = 0): axial Cauchy stress against the closed
  form (-0.1000 linear, -0.0855 St Venant-Kirchhoff, -0.1056 neo-Hookean),
  nodal displacements against u_z = (stretch - 1) Z, the axial reaction
  against the applied force;
* ``large_small_load``: at 1e-6 of the paper's 500 N on the callus, large = small
  strain (u and p, relative), and the Newton residual ratios at 500 N
  (quadratic convergence);
* ``large_consolidation``: finite-strain confined consolidation against the
  independent method-of-lines reference (:mod:`tcallus.verify.finite_consolidation`),
  and the observed spatial convergence rate.
"""
from __future__ import annotations

import numpy as np

from ..grid import AxisymGrid
from ..poro.assembly import ElementMaterials
from ..poro.dofs import BoundaryConditions
from ..poro.elasticity import lame
from ..poro.hyperelastic import uniaxial_strain_cauchy
from ..poro.large_strain import large_strain_factory
from ..poro.ramp import NewtonOptions, PoroelasticModel, ramp_history
from ..poro.small_strain import LinearSmallStrain
from . import finite_consolidation as fc
from .callus_case import contrast_materials

#: the non-uniform grid of the patch tests (mm)
PATCH_R = np.array([0.0, 0.13, 0.5, 0.62, 1.0])
PATCH_Z = np.array([0.0, 0.21, 0.3, 0.77, 1.0])


def _column_bc(g: AxisymGrid) -> BoundaryConditions:
    faces = np.zeros((g.nr, g.nz), bool)
    faces[:, -1] = True
    return BoundaryConditions(fix_ur=np.ones((g.nr + 1, g.nz + 1), bool),
                              fix_uz=g.boundary_nodes("bottom"), drained=g.boundary_nodes("top"),
                              load_mode="traction", load_faces=faces)


def _formulation(kinematics: str, solid: str, newton: str = "modified"):
    if kinematics == "small":
        return LinearSmallStrain
    return large_strain_factory(solid=solid, newton=newton)


def nodal_internal_forces(model: PoroelasticModel, x: np.ndarray) -> np.ndarray:
    """(n_nodes, 2) internal nodal forces (N, r and z) of the state ``x``, at every node
    (prescribed ones included: their sum over a support is its reaction)."""
    fo = model.formulation
    g = model.grid
    en = g.element_nodes()
    out = np.zeros((g.n_nodes, 2))
    if getattr(fo, "linear", False):
        raise ValueError("nodal_internal_forces: large-strain formulation required")
    fo.residual(x)
    fe = fo.element_array("fs").copy() + fo.element_array("fp").copy()
    act = g.active.ravel()
    for c in range(2):
        np.add.at(out[:, c], en[act].ravel(), fe[act][:, c::2].ravel())
    return out


def large_patch(solid: str, stretch: float = 0.9, E: float = 1.0, nu: float = 0.0,
                kinematics: str = "large") -> dict:
    """Confined compression to ``stretch`` by the dead load that the closed form needs;
    returns the errors of the axial Cauchy stress, the nodal displacements and the
    reaction (module docstring)."""
    g = AxisymGrid(PATCH_R, PATCH_Z)
    bc = _column_bc(g)
    mat = ElementMaterials.uniform(g, E=E, nu=nu, perm=1.0)
    if kinematics == "small":
        lam, mu = lame(E, nu)
        sigma = (lam + 2 * mu) * (stretch - 1)
    else:
        sigma = uniaxial_strain_cauchy(stretch, E, nu, solid)
    nominal = sigma  # confined: P_zz = J sigma_zz / stretch = sigma_zz
    force = -nominal * np.pi * PATCH_R[-1] ** 2
    model = PoroelasticModel(g, bc, mat, solver="direct",
                             formulation=_formulation(kinematics, solid),
                             newton=NewtonOptions(rtol=1e-13, max_iterations=30))
    # two long steps: drained equilibrium (p ~ 1e-12 MPa)
    res = model.run(np.array([1e10, 2e10]), np.array([0.5 * force, force]))
    x = res.x
    ur, uz, p = model.nodal(x)
    R, Z = g.node_coords()
    u_err = float(max(np.abs(ur).max(), np.abs(uz - (stretch - 1) * Z).max()))
    out = {"sigma_reference": sigma, "u_error": u_err, "p_max": float(np.abs(p).max()),
           "newton_iterations": res.newton_iterations}
    if kinematics == "small":
        st = model.stimuli(x)
        lam, mu = mat.lame()
        szz = lam * st["eps_vol"] + 2 * mu * st["eps_zz"] - st["pore_pressure_mpa"]
        out["sigma_zz"] = szz
        out["reaction_error"] = float("nan")
    else:
        sig = model.formulation.cauchy_stress(x)
        out["sigma_zz"] = sig[:, 1, 1]
        f = nodal_internal_forces(model, x)
        reaction = f[g.boundary_nodes("bottom").ravel(), 1].sum()
        out["reaction_error"] = float(abs(-reaction - (-force)) / force)
    out["sigma_error"] = float(np.abs(out["sigma_zz"] - sigma).max())
    return out


def callus_model(kinematics: str, solid: str = "svk", newton: str = "modified", h: float = 3.0,
                 solver: str = "direct", newton_options: NewtonOptions = NewtonOptions()):
    """The callus geometry at element size ``h`` (mm) with granulation tissue in the callus
    (Table 1: E 1 MPa, nu 0.17, k 1e-14 m^4/(N s)), cortex, marrow."""
    from ..healing import geometry as geo

    cm = geo.build_callus_model(h=h)
    g = cm.grid
    mat = contrast_materials(cm)
    bc = BoundaryConditions(fix_ur=cm.axis_nodes, fix_uz=cm.symmetry_nodes,
                            drained=cm.drained_nodes, load_mode="traction",
                            load_faces=cm.load_faces)
    return PoroelasticModel(g, bc, mat, solver=solver,
                            formulation=_formulation(kinematics, solid, newton),
                            newton=newton_options), cm


def small_load_limit(scale: float, solid: str = "svk", h: float = 3.0) -> dict:
    """Relative differences large - small (u, p) at ``scale`` x 500 N on the callus."""
    times, forces = ramp_history(500.0 * scale, 0.5, 4)
    small, _ = callus_model("small", h=h)
    large, _ = callus_model("large", solid, h=h,
                            newton_options=NewtonOptions(rtol=1e-12, max_iterations=30))
    xs = small.run(times, forces).x
    xl = large.run(times, forces).x
    n_u = small.formulation.n_u
    rel = lambda a, b: float(np.linalg.norm(a - b) / np.linalg.norm(b))  # noqa: E731
    return {"u": rel(xl[:n_u], xs[:n_u]), "p": rel(xl[n_u:], xs[n_u:])}


def newton_histories(solid: str = "svk", newton: str = "modified", h: float = 3.0,
                     force: float = 500.0, steps: int = 4) -> list[list[float]]:
    """Relative residuals before each Newton iteration of every ramp step to ``force``."""
    times, forces = ramp_history(force, 0.5, steps)
    model, _ = callus_model("large", solid, newton, h=h,
                            newton_options=NewtonOptions(rtol=1e-9))
    return model.run(times, forces).histories


def observed_orders(histories: list[list[float]], floor: float = 1e-11) -> list[float]:
    """Convergence orders log(r_k+1 / r_k) / log(r_k / r_k-1) over every triple of
    residuals in the asymptotic range (r_k < 0.1, r_k+1 above the round-off ``floor``)."""
    out = []
    for h in histories:
        for a, b, c in zip(h, h[1:], h[2:]):
            if b < 0.1 and c > floor and a > b > c:
                out.append(float(np.log(c / b) / np.log(b / a)))
    return out


def consolidation(cells: int, solid: str = "svk", steps: int = 40, load: float = 0.2,
                  E: float = 1.0, nu: float = 0.3, k: float = 1.0, H: float = 1.0,
                  reference: str = "backward-euler", ref_cells: int = 800,
                  stab_factor: float = 0.25) -> dict:
    """FE column of ``cells`` elements vs the 1D reference: history errors of the top
    settlement and the base pressure (max over time / max of the reference).

    ``reference="backward-euler"``: the reference integrated by backward Euler at the
    FE's own steps (the difference is then the spatial error alone);
    ``"solve_ivp"``: time-converged (the difference includes the FE's time error)."""
    lam, mu = lame(E, nu)
    T = H * H / (k * (lam + 2 * mu))
    t_ramp = 0.1 * T
    times = np.linspace(0.0, 1.0 * T, steps + 1)[1:]

    def traction(t):
        return load * min(t / t_ramp, 1.0)

    g = AxisymGrid(np.array([0.0, 0.1 * H]), np.linspace(0.0, H, cells + 1))
    bc = _column_bc(g)
    mat = ElementMaterials.uniform(g, E=E, nu=nu, perm=k)
    model = PoroelasticModel(g, bc, mat, solver="direct", stab_factor=stab_factor,
                             formulation=_formulation("small" if solid == "linear" else "large",
                                                      solid),
                             newton=NewtonOptions(rtol=1e-12, max_iterations=30))
    area = np.pi * g.r_nodes[-1] ** 2

    def rec(_, x):
        ur, uz, p = model.nodal(x)
        return -uz[0, -1], p[0, 0]

    res = model.run(times, np.array([traction(t) for t in times]) * area, record=rec)
    num = np.array(res.records)
    col = fc.Column(E=E, nu=nu, k=k, H=H, traction=traction, solid=solid, cells=ref_cells)
    ref = col.solve_backward_euler(times) if reference == "backward-euler" \
        else col.solve_ivp(times)
    err = lambda i: float(np.max(np.abs(num[:, i] - ref[:, i])) / np.max(np.abs(ref[:, i])))  # noqa: E731
    return {"settlement": err(0), "base_pressure": err(1), "final_settlement": float(num[-1, 0]),
            "reference_final_settlement": float(ref[-1, 0]), "times": times, "num": num,
            "ref": ref, "newton_iterations": res.newton_iterations}


def observed_rate(errors, cells) -> float:
    """Slope of log(error) against log(h) (np.polyfit, as the existing rate tests)."""
    h = 1.0 / np.asarray(cells, dtype=float)
    return float(np.polyfit(np.log(h), np.log(np.asarray(errors)), 1)[0])


# ----------------------------------------------------------------- verify cases
# Each case returns rows as dicts of the fields of tcallus.verify.cases.Row (case,
# quantity, rel_error, tolerance, value, reference): cases.py makes the Rows.
def Row(case, quantity, rel_error, tolerance, value=None, reference=None) -> dict:  # noqa: N802
    return {"case": case, "quantity": quantity, "rel_error": float(rel_error),
            "tolerance": tolerance, "value": value, "reference": reference}


def case_large_patch(p: dict) -> list[dict]:
    rows = []
    for solid, kin, ref in (("linear", "small", -0.1000), ("svk", "large", -0.0855),
                            ("neo-hookean", "large", -0.1056)):
        r = large_patch(solid, kinematics=kin)
        rows.append(Row("large_patch", f"{solid}: axial Cauchy stress (closed form, 1e-8)",
                        r["sigma_error"] / abs(r["sigma_reference"]), 1e-8,
                        value=float(np.mean(r["sigma_zz"])), reference=r["sigma_reference"]))
        rows.append(Row("large_patch", f"{solid}: closed form vs the 4-digit value",
                        abs(r["sigma_reference"] - ref) / abs(ref), 1e-3,
                        value=r["sigma_reference"], reference=ref))
        rows.append(Row("large_patch", f"{solid}: nodal u vs (stretch - 1) Z", r["u_error"], 1e-8,
                        value=r["u_error"], reference=0.0))
        if kin == "large":
            rows.append(Row("large_patch", f"{solid}: axial reaction vs applied force",
                            r["reaction_error"], 1e-10, value=r["reaction_error"], reference=0.0))
    return rows


def case_large_small_load(p: dict) -> list[dict]:
    rows = []
    for solid in ("svk", "neo-hookean"):
        d = small_load_limit(1e-6, solid)
        rows.append(Row("large_small_load", f"{solid}: 1e-6 x load, u large vs small",
                        d["u"], 1e-6, value=d["u"], reference=0.0))
        rows.append(Row("large_small_load", f"{solid}: 1e-6 x load, p large vs small",
                        d["p"], 1e-6, value=d["p"], reference=0.0))
        orders = observed_orders(newton_histories(solid))
        worst = min(orders) if orders else float("nan")
        rows.append(Row("large_small_load", f"{solid}: 500 N, min Newton order (>= 1.5)",
                        max(0.0, 2.0 - worst) / 2.0, 0.25, value=worst, reference=2.0))
    return rows


def case_large_consolidation(p: dict) -> list[dict]:
    cells = (4, 8, 16)
    errs = [consolidation(n, "svk")["settlement"] for n in cells]
    rate = observed_rate(errs, cells)
    fine = consolidation(16, "svk", steps=160, reference="solve_ivp")
    return [Row("large_consolidation", "svk: settlement vs backward-Euler MOL, 16 cells",
                errs[-1], 5e-3, value=errs[-1]),
            Row("large_consolidation", "svk: observed spatial rate (~2)", abs(rate - 2.0) / 2.0,
                0.15, value=rate, reference=2.0),
            Row("large_consolidation", "svk: settlement vs solve_ivp MOL, 16 cells, 160 steps",
                fine["settlement"], 0.02, value=fine["settlement"])]


LARGE_STRAIN_CASES = {
    "large_patch": (case_large_patch, {}),
    "large_small_load": (case_large_small_load, {}),
    "large_consolidation": (case_large_consolidation, {}),
}
