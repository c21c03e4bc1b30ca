"""Large-strain (total-Lagrangian) formulation: tangent, limits, patch tests, Newton,
finite-strain consolidation, invariants, step cutting (tcallus.poro.large_strain)."""
import logging

import numpy as np
import pytest

from tcallus.kernel_arrays import host
from tcallus.linsolve.base import SolverError
from tcallus.poro import hyperelastic as hy
from tcallus.poro.large_strain import LargeStrain, large_strain_factory
from tcallus.poro.ramp import NewtonOptions, ramp_history
from tcallus.verify import large_strain as vl

#: the solid laws, the neo-Hookean one in the second tier (--runslow) for the two
#: longest checks: SVK runs in the default tier, both in CI
SOLIDS_NH_SLOW = [pytest.param(s, marks=pytest.mark.slow) if s == "neo-hookean" else s
                  for s in hy.SOLIDS]


# ------------------------------------------------------------------ solid laws
@pytest.mark.parametrize("solid", hy.SOLIDS)
def test_material_tangent_is_the_derivative_of_pk2(solid):
    """dS = (dS/dE) : dE along random perturbations of F (central differences)."""
    rng = np.random.default_rng(1)
    F = np.eye(3) + 0.2 * rng.standard_normal((3, 3))
    lam, mu = 0.4, 0.7
    Ct = hy.material_tangent(F, lam, mu, solid)
    for _ in range(3):
        dF = 1e-6 * rng.standard_normal((3, 3))
        dS = (hy.pk2(F + dF, lam, mu, solid) - hy.pk2(F - dF, lam, mu, solid)) / 2
        dE = (hy.green_lagrange(F + dF) - hy.green_lagrange(F - dF)) / 2
        pred = np.einsum("IJKL,KL->IJ", Ct, dE)
        assert np.abs(dS - pred).max() < 1e-6 * np.abs(pred).max()


def test_closed_form_confined_stresses_are_the_issue_numbers():
    assert hy.uniaxial_strain_cauchy(0.9, 1.0, 0.0, "svk") == pytest.approx(-0.0855, abs=1e-12)
    assert hy.uniaxial_strain_cauchy(0.9, 1.0, 0.0, "neo-hookean") == pytest.approx(
        -0.1056, abs=1e-4)
    F = np.diag([1.0, 0.9, 1.0])
    for solid in hy.SOLIDS:
        assert hy.cauchy(F, 0.0, 0.5, solid)[1, 1] == pytest.approx(
            hy.uniaxial_strain_cauchy(0.9, 1.0, 0.0, solid), abs=1e-14)
    with pytest.raises(ValueError, match="rubber"):
        hy.pk2(F, 0.0, 0.5, "rubber")


# ---------------------------------------------------------------- the element
@pytest.fixture(scope="module")
def callus_state():
    """The 500 N small-strain state of the coarse callus (as a large-strain iterate)."""
    small, _ = vl.callus_model("small")
    times, forces = ramp_history(500.0, 0.5, 4)
    return small.run(times, forces).x


@pytest.mark.parametrize("solid", SOLIDS_NH_SLOW)
def test_tangent_matches_finite_differences_of_the_residual(callus_state, solid):
    """The exact (non-symmetric) tangent against central differences of R at a
    large-strain state (gap strains ~ 20 %, pressures ~ 1 MPa)."""
    model, _ = vl.callus_model("large", solid)
    fo = model.formulation
    x = callus_state
    x_n = 0.7 * x  # a previous state: J - J_n and the Darcy term both active
    fo.begin_step(x_n, 0.125, 500.0)
    fo.tangent(x)
    A = fo.exact_operator()
    rng = np.random.default_rng(0)
    d = rng.standard_normal(fo.n) * np.abs(x).max() * 1e-6
    fd = -(fo.residual(x + d).r - fo.residual(x - d).r) / 2
    ad = A(d)
    n_u = fo.n_u
    for blk in (slice(0, n_u), slice(n_u, None)):
        assert np.linalg.norm(fd[blk] - ad[blk]) < 1e-8 * np.linalg.norm(ad[blk])


def test_tangent_at_zero_is_the_small_strain_matrix():
    model, _ = vl.callus_model("large")
    small, _ = vl.callus_model("small")
    fo = model.formulation
    fo.begin_step(np.zeros(fo.n), 0.125, 0.0)
    st = fo.tangent(np.zeros(fo.n))
    ss = small.system.step_system(0.125)
    for name in "KQC":
        a, b = getattr(st, name), getattr(ss, name)
        assert np.array_equal(a.indices, b.indices) and np.array_equal(a.indptr, b.indptr)
        assert abs(a - b).max() <= 1e-14 * abs(b).max()
    assert (st.matrix() != ss.matrix()).nnz == 0 or \
        abs(st.matrix() - ss.matrix()).max() <= 1e-14 * abs(ss.matrix()).max()


@pytest.mark.parametrize("solid", hy.SOLIDS)
def test_small_load_limit_is_the_small_strain_solution(solid):
    """large = small to 1e-6 at 1e-6 x 500 N; the difference is the geometric and
    material non-linearity, linear in the load (x10 per decade): measured
    (u) 5.8e-6 (SVK) and 1.9e-5 (neo-Hookean) at 1e-4 x load, 5.8e-7 / 1.9e-6 at
    1e-5, 5.8e-8 / 1.9e-7 at 1e-6."""
    d6 = vl.small_load_limit(1e-6, solid)
    d5 = vl.small_load_limit(1e-5, solid)
    assert d6["u"] < 1e-6 and d6["p"] < 1e-6
    for k in ("u", "p"):  # first order in the load: not a discretisation mismatch
        assert 8.0 < d5[k] / d6[k] < 12.0


# --------------------------------------------------------------- patch tests
@pytest.mark.parametrize("solid,kin,ref", [("linear", "small", -0.1000),
                                           ("svk", "large", -0.0855),
                                           ("neo-hookean", "large", -0.1056)])
def test_confined_compression_patch_on_a_non_uniform_grid(solid, kin, ref):
    r = vl.large_patch(solid, kinematics=kin)
    assert r["sigma_reference"] == pytest.approx(ref, abs=1e-4)
    assert r["sigma_error"] < 1e-8
    assert r["u_error"] < 1e-8
    if kin == "large":
        assert r["reaction_error"] < 1e-10


@pytest.mark.parametrize("solid", hy.SOLIDS)
def test_confined_patch_with_poisson_ratio(solid):
    r = vl.large_patch(solid, nu=0.3)
    assert r["sigma_error"] < 1e-8 * abs(r["sigma_reference"]) + 1e-12
    assert r["u_error"] < 1e-8


# ------------------------------------------------------------------- Newton
@pytest.mark.parametrize("solid", hy.SOLIDS)
@pytest.mark.parametrize("newton", ["full", "modified"])
def test_newton_converges_quadratically_at_500_N(solid, newton, caplog):
    with caplog.at_level(logging.DEBUG, logger="tcallus.poro.ramp"):
        hist = vl.newton_histories(solid, newton)
    orders = vl.observed_orders(hist)
    assert len(orders) >= 3
    # measured orders 1.55 .. 2.54; r_k+1 / r_k^2 <= 1.2 (the 3-point order estimate
    # is low when one step's constant is small: 1.2e-2 -> 5.1e-6 -> 3.0e-11)
    assert min(orders) > 1.5, orders
    for h in hist:
        assert all(b <= 2.0 * a * a for a, b in zip(h, h[1:]) if a < 0.1 and b > 1e-11)
    assert "convergence order" in caplog.text   # the residual ratios are logged


# ------------------------------------------------------- finite-strain consolidation
@pytest.mark.parametrize("solid", SOLIDS_NH_SLOW)
def test_finite_strain_consolidation_converges_at_second_order(solid):
    """Settlement and base pressure histories of a 0.2 MPa ramp on E = 1 MPa (17 %
    final strain) against the independent MOL reference at the same backward-Euler
    steps: measured rates 2.04 / 1.97 (SVK), 1.99 / 1.98 (neo-Hookean)."""
    cells = (4, 8, 16)
    res = [vl.consolidation(n, solid, ref_cells=400) for n in cells]
    for key in ("settlement", "base_pressure"):
        errs = [r[key] for r in res]
        assert errs[-1] < 3e-3
        assert vl.observed_rate(errs, cells) == pytest.approx(2.0, abs=0.2)
    # and the large-strain answer is not the small-strain one (the test has teeth)
    lin = vl.consolidation(16, "linear", ref_cells=400)
    assert abs(lin["final_settlement"] - res[-1]["final_settlement"]) > 0.01


def test_consolidation_against_solve_ivp_reference():
    r = vl.consolidation(16, "svk", steps=160, reference="solve_ivp", ref_cells=400)
    assert r["settlement"] < 0.01 and r["base_pressure"] < 0.02   # measured 0.0069, 0.0086


# --------------------------------------------------------------- invariants
def test_axial_reaction_equals_applied_force_and_fluid_volume_balance():
    """At 500 N on the callus: the support reaction equals the load to 1e-10 and the
    solid volume change equals the fluid volume expelled through the drained nodes
    (their consistent nodal fluxes, Darcy + the stabilisation term, which on this
    coarse grid carries most of it, summed over the backward-Euler steps)."""
    times, forces = ramp_history(500.0, 0.5, 4)
    model, cm = vl.callus_model("large", newton_options=NewtonOptions(rtol=1e-12,
                                                                      max_iterations=30))
    fo = model.formulation
    g = model.grid
    states = model.run(times, forces, record=lambda t, x: x.copy()).records
    x = states[-1]
    f = vl.nodal_internal_forces(model, x)
    reaction = f[cm.symmetry_nodes.ravel(), 1].sum()
    assert abs(reaction - forces[-1]) <= 1e-10 * forces[-1]
    # volume balance: sum over every pressure node of the mass equation telescopes
    expelled = 0.0
    x_old, t_old = np.zeros(fo.n), 0.0
    for t, F, xs in zip(times, forces, states):
        fo.begin_step(x_old, t - t_old, F)
        fo.residual(xs)
        mj = fo.element_array("mj").copy()
        md = fo.element_array("md").copy()
        act = g.active.ravel()
        en = g.element_nodes()
        # the stabilisation term L (p - p_n) is a flux too: its rows at the drained nodes
        _, _, pn = model.system.dofs.scatter(x_old, g)
        _, _, pc = model.system.dofs.scatter(xs, g)
        Le = host(model.system._Le)
        stab = np.einsum("eab,eb->ea", Le, (pc - pn)[en])
        node = np.zeros(g.n_nodes)
        np.add.at(node, en[act].ravel(), (mj + md + stab)[act].ravel())
        drained = cm.drained_nodes.ravel() & g.active_nodes().ravel()
        expelled -= node[drained].sum()
        x_old, t_old = xs, t
    fo.begin_step(np.zeros(fo.n), 1.0, 0.0)
    fo.residual(x)
    dV = fo.element_array("mj").copy().sum()  # int (J - 1) dV0 (x_n = 0)
    assert dV < 0
    assert abs(dV + expelled) <= 1e-8 * abs(dV)


# ----------------------------------------------------------- failure handling
def test_inverted_elements_cut_the_step_then_stop_naming_the_element(caplog):
    model, _ = vl.callus_model("large")
    model.max_step_cuts = 2
    with caplog.at_level(logging.WARNING, logger="tcallus.poro.ramp"):
        with pytest.raises(SolverError) as exc:
            model.run(np.array([0.5]), np.array([5e4]))
    msg = str(exc.value)
    assert "after 2 step cuts" in msg and "element (" in msg and "r = " in msg and "z = " in msg
    assert caplog.text.count("cut in half") == 2


def test_bad_options_name_the_key():
    model, _ = vl.callus_model("small")
    for kw, key in (({"solid": "rubber"}, "mechanics.solid"), ({"newton": "x"}, "mechanics.newton"),
                    ({"stimulus_strain": "x"}, "mechanics.stimulus_strain")):
        with pytest.raises(ValueError, match=key):
            LargeStrain(model.system, model._unit_load, **kw)
    with pytest.raises(ValueError, match="max_step_cuts"):
        vl.PoroelasticModel(model.grid, model.system.bc, model.system.materials,
                            max_step_cuts=-1)


# ------------------------------------------------------------------ stimuli
def test_large_strain_stimuli_have_the_small_strain_keys_and_limit(callus_state):
    small, _ = vl.callus_model("small")
    large, _ = vl.callus_model("large", newton_options=NewtonOptions(rtol=1e-12))
    times, forces = ramp_history(500.0 * 1e-6, 0.5, 4)
    xs = small.run(times, forces).x
    xl = large.run(times, forces).x
    ss, sl = small.stimuli(xs), large.stimuli(xl)
    assert set(ss) == set(sl)
    act = small.grid.active.ravel()
    for k in ("octahedral_shear_strain", "eps_vol", "pore_pressure_mpa",
              "hydrostatic_stress_mpa", "darcy_flux_um_s"):
        a, b = sl[k][act], ss[k][act]
        assert np.abs(a - b).max() <= 1e-5 * np.abs(b).max(), k
    # at 500 N: logarithmic vs Green-Lagrange differ, velocity uses the current porosity
    fo = large.formulation
    big = large.run(*ramp_history(500.0, 0.5, 4)).x
    gl = fo.stimuli(big)
    fo.stimulus_strain = "logarithmic"
    ln = fo.stimuli(big)
    fo.stimulus_strain = "green-lagrange"
    assert np.abs(gl["octahedral_shear_strain"] - ln["octahedral_shear_strain"]).max() > 1e-3
    F, _, _ = fo.centroid_kinematics(big)
    J = np.linalg.det(F)
    phi = 1 - (1 - large.system.materials.porosity) / J
    np.testing.assert_allclose(gl["interstitial_velocity_um_s"][act],
                               gl["darcy_flux_um_s"][act] / phi[act])


def test_factory_passes_options():
    model, _ = vl.callus_model("small")
    fo = large_strain_factory(solid="neo-hookean", newton="modified")(model.system,
                                                                     model._unit_load)
    assert fo.solid == "neo-hookean" and fo.newton == "modified"


# ------------------------------------------------------ config, preflight, the healing loop
def test_bad_mechanics_value_stops_before_any_computation(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "tcallus.cli", "run", "--set",
                        "mechanics.solid=rubber", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    for w in ("mechanics.solid", "rubber", "svk", "neo-hookean"):
        assert w in r.stderr, r.stderr
    assert not (out / "history.csv").exists()


def test_preflight_predicts_the_large_strain_cost():
    from tcallus.config import load_config
    from tcallus.errors import InputError
    from tcallus.io import preflight

    small = preflight.predict(load_config(None, ["mechanics.kinematics=small"]))
    large = preflight.predict(load_config(None, []))  # the default
    assert large == preflight.predict(load_config(None, ["mechanics.kinematics=large"]))
    # measured at level 0: a large-strain day 3-3.5x a small-strain day
    assert 2 * small.seconds < large.seconds < 20 * small.seconds
    with pytest.raises(InputError, match="runtime.max_hours"):
        preflight.check_run(load_config(None, ["mechanics.kinematics=large",
                                               "runtime.max_hours=0.01"]))


def test_healing_day_in_large_strain_uses_the_formulation():
    from tcallus.config import load_config
    from tcallus.healing.simulation import HealingSimulation

    days = {}
    for kin in ("small", "large"):
        sim = HealingSimulation(load_config(None, [f"mechanics.kinematics={kin}",
                                                   "model.origin=soft_tissue"]))
        r = sim.advance(sim.initial_state())
        days[kin] = r
        assert isinstance(sim.poro.formulation, LargeStrain) == (kin == "large")
    # large strain (the default, neo-Hookean) softens the day-0 IFS (measured 0.1804
    # small, 0.1534 neo-Hookean, 0.1495 SVK: the paper reports ~0.15)
    assert days["small"].ifs == pytest.approx(0.1804, abs=5e-4)
    assert days["large"].ifs == pytest.approx(0.1534, abs=5e-4)
    assert set(days["small"].fields) == set(days["large"].fields)


def test_day_to_day_predictor_saves_newton_iterations_not_accuracy():
    """The second day of the same ramp starts each step from the extrapolation plus
    yesterday's extrapolation error: with changed materials it needs fewer Newton
    iterations and gives a fresh model's answer to the Newton tolerance."""
    from tcallus.poro.assembly import ElementMaterials

    times, forces = ramp_history(500.0, 0.5, 4)
    model, _ = vl.callus_model("large")
    fo = model.formulation
    fo.newton_rtol = model.newton.rtol
    model.run(times, forces)                        # day 1 fills the memory
    m = model.system.materials
    soft = m.E < 10.0
    E2 = np.where(soft & (m.E > 0), 1.2 * m.E, m.E)  # the callus stiffens by 20 %
    mats = ElementMaterials(E2, m.nu, m.perm, m.porosity)
    model.set_materials(mats)
    day2 = model.run(times, forces)
    assert fo.stats["predictor_choice"][1] >= 3      # the remembered start was chosen
    fresh, _ = vl.callus_model("large")
    fresh.formulation.predict_from_memory = False
    fresh.set_materials(mats)
    ref = fresh.run(times, forces)
    assert sum(day2.newton_iterations) < sum(ref.newton_iterations)
    n_u = fo.n_u
    for sl in (slice(0, n_u), slice(n_u, None)):
        err = np.linalg.norm(day2.x[sl] - ref.x[sl]) / np.linalg.norm(ref.x[sl])
        assert err < 1e-6, err  # measured 3.5e-9 (u), 1.8e-9 (p)


@pytest.mark.parametrize("refactor_iterations,expect", [(1000, "one"), (0, "every")])
def test_modified_newton_keeps_one_factorisation_across_the_ramp_steps(refactor_iterations,
                                                                       expect):
    """newton = modified (default per_step=False): one factorisation for all the ramp
    steps unless a GMRES solve needs more than refactor_iterations (0: every tangent
    after a solve refactorises, also the next step's first: the request is not lost
    at the step boundary); the answer is that of per-step factorisations."""
    times, forces = ramp_history(500.0, 0.5, 4)
    model, _ = vl.callus_model("large")
    fo = model.formulation
    assert fo.per_step is False
    fo.refactor_iterations = refactor_iterations
    st = model.solver.stats
    r = model.run(times, forces)
    tangents = fo.stats["tangents"]
    if expect == "one":
        assert st["setups"] == 1 < tangents
    else:
        assert st["setups"] == tangents
    ref, _ = vl.callus_model("large")
    ref.formulation.per_step = True
    x = ref.run(times, forces).x
    assert np.linalg.norm(r.x - x) <= 1e-6 * np.linalg.norm(x)


def test_resume_from_a_checkpoint_is_exact_in_large_strain():
    """The day-to-day predictor's memory is part of the checkpointed state: 3 days,
    checkpoint, a fresh simulation restored from it, day 4 gives the uninterrupted day 4
    bit for bit (before, the resumed day differed by ~3e-7: the memory was lost)."""
    from tcallus.config import load_config
    from tcallus.healing.simulation import MEMORY_PREFIX, HealingSimulation
    from tcallus.io.checkpoint import checkpoint_arrays, restore_arrays

    cfg = load_config(None, ["mechanics.kinematics=large", "model.origin=soft_tissue",
                             "model.element_size=1.25"])
    sim = HealingSimulation(cfg)
    state = sim.initial_state()
    assert any(k.startswith(MEMORY_PREFIX) for k in state.arrays)
    for _ in range(3):
        sim.advance(state)
    saved = checkpoint_arrays(state, cfg.hash())
    assert saved[MEMORY_PREFIX + "valid"].all()  # every ramp step remembered
    whole = sim.advance(state)

    fresh = HealingSimulation(cfg)
    resumed_state = fresh.initial_state()
    restore_arrays(resumed_state, saved, "test")
    resumed_state.day = int(saved["day"])
    resumed_state.ifs_log = list(saved["ifs_log"])
    resumed_state.fraction_log = [np.array(r) for r in saved["fraction_log"]]
    resumed = fresh.advance(resumed_state)
    assert resumed.day == whole.day == 3
    assert resumed.ifs == whole.ifs
    for name in ("octahedral_shear_strain", "fluid_velocity_um_s", "u_z", "p"):
        np.testing.assert_array_equal(resumed.fields[name], whole.fields[name])
    assert resumed.row["newton_iterations"] == whole.row["newton_iterations"]


def test_small_strain_state_has_no_mechanics_memory():
    from tcallus.config import load_config
    from tcallus.healing.simulation import MEMORY_PREFIX, HealingSimulation

    sim = HealingSimulation(load_config(None, ["model.element_size=2.0",
                                               "mechanics.kinematics=small"]))
    assert not any(k.startswith(MEMORY_PREFIX) for k in sim.initial_state().arrays)


def test_single_precision_preconditioner_gives_the_double_answer(caplog):
    """preconditioner_precision = single (default): GMRES on the exact tangent with the
    factor rounded to float32 converges to the same Newton answer as with the double
    factor, in the same Newton iterations; a GMRES failure with it is repeated in
    double (logged), with the same answer."""
    times, forces = ramp_history(500.0, 0.5, 4)
    runs = {}
    for prec in ("single", "double"):
        model, _ = vl.callus_model("large")
        model.formulation.preconditioner_precision = prec
        runs[prec] = (model.run(times, forces), model)
    (rs, ms), (rd, md) = runs["single"], runs["double"]
    assert ms.formulation.preconditioner_precision == "single"
    assert rs.newton_iterations == rd.newton_iterations
    assert np.linalg.norm(rs.x - rd.x) <= 1e-6 * np.linalg.norm(rd.x)
    assert ms.formulation.stats["single_fallbacks"] == 0
    # a broken single-precision preconditioner: every GMRES solve falls back to double
    model, _ = vl.callus_model("large")
    solver = model.solver
    orig = solver.precondition

    def broken(v, single=False):
        return np.zeros_like(v) if single else orig(v, single=False)

    solver.precondition = broken
    with caplog.at_level(logging.WARNING, logger="tcallus.poro.large_strain"):
        rb = model.run(times, forces)
    assert model.formulation.stats["single_fallbacks"] == sum(rb.newton_iterations)
    assert "single-precision factor failed" in caplog.text
    assert np.linalg.norm(rb.x - rd.x) <= 1e-6 * np.linalg.norm(rd.x)


def test_bad_preconditioner_precision_names_the_key():
    model, _ = vl.callus_model("small")
    with pytest.raises(ValueError, match="mechanics.preconditioner_precision='half'.*single"):
        LargeStrain(model.system, model._unit_load, preconditioner_precision="half")


def _stimuli_generic(fo, x):
    """The large-strain stimuli by the generic 3 x 3 forms (einsum, eigh, det, inv and
    the Cauchy stress of tcallus.poro.hyperelastic): the reference of the closed forms
    of LargeStrain.stimuli."""
    from tcallus.poro.hyperelastic import green_lagrange
    from tcallus.poro.stimuli import octahedral_shear_strain

    m = fo.system.materials
    act = fo.system.grid.active.ravel()
    F, p, gP = fo.centroid_kinematics(x)
    if fo.stimulus_strain == "green-lagrange":
        Em = green_lagrange(F)
    else:
        C = np.einsum("...kI,...kJ->...IJ", F, F)
        w, V = np.linalg.eigh(C)
        Em = np.einsum("...ik,...k,...jk->...ij", V, 0.5 * np.log(w), V)
    Em[~act] = 0.0
    e = np.sort(np.linalg.eigvalsh(Em), axis=1)[:, ::-1]
    J = np.linalg.det(F)
    gx = np.einsum("eJi,eJ->ei", np.linalg.inv(F[:, :2, :2]), gP)
    q = m.perm[:, None] * gx
    darcy = np.where(act, np.hypot(q[:, 0], q[:, 1]) * 1e3, 0.0)
    phi = 1.0 - (1.0 - m.porosity) / np.where(act, J, 1.0)
    sig = fo.cauchy_stress(x)
    return {"eps_rr": Em[:, 0, 0], "eps_zz": Em[:, 1, 1], "eps_tt": Em[:, 2, 2],
            "eps_rz": Em[:, 0, 1], "eps_1": e[:, 0], "eps_2": e[:, 1], "eps_3": e[:, 2],
            "eps_vol": np.trace(Em, axis1=1, axis2=2),
            "octahedral_shear_strain": octahedral_shear_strain(*e.T),
            "darcy_flux_um_s": darcy,
            "interstitial_velocity_um_s": np.where(act, darcy / phi, 0.0),
            "pore_pressure_mpa": p,
            "hydrostatic_stress_mpa": np.where(act, np.trace(sig, axis1=1, axis2=2) / 3, 0.0)}


@pytest.mark.parametrize("solid", hy.SOLIDS)
@pytest.mark.parametrize("strain", ["green-lagrange", "logarithmic"])
def test_closed_form_stimuli_are_the_generic_ones(solid, strain):
    """LargeStrain.stimuli's closed forms for the axisymmetric F against the generic
    3 x 3 tensor algebra, at the 500 N state (gap strains ~0.2) and at a tiny load
    (strains ~1e-7: the logarithm's interpolation near equal eigenvalues)."""
    model, _ = vl.callus_model("large", solid=solid)
    fo = model.formulation
    fo.stimulus_strain = strain
    act = model.grid.active.ravel()
    lam, mu = model.system.materials.lame()
    # F = I + H carries H to 1e-16 absolute in both forms: a stress floor of ~eps x
    # the cortex's modulus (2e4 MPa), 5.7e-13 MPa measured at the tiny load
    stress_floor = 16 * np.finfo(float).eps * np.max((lam + 2 * mu)[act])
    for load in (500.0, 500.0 * 1e-6):
        x = model.run(*ramp_history(load, 0.5, 4)).x
        new, ref = fo.stimuli(x), _stimuli_generic(fo, x)
        assert set(ref) <= set(new)
        for k, r in ref.items():
            scale = max(np.abs(r[act]).max(), 1e-300)
            # strains: both carry F's round-off, eps absolute (1.9e-16 measured)
            floor = stress_floor if k == "hydrostatic_stress_mpa" else \
                8 * np.finfo(float).eps if k.startswith(("eps_", "octa")) else 0.0
            assert np.abs(new[k] - r).max() <= 1e-9 * scale + floor, (k, load)
