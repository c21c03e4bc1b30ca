"""The axial fixator in parallel with the callus (loading.fixator_axial_stiffness): the
load share of a spring in parallel with a linear elastic callus, the history columns of a
run, the large-strain form, and the refusals."""
import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing import geometry as geo
from tcallus.linsolve.base import SolverError
from tcallus.poro.dofs import BoundaryConditions
from tcallus.poro.ramp import PoroelasticModel, ramp_history
from test_poro_assembly import contrast_materials


def _platen_model(k_s: float, kinematics: str = "small"):
    """The h = 3 mm callus with the contrast materials, every node drained (a linear
    elastic callus), loaded through a rigid platen with a spring k_s (N/mm) to ground."""
    cm = geo.build_callus_model(h=3.0)
    bc = BoundaryConditions(fix_ur=cm.axis_nodes, fix_uz=cm.symmetry_nodes,
                            drained=np.ones_like(cm.drained_nodes), load_mode="rigid",
                            load_nodes=cm.load_nodes, platen_stiffness=k_s)
    opts = {}
    if kinematics == "large":
        from tcallus.poro.large_strain import model_options

        opts = model_options(Config.default().mechanics)
    return PoroelasticModel(cm.grid, bc, contrast_materials(cm), solver="direct", **opts)


@pytest.mark.parametrize("kinematics", ["small", "large"])
def test_a_spring_in_parallel_takes_its_stiffness_share(kinematics):
    F = 50.0 if kinematics == "large" else 500.0
    t, f = ramp_history(F, 0.5, 2)
    m0 = _platen_model(0.0, kinematics)
    d0 = abs(m0.run(t, f).x[m0.system.dofs.load_dof])
    k_c = F / d0  # the callus's stiffness on the half model's end (N/mm)
    k_s = 0.7 * k_c
    m1 = _platen_model(k_s, kinematics)
    d1 = abs(m1.run(t, f).x[m1.system.dofs.load_dof])
    share = 1.0 - k_s * d1 / F  # the callus's share of the load
    if kinematics == "small":  # linear: exactly k_c / (k_c + k_s)
        assert share == pytest.approx(k_c / (k_c + k_s), abs=1e-6)
    else:  # the callus stiffens with strain: the spring-free secant k_c is only close
        assert share == pytest.approx(k_c / (k_c + k_s), rel=2e-2)
        assert 0.0 < share < 1.0


def test_a_run_reports_the_fixator_force_and_the_callus_share():
    from tcallus.healing.simulation import HealingSimulation

    cfg = Config.default().replace(**{"mechanics.kinematics": "small",
                                      "loading.load_mode": "rigid",
                                      "loading.fixator_axial_stiffness": 2000.0,
                                      "model.element_size": 2.0, "model.origin": "instant"})
    sim = HealingSimulation(cfg)
    state = sim.initial_state()
    r = sim.advance(state)
    assert 0.0 < r.row["callus_load_share"] < 1.0
    assert r.row["fixator_force_n"] == pytest.approx(500.0 * (1 - r.row["callus_load_share"]))
    free = HealingSimulation(cfg.replace(**{"loading.fixator_axial_stiffness": 0.0}))
    r0 = free.advance(free.initial_state())
    assert "callus_load_share" not in r0.row
    assert r.ifs < r0.ifs  # the fixator shields the callus


def test_bad_fixator_input_is_refused_naming_the_keys():
    with pytest.raises(ConfigError, match="loading.fixator_axial_stiffness = 100 needs "
                                          "loading.load_mode = 'rigid'"):
        load_config(overrides=["loading.fixator_axial_stiffness=100"])
    with pytest.raises(ConfigError, match=r"must be >= 0"):
        load_config(overrides=["loading.fixator_axial_stiffness=-1"])
    with pytest.raises(ConfigError, match="matrix-free operators do not include the fixator"):
        load_config(overrides=["loading.fixator_axial_stiffness=100", "loading.load_mode=rigid",
                               "solver.name=mf-mg", "mechanics.kinematics=small"])
    m = _platen_model(10.0)
    with pytest.raises(SolverError, match="platen spring"):
        m.system.step_system(0.05).element_blocks()
    with pytest.raises(ValueError, match="needs load_mode 'rigid'"):
        cm = geo.build_callus_model(h=3.0)
        BoundaryConditions(fix_ur=cm.axis_nodes, fix_uz=cm.symmetry_nodes,
                           drained=cm.drained_nodes, load_faces=cm.load_faces,
                           platen_stiffness=5.0).validate(cm.grid)
