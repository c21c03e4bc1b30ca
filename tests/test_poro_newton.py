"""The formulation seam and the Newton driver of the ramp (tcallus.poro.ramp)."""
import numpy as np
import pytest
import scipy.sparse as sp

from tcallus.linsolve.base import SolverError, StepSystem
from tcallus.linsolve.direct.solver import DirectSolver
from tcallus.poro.assembly import ElementMaterials
from tcallus.poro.formulation import Formulation, Residual
from tcallus.poro.ramp import NewtonOptions, PoroelasticModel, ramp_history
from tcallus.poro.small_strain import LinearSmallStrain
from test_poro_assembly import callus_case

TIMES, FORCES = ramp_history(500.0, 0.5, 4)


@pytest.fixture(scope="module")
def case():
    return callus_case(3.0)


def test_linear_formulation_one_iteration_per_step_one_factorisation_per_day(case):
    cm, bc, mat = case
    solver = DirectSolver()
    model = PoroelasticModel(cm.grid, bc, mat, solver=solver)
    res = model.run(TIMES, FORCES)
    assert res.newton_iterations == [1] * len(TIMES)
    assert len(res.residuals) == len(TIMES) and max(res.residuals) < 1e-10
    assert solver.stats["setups"] == 1 and solver.stats["solves"] == len(TIMES)
    softer = ElementMaterials(mat.E * 0.5, mat.nu, mat.perm, mat.porosity)
    model.set_materials(softer)  # the next day
    res = model.run(TIMES, FORCES)
    assert res.newton_iterations == [1] * len(TIMES)
    assert solver.stats["setups"] == 2 and solver.stats["solves"] == 2 * len(TIMES)


def test_first_newton_iterate_is_the_linear_solve_bit_for_bit(case):
    """The driver's result equals the former single solve per step exactly."""
    cm, bc, mat = case
    model = PoroelasticModel(cm.grid, bc, mat, solver="direct")
    states = model.run(TIMES, FORCES, record=lambda t, x: x.copy()).records
    system, unit = model.system, model._unit_load
    ref = DirectSolver()
    x, x_prev, t_old = np.zeros(system.n), None, 0.0
    for t, F, got in zip(TIMES, FORCES, states):
        ref.prepare(system, t - t_old)
        x_prev, x, t_old = x, ref.solve(system.rhs(F * unit, x)), t
        assert np.array_equal(got, x)


def test_newton_tolerances_are_parameters(case):
    cm, bc, mat = case
    with pytest.raises(ValueError, match="rtol"):
        NewtonOptions(rtol=0.0)
    with pytest.raises(ValueError, match="max_iterations"):
        NewtonOptions(max_iterations=0)
    model = PoroelasticModel(cm.grid, bc, mat, solver="direct",
                             newton=NewtonOptions(rtol=1e-30, max_iterations=3))
    with pytest.raises(SolverError, match="Newton: no convergence in 3 iterations"):
        model.run(TIMES[:1], FORCES[:1])


class CubicSolid(Formulation):
    """A fake nonlinear formulation: the linear one plus a cubic spring c u^3 on
    every displacement unknown, R(x) = b - A x - c u^3, K_T = A + 3 c diag(u^2):
    its tangent changes at every iterate."""

    def __init__(self, system, unit_load, c):
        self.lin = LinearSmallStrain(system, unit_load)
        self.c = c
        self.keys = set()
        self._count = 0

    n_u = property(lambda self: self.lin.n_u)
    n = property(lambda self: self.lin.n)

    def begin_step(self, x_n, dt, force):
        self.lin.begin_step(x_n, dt, force)

    def residual(self, x):
        base = self.lin.residual(x)
        if x is None:
            return base
        cu3 = self.c * x[:self.n_u] ** 3
        r = base.r.copy()
        r[:self.n_u] -= cu3
        return Residual(r, base.scale_u + float(np.linalg.norm(cu3)), base.scale_p)

    def tangent(self, x):
        st = self.lin.tangent(x)
        if x is not None and x[:self.n_u].any():
            self._count += 1
            st = StepSystem(K=(st.K + sp.diags(3 * self.c * x[:self.n_u] ** 2)).tocsr(), Q=st.Q,
                            C=st.C, hints=st.hints, schur_mass=st.schur_mass,
                            structure=st.structure, version=("cubic", self._count), dt=st.dt)
        self.keys.add(st.key)
        return st

    def stimuli(self, x, velocity="interstitial"):
        return self.lin.stimuli(x, velocity)


def test_a_changing_tangent_triggers_refactorisation_and_newton_converges(case):
    cm, bc, mat = case
    lin = PoroelasticModel(cm.grid, bc, mat, solver="direct")
    u_max = np.abs(lin.run(TIMES, FORCES).x[:lin.system.dofs.n_u]).max()
    k_typ = np.median(lin.system.K.diagonal())
    c = 0.5 * k_typ / u_max ** 2  # the cubic term: ~half the linear stiffness at the peak
    solver = DirectSolver()
    model = PoroelasticModel(cm.grid, bc, mat, solver=solver,
                             formulation=lambda s, f: CubicSolid(s, f, c),
                             newton=NewtonOptions(rtol=1e-10))
    res = model.run(TIMES, FORCES)
    form = model.formulation
    assert all(k >= 3 for k in res.newton_iterations[1:]), res.newton_iterations
    assert max(res.residuals) <= 1e-10
    # one setup per distinct tangent: refactorised within the steps
    assert solver.stats["setups"] == len(form.keys) > len(TIMES)
    assert solver.stats["solves"] == sum(res.newton_iterations)
    assert np.abs(res.x[:form.n_u]).max() < u_max  # the cubic spring stiffens the solid


def test_the_healing_history_reports_newton_iterations():
    from tcallus.healing.simulation import HealingSimulation
    from test_healing import coarse

    steps = coarse().loading.ramp_steps
    sim = HealingSimulation(coarse(**{"model.origin": "soft_tissue",
                                      "mechanics.kinematics": "small"}))
    row = sim.advance(sim.initial_state()).row
    assert row["newton_iterations"] == steps  # linear: one per ramp step
    sim = HealingSimulation(coarse(**{"model.origin": "soft_tissue"}))  # large strain
    row = sim.advance(sim.initial_state()).row
    assert steps < row["newton_iterations"] <= 3 * steps
