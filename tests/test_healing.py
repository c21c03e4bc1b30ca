"""End-to-end tests of the healing loop (coarse grid, few days)."""
import json
try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # Python 3.9-3.10 (pyproject allows >= 3.9)
    import tomli as tomllib

import numpy as np
import pytest

from tcallus.config import Config
from tcallus.healing import geometry as geo
from tcallus.io.writers import read_history, read_pvd
from tcallus.io.run_folder import run_to_folder
from tcallus.healing.cells import diffusion_coefficient
from tcallus.healing.simulation import HealingSimulation
from tcallus.poro.assembly import ElementMaterials
from tcallus.poro.dofs import BoundaryConditions
from tcallus.poro.ramp import PoroelasticModel, ramp_history

COARSE = {"model.element_size": 1.0}


def coarse(**kw):
    return Config.default().replace(**COARSE, **kw)


@pytest.fixture(scope="module")
def soft_sim():
    return HealingSimulation(coarse(**{"model.origin": "soft_tissue"}))


# pinned regression numbers: coarse grid (592 active elements), soft_tissue origin,
# direct solver; the default model (large strain, neo-Hookean) and the small-strain one.
# Any change of the physics or numerics must update them knowingly.
PINNED_SOFT = [  # day, IFS, callus cartilage, callus immature bone, gap fibrous
    (0, 0.15335982702071965, 0.0892881634892333, 0.03346591688382938, 0.0),
    (1, 0.11015529310164622, 0.2104001366689623, 0.06670355153972088, 6.0856843442578605e-06),
    (2, 0.07942828998143409, 0.26696991898574124, 0.07359017875269588, 0.0013025844791867045),
    (3, 0.06510417054789054, 0.30738608476504886, 0.08309882057903717, 0.00716574624664782),
]
PINNED_SOFT_SMALL = [  # the same with mechanics.kinematics = "small"
    (0, 0.1802896017410072, 0.09971197366616377, 0.016595803044849814, 0.0),
    (1, 0.12655873150467928, 0.22957297327630613, 0.03719920950527273, 6.0856843442578605e-06),
    (2, 0.10097545691652735, 0.27669219721158367, 0.04727825817332755, 0.001494619652049039),
    (3, 0.08780155293486319, 0.30284305279096385, 0.05406470038192851, 0.008786870435090237),
]


@pytest.mark.parametrize("kinematics", ["large", "small"])
def test_short_run_pinned_numbers(soft_sim, kinematics):
    sim = soft_sim if kinematics == "large" else HealingSimulation(
        coarse(**{"model.origin": "soft_tissue", "mechanics.kinematics": "small"}))
    pinned = PINNED_SOFT if kinematics == "large" else PINNED_SOFT_SMALL
    st = sim.initial_state()
    for day, ifs, cart, imm, fib in pinned:
        r = sim.advance(st)
        assert r.day == day
        assert r.ifs == pytest.approx(ifs, rel=1e-6)
        assert r.row["callus_cartilage"] == pytest.approx(cart, rel=1e-6, abs=1e-9)
        assert r.row["callus_immature_bone"] == pytest.approx(imm, rel=1e-6, abs=1e-9)
        assert r.row["gap_fibrous"] == pytest.approx(fib, rel=1e-6, abs=1e-9)
        for k, v in r.fields.items():
            assert np.all(np.isfinite(v)), k
        # tissue fractions of callus elements sum to one
        tot = sum(r.fields[f"fraction_{t}"] for t in
                  ("granulation", "fibrous", "cartilage", "immature_bone", "mature_bone", "resorbed"))
        assert np.allclose(tot[sim.regulated], 1.0)
    # IFS decreases as tissue differentiates (soft tissue origin)
    assert r.ifs < pinned[0][1]


def test_instant_origin_heals_fastest():
    sims = {o: HealingSimulation(coarse(**{"model.origin": o})) for o in ("instant", "soft_tissue")}
    ifs = {}
    for o, sim in sims.items():
        st = sim.initial_state()
        ifs[o] = [sim.advance(st).ifs for _ in range(4)]
    assert ifs["instant"][0] == pytest.approx(ifs["soft_tissue"][0])  # same initial callus
    assert ifs["instant"][-1] < ifs["soft_tissue"][-1]


def test_paper_diffusion_coefficients():
    assert diffusion_coefficient("all") == 0.34
    assert diffusion_coefficient("marrow") == 2.37
    assert diffusion_coefficient("marrow", 1.0) == 1.0


def _uniform_config(E, k, force=500.0):
    kw = {f"tissues.{t}.{p}": v for t in ("granulation", "marrow", "cortical_bone")
          for p, v in (("E", E), ("nu", 0.3), ("permeability", k))}
    kw.update({"loading.peak_force": force, "mechanics.kinematics": "small"})  # linear
    return coarse(**kw)


def test_ifs_wiring_matches_a_hand_built_model():
    """IFS of the healing pipeline equals u_z(fragment end)/(gap/2) of an
    independently assembled model with the same geometry, BCs and load."""
    cfg = _uniform_config(50.0, 1e-14)
    sim = HealingSimulation(cfg)
    r = sim.advance(sim.initial_state())
    gm = geo.build_callus_model(geo.CallusDimensions(), h=1.0)
    g = gm.grid
    bc = BoundaryConditions(fix_ur=gm.axis_nodes, fix_uz=gm.symmetry_nodes, drained=gm.drained_nodes,
                            load_mode="traction", load_faces=gm.load_faces)
    m = ElementMaterials.uniform(g, E=50.0, nu=0.3, perm=1e-2, porosity=0.8)
    phi = np.where(gm.region.ravel() == geo.CORTEX, 0.04, 0.8)
    m.porosity = phi
    model = PoroelasticModel(g, bc, m)
    t, f = ramp_history(500.0, 0.5, 10)
    _, uz, _ = model.nodal(model.run(t, f).x)
    ifs_ref = -uz[gm.ifs_nodes].mean() / 5.0
    assert r.ifs == pytest.approx(ifs_ref, rel=1e-10)


def test_ifs_scaling_invariants():
    """Linear poroelasticity: IFS proportional to load; E -> 2E with k -> k/2
    keeps c = k H_A, so the whole response halves exactly."""
    i0 = HealingSimulation(_uniform_config(20.0, 1e-14))
    ifs0 = i0.advance(i0.initial_state()).ifs
    s2 = HealingSimulation(_uniform_config(20.0, 1e-14, force=1000.0))
    assert s2.advance(s2.initial_state()).ifs == pytest.approx(2 * ifs0, rel=1e-8)
    s3 = HealingSimulation(_uniform_config(40.0, 0.5e-14))
    assert s3.advance(s3.initial_state()).ifs == pytest.approx(0.5 * ifs0, rel=1e-8)


def test_bridging_detection(soft_sim):
    sim = soft_sim
    zero = np.zeros(sim.region.shape)
    fr = {t: zero.copy() for t in ("granulation", "fibrous", "cartilage", "immature_bone",
                                   "mature_bone", "resorbed")}
    assert not sim.bridged(fr)
    # a column of bone in the gap from the cortex end down to z = 0
    gap = sim.region == geo.GAP
    i = np.flatnonzero(gap.any(axis=1))[0]
    col = np.zeros_like(gap)
    col[i, :] = gap[i, :]
    fr["mature_bone"] = np.where(col, 1.0, 0.0)
    assert sim.bridged(fr)
    # the same column with one element missing does not bridge
    j = np.flatnonzero(col[i])[1]
    fr["mature_bone"][i, j] = 0.0
    assert not sim.bridged(fr)


def _fractions_with_bone(sim, bone):
    zero = np.zeros(sim.region.shape)
    fr = {t: zero.copy() for t in ("granulation", "fibrous", "cartilage", "immature_bone",
                                   "mature_bone", "resorbed")}
    fr["mature_bone"] = np.where(bone, 1.0, 0.0)
    return fr


def test_bridging_routes_name_the_region_the_bridge_runs_through(soft_sim):
    """Each route alone (all of its region bone), no route (nothing), and a path that
    changes region: external callus above z = 0 into a column of the gap that reaches
    z = 0 but not the cortex end (bridged, every single route False)."""
    from tcallus.healing import measures

    sim = soft_sim
    R = sim.region
    for route, code in measures.BRIDGING_ROUTES.items():
        fr = _fractions_with_bone(sim, R == code)
        got = measures.bridging_routes(fr, sim.regulated, R)
        assert got == {name: name == route for name in measures.BRIDGING_ROUTES}, route
        assert sim.bridged(fr)
    fr = _fractions_with_bone(sim, np.zeros(R.shape, dtype=bool))
    assert not any(measures.bridging_routes(fr, sim.regulated, R).values())
    gap = R == geo.GAP
    i = np.flatnonzero(gap.any(axis=1))[-1]  # the gap's outermost column, next to the callus
    rows = np.flatnonzero(gap[i])
    col = np.zeros_like(gap)
    col[i, rows[:-2]] = True  # z = 0 upwards, short of the cortex end
    ext = (R == geo.EXTERNAL_CALLUS)
    ext[:, 0] = False  # the external callus does not reach the plane itself
    fr = _fractions_with_bone(sim, col | ext)
    assert sim.bridged(fr)
    assert not any(measures.bridging_routes(fr, sim.regulated, R).values())
    rows_ = [{"day": 0, "bridged_external": 0, "bridged_gap": 0, "bridged_internal": 0},
             {"day": 1, "bridged_external": 0, "bridged_gap": 0, "bridged_internal": 0}]
    assert measures.bridging_summary(rows_, 1)["bridging_path"] == ["mixed"]
    assert measures.bridging_summary([{"day": 0, "ifs": 0.1}], None) == {
        "bridging_routes": {}, "bridging_path": None}  # a folder from before the routes


class InternalBone:
    """Mature bone in the internal callus (the medullary canal), fibrous tissue
    everywhere else: a run that can only bridge through the canal."""

    name = "internal-bone"
    stimuli = ("octahedral_shear_strain",)

    def __init__(self, region):
        self.internal = (region == geo.INTERNAL_CALLUS).ravel()

    def regulate(self, stimuli):
        from tcallus.healing.regulation import RuleResult
        from tcallus.healing.tissues import CODE_DTYPE, TissueCode

        codes = np.where(self.internal, TissueCode.MATURE_BONE, TissueCode.FIBROUS)
        return RuleResult(codes=codes.astype(CODE_DTYPE).reshape(
            np.shape(stimuli["octahedral_shear_strain"])), fields={})

    def parameters_used(self):
        return {"theory": self.name}


def test_a_run_that_bridges_only_through_the_canal_reports_the_internal_route(tmp_path):
    """summary.json: the bridging day, the path of that day ("internal") and the first
    day of each route (internal only); history.csv: the route columns."""
    cfg = coarse(**{"model.origin": "instant", "model.max_days": 4})
    probe = HealingSimulation(cfg)
    sim = HealingSimulation(cfg, rule=InternalBone(probe.region))
    run_to_folder(cfg, tmp_path / "run", quiet=True, simulation=sim)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["bridging_day"] is not None
    assert s["bridging_path"] == ["internal"]
    assert s["bridging_routes"] == {"external": None, "gap": None,
                                    "internal": s["bridging_day"]}
    rows = read_history(tmp_path / "run" / "history.csv")
    assert all(r["bridged_external"] == 0 and r["bridged_gap"] == 0 for r in rows)
    assert [r["bridged_internal"] for r in rows][s["bridging_day"]:] == [1] * (
        len(rows) - s["bridging_day"])


def test_run_folder_files(tmp_path):
    import meshio

    cfg = coarse(**{"model.origin": "soft_tissue", "model.max_days": 2, "output.map_days": [1, 2]})
    oc = run_to_folder(cfg, tmp_path / "run", command_line="pytest", quiet=True)
    d = tmp_path / "run"
    s = json.loads((d / "summary.json").read_text())
    assert s["status"] == "finished" and s["days_run"] == 2
    assert s["ifs_initial"] == pytest.approx(PINNED_SOFT[0][1], rel=1e-6)
    loaded = Config.from_dict(tomllib.loads((d / "config.toml").read_text()))
    assert loaded.hash() == cfg.hash()
    assert "command: pytest" in (d / "config.toml").read_text()
    rows = read_history(d / "history.csv")
    assert [r["day"] for r in rows] == [0, 1, 2]
    assert rows[1]["ifs"] == pytest.approx(PINNED_SOFT[1][1], rel=1e-6)
    z = np.load(d / "fields" / "day_0002.npz")
    for key in ("r_nodes", "z_nodes", "region", "E", "nu", "permeability_mm4", "porosity", "cells",
                "fraction_cartilage", "octahedral_shear_strain", "fluid_velocity_um_s", "u_r", "u_z", "p"):
        assert key in z.files, key
    series = read_pvd(d / "vtk" / "healing.pvd")
    assert [t for t, _ in series] == [0, 1, 2]
    mesh = meshio.read(series[-1][1])
    assert mesh.cells[0].data.shape[0] == oc.simulation.grid.n_active
    assert np.allclose(mesh.point_data["u_z"], z["u_z"].ravel())
    for fig in ("tissue_maps.png", "ifs.png", "probe_stimuli.png", "regions.png"):
        assert (d / "figures" / fig).stat().st_size > 1000


def test_the_rule_names_the_velocity_it_reads():
    """regulation.velocity reaches the rule (its ``velocity``), not the mechanics; the
    loop's fluid_velocity_um_s is the stimulus of that definition."""
    from tcallus.healing.regulation import PrendergastRule, rule_from_config
    from tcallus.healing.stimuli import mechanical_stimuli, rule_velocity
    from tcallus.poro.stimuli import VELOCITY_DEFINITIONS

    cfg = Config.default().replace(**{"regulation.velocity": "darcy"})
    assert rule_velocity(rule_from_config(cfg.regulation)) == "darcy"
    assert rule_velocity(rule_from_config(Config.default().regulation)) == "interstitial"
    assert rule_velocity(object()) == "interstitial"  # a rule that declares none
    with pytest.raises(ValueError, match="velocity='relative'; allowed: interstitial, darcy"):
        PrendergastRule(velocity="relative")
    raw = {name: np.full(3, float(i)) for i, name in enumerate(VELOCITY_DEFINITIONS.values())}
    for velocity, name in VELOCITY_DEFINITIONS.items():
        st = mechanical_stimuli(raw, (3,), velocity)
        assert st["fluid_velocity_um_s"] is st[name]
