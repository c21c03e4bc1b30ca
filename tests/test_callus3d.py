"""The 3D healing loop (model.dimension = 3): the voxel callus's cell origins and probes,
the configuration's refusals, the loop against the verified day 0, the re-assembly
against a fresh model, bridging on voxels, the run folder (hexahedra, resume)."""
import json

import numpy as np
import pytest

from tcallus.config import Config, ConfigError, apply_preset
from tcallus.healing import geometry as geo
from tcallus.healing.geometry3d import _neighbour, build_callus_model_3d
from tcallus.healing.measures import bridged

H = 2.0  # mm: the coarsest voxel size with every region and origin


def cfg3d(**keys):
    return Config.default().replace(**{"model.dimension": 3, "mechanics.kinematics": "small",
                                       "model.voxel_size": H, **keys})


@pytest.fixture(scope="module")
def model3d():
    return build_callus_model_3d(geo.CallusDimensions(), H)


# geometry ------------------------------------------------------------------------------
def test_origins_are_the_layers_they_name(model3d):
    m = model3d
    reg, o = m.region, m.origin_masks
    ext, cortex, void = reg == geo.EXTERNAL_CALLUS, reg == geo.CORTEX, reg == geo.VOID
    assert all(o[k].any() for k in ("soft_tissue", "periosteum", "marrow"))
    assert not (o["soft_tissue"] & ~ext).any() and not (o["periosteum"] & ~ext).any()
    assert not (o["marrow"] & (reg != geo.MARROW)).any()
    # every soft-tissue voxel touches the void (or the grid's outer face); none inside does
    touches = np.zeros_like(void)
    for ax in range(3):
        touches |= _neighbour(void, ax, +1, outside=True)
    np.testing.assert_array_equal(o["soft_tissue"], ext & touches)
    # periosteum: next to the cortex, above the gap; marrow: on the internal callus
    zc = m.grid.element_centres()[2]
    assert (zc[o["periosteum"]] > m.dims.gap / 2).all()
    below = np.zeros_like(void)
    below[:, :, 1:] = reg[:, :, :-1] == geo.INTERNAL_CALLUS
    np.testing.assert_array_equal(o["marrow"], (reg == geo.MARROW) & below)
    np.testing.assert_array_equal(o["all"], o["soft_tissue"] | o["periosteum"] | o["marrow"])
    np.testing.assert_array_equal(m.cell_domain, np.isin(reg, geo.CELL_REGIONS))
    assert not (cortex & m.cell_domain).any()


def test_probes_sit_in_their_regions(model3d):
    want = {"external_callus": geo.EXTERNAL_CALLUS, "gap": geo.GAP,
            "medullary": geo.INTERNAL_CALLUS}
    for name, e in model3d.probes.items():
        i, j, k = np.unravel_index(e, model3d.region.shape)
        assert i == 0  # the y-z section x = 0+
        assert model3d.region[i, j, k] == want[name], name


def test_drained_faces_by_name():
    m = build_callus_model_3d(geo.CallusDimensions(), H, drained=("cortex_end",))
    np.testing.assert_array_equal(m.drained_nodes, m.surface_nodes["cortex_end"])
    assert m.surface_nodes["callus_surface"].any() and m.surface_nodes["periosteal_surface"].any()
    with pytest.raises(Exception, match="geometry.drained_faces: unknown face 'nope'"):
        build_callus_model_3d(geo.CallusDimensions(), H, drained=("nope",))


def test_bridging_on_voxels(model3d):
    """A bony column from the cortex's end to the fracture plane bridges; cut at one
    layer, it does not (6-connected labels in 3D)."""
    reg = model3d.region
    regulated = np.isin(reg, geo.CALLUS_REGIONS)
    bone = np.zeros(reg.shape)
    gap = reg == geo.GAP
    i, j = np.argwhere(gap[:, :, 0])[0]
    bone[i, j, :] = gap[i, j, :]  # the gap column under a cortex voxel
    assert reg[i, j, gap[i, j].sum()] == geo.CORTEX
    fr = {"immature_bone": bone, "mature_bone": np.zeros_like(bone)}
    assert bridged(fr, regulated, reg)
    bone[i, j, 1] = 0.0
    assert not bridged(fr, regulated, reg)


# configuration -------------------------------------------------------------------------
@pytest.mark.parametrize("keys, match", [
    ({"model.dimension": 3}, r"mechanics.kinematics = 'large' with model.dimension = 3"),
    ({"model.dimension": 3, "mechanics.kinematics": "small", "cells.model": "lineages"},
     r"cells.model = 'lineages' with model.dimension = 3"),
    ({"model.dimension": 3, "mechanics.kinematics": "small", "solver.name": "mg-gmres"},
     r"solver.name = 'mg-gmres' with model.dimension = 3; allowed in 3D: auto, direct"),
    ({"model.dimension": 3, "mechanics.kinematics": "small", "model.level": 1},
     r"model.level = 1 is a key of the 2D model"),
    ({"model.dimension": 3, "mechanics.kinematics": "small", "cells.moving_origin": True},
     r"cells.moving_origin = True with model.dimension = 3"),
    ({"model.voxel_size": 0.5}, r"model.voxel_size = 0.5 is a key of the 3D model"),
    ({"model.dimension": 4}, r"model.dimension"),
])
def test_refusals_name_the_key(keys, match):
    with pytest.raises(ConfigError, match=match):
        Config.default().replace(**keys)


def test_preset_axial_3d():
    c = apply_preset(Config.default(), "axial-3d")
    assert c.model.dimension == 3 and c.mechanics.kinematics == "small"


# the loop --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sim3d():
    from tcallus.healing.simulation import HealingSimulation

    return HealingSimulation(cfg3d())


def test_day0_is_the_verified_day0(sim3d):
    """The loop's day 0 equals tcallus.verify.axial3d (built separately: region materials,
    its own boundary conditions) and lies within 6 % of the 2D model at 2 mm."""
    from tcallus.verify.axial3d import day0_ifs

    state = sim3d.initial_state()
    r = sim3d.advance(state)
    ref = day0_ifs(H)
    assert r.ifs == pytest.approx(ref["ifs_3d"], rel=1e-9)
    assert abs(r.ifs / ref["ifs_2d"] - 1) < 0.06
    assert r.fields["u_z"].shape == (sim3d.grid.n_nodes,)
    assert r.fields["octahedral_shear_strain"].shape == sim3d.region.shape
    from tcallus.healing.stimuli import AXISYMMETRIC_ONLY, UNITS

    assert set(UNITS) - set(AXISYMMETRIC_ONLY) <= set(r.fields)  # every 3D stimulus


def test_days_heal_and_cells_stay_bounded(sim3d):
    state = sim3d.initial_state()
    ifs = [sim3d.advance(state).ifs for _ in range(4)]
    assert all(b < a for a, b in zip(ifs, ifs[1:]))  # the callus stiffens (soft to bone)
    n = state.arrays["cells"]
    assert n.min() >= 0 and n.max() <= 1.0 + 1e-12
    src = sim3d.cells.source
    np.testing.assert_array_equal(n[src], 1.0)


def test_reassembly_equals_a_fresh_model(sim3d):
    """set_materials through the scatter plans gives the blocks of a model built anew."""
    from tcallus.poro.structured_model import StructuredPoroModel

    mech = sim3d.poro
    model = mech.model
    rng = np.random.default_rng(3)
    E = rng.uniform(0.5, 2e4, model.grid.n_elements)
    nu = rng.uniform(0.1, 0.45, model.grid.n_elements)
    k = rng.uniform(1e-3, 1.0, model.grid.n_elements)
    model.set_materials(E=E, nu=nu, perm=k)
    fresh = StructuredPoroModel(model.grid, mech.bc, E=E, nu=nu, perm=k,
                                stab_factor=model.stab_factor)
    for name in ("Kf", "Qf", "Hf", "Lf", "Mf"):
        a, b = getattr(model, name), getattr(fresh, name)
        assert abs(a - b).max() <= 1e-12 * abs(b).max(), name
        np.testing.assert_array_equal(a.indptr, getattr(model, name).indptr)


def test_run_folder_hexahedra_and_resume(tmp_path):
    """A 3D run folder: hexahedra in the vtu, x/y/z nodes in the npz, the x-z section in
    the figures; two days then a resume to three equal three days straight."""
    import meshio

    from tcallus.io.run_folder import run_to_folder

    straight = run_to_folder(cfg3d(**{"model.max_days": 3}), tmp_path / "a", quiet=True)
    assert straight.summary["status"] == "finished"
    mesh = meshio.read(tmp_path / "a" / "vtk" / "day_0003.vtu")
    assert mesh.cells[0].type == "hexahedron"
    pts = mesh.points[mesh.cells[0].data[0]]
    d = pts - pts[0]  # VTK order: the bottom face counter-clockwise, then the top
    assert (d[1, 0] > 0 and d[2, 0] > 0 and d[2, 1] > 0 and d[3, 1] > 0 and d[3, 0] == 0
            and (d[4:, 2] > 0).all())
    assert "displacement" in mesh.point_data and "u_y" in mesh.point_data
    with np.load(tmp_path / "a" / "fields" / "day_0003.npz") as z:
        assert {"x_nodes", "y_nodes", "z_nodes"} <= set(z.files)
        units = json.loads(str(z["units"]))
        assert units["u_x"] == "mm" and units["x_nodes"] == "mm"
    assert (tmp_path / "a" / "figures" / "tissue_maps.png").exists()
    run_to_folder(cfg3d(**{"model.max_days": 1}), tmp_path / "b", quiet=True)
    resumed = run_to_folder(cfg3d(**{"model.max_days": 3}), tmp_path / "b", quiet=True,
                            resume=True, allow_config_change=True)
    a = (tmp_path / "a" / "history.csv").read_text().splitlines()
    b = (tmp_path / "b" / "history.csv").read_text().splitlines()
    cols = a[0].split(",")
    keep = [i for i, c in enumerate(cols) if not c.startswith("seconds")]
    assert [[r.split(",")[i] for i in keep] for r in a] == \
        [[r.split(",")[i] for i in keep] for r in b]
    assert resumed.summary["days_run"] == 3


def test_preflight_refuses_a_voxel_size_beyond_memory(sim3d):
    """The prediction bounds the unknowns of the model it predicts; a voxel size whose
    direct factor cannot fit stops before day 0 naming the key."""
    from tcallus.errors import InputError
    from tcallus.io.preflight import check_run, predict

    p = predict(cfg3d())
    assert sim3d.poro.n_unknowns <= p.unknowns <= 1.2 * sim3d.poro.n_unknowns
    with pytest.raises(InputError, match=r"model.voxel_size = 0.25 mm \(model.dimension = 3\)"
                                         r".*direct solver would need"):
        check_run(cfg3d(**{"model.voxel_size": 0.25, "solver.name": "direct"}))


# the load cases ------------------------------------------------------------------------
# the reductions against the full length (axial, bending, torsion, shear) are the verify
# case reductions_3d, run by tests/test_verify_cases.py with every built-in case


@pytest.mark.parametrize("section, loads", [
    ("quarter", {"force": 500.0}), ("half", {"force": 0.0, "bending_moment": 3.0}),
    ("full", {"force": 0.0, "torque": 4.0})])
def test_load_resultants_are_the_models_share(section, loads):
    """The nodal forces of the cortex-end tractions sum to the model's share of the axial
    force, of the moment about x and of the torque about z (N, N mm), to round-off."""
    from tcallus.healing.voxel_mechanics import boundary_conditions

    m = build_callus_model_3d(geo.CallusDimensions(), H, section=section)
    bc = boundary_conditions(m, **{"force": 0.0, "bending_moment": 0.0, "torque": 0.0, **loads})
    F = np.zeros((m.grid.n_nodes, 3))
    for faces, area, comp, value in bc.face_tractions:
        v = np.broadcast_to(np.asarray(value, float), (faces.shape[0],))
        np.add.at(F[:, comp], faces.ravel(), np.repeat(v * area / 4, 4))
    X = m.grid.node_coordinates()
    share = {"quarter": 0.25, "half": 0.5, "full": 1.0}[section]
    assert F[:, 2].sum() == pytest.approx(-share * loads.get("force", 0.0), abs=1e-9)
    if section != "quarter":  # the quarter's axial force has a moment about x (y >= 0)
        assert np.sum(X[:, 1] * F[:, 2]) == pytest.approx(
            share * 1e3 * loads.get("bending_moment", 0.0), abs=1e-6)
    assert np.sum(X[:, 0] * F[:, 1] - X[:, 1] * F[:, 0]) == pytest.approx(
        1e3 * loads.get("torque", 0.0), abs=1e-6)


def test_mirrored_sections_carry_the_axial_load_as_the_quarter():
    """The half and the full cross-section under the axial force alone: the quarter's IFS
    (the mirrored grids, origins and drained faces are the quarter's images)."""
    from tcallus.healing.simulation import HealingSimulation
    from tcallus.healing.voxel_mechanics import VoxelMechanics

    sim = HealingSimulation(cfg3d())
    ifs = [sim.advance(sim.initial_state()).ifs]
    mats = sim._materials(sim.initial_state())
    for section in ("half", "full"):
        m = build_callus_model_3d(geo.CallusDimensions(), H, section=section)
        quarter = sim.geometry
        assert m.grid.n_active == quarter.grid.n_active * (2 if section == "half" else 4)
        # the quarter's materials, mirrored onto the section (granulation in the callus)
        from tcallus.poro.assembly import ElementMaterials

        reg = m.region.ravel()
        by = {int(c): np.ravel(mats.E)[quarter.region.ravel() == c][0] for c in np.unique(reg)}
        E = np.array([by[int(c)] for c in reg])
        nu, k, phi = (np.array([np.ravel(getattr(mats, a))[quarter.region.ravel() == c][0]
                                for c in reg]) for a in ("nu", "perm", "porosity"))
        mech = VoxelMechanics(m, ElementMaterials(E=E, nu=nu, perm=k, porosity=phi),
                              solver=None, stab_factor=0.25, force=500.0)
        res = mech.run(sim.times, sim.ramp_factors)
        ifs.append(-m.interfragmentary_strain(mech.nodal_fields(res.x)["u_z"]))
    assert ifs[1] == pytest.approx(ifs[0], rel=1e-9) and ifs[2] == pytest.approx(ifs[0], rel=1e-9)


@pytest.mark.parametrize("keys, match", [
    ({"loading.torque": 5.0}, r"loading.torque = 5 N m needs the 3D model"),
    ({"loading.peak_force": 0.0}, r"loading.peak_force = 0: the axisymmetric model"),
    ({"model.dimension": 3, "mechanics.kinematics": "small", "loading.peak_force": 0.0,
      "loading.shear_force": 100.0, "loading.bending_moment": 2.0},
     r"loading.shear_force = 100 N with loading.bending_moment = 2 N m: .* guided"),
    ({"model.reduction": "none"}, r"model.reduction = 'none' is a key of the 3D model"),
    ({"model.dimension": 3, "mechanics.kinematics": "small", "loading.peak_force": 0.0},
     r"the model is unloaded"),
    ({"loading.shear_force": 100.0}, r"loading.shear_force = 100 N needs the 3D model"),
])
def test_load_case_refusals(keys, match):
    with pytest.raises(ConfigError, match=match):
        Config.default().replace(**keys)


def test_shear_day_reports_the_shear_movement_and_the_half_equals_the_full():
    """Shear along y alone: the half model (x >= 0) and the full section give the same
    movement (the x = 0 mirror); the healing IFS is the shear movement over the gap."""
    from tcallus.healing.simulation import HealingSimulation

    out = {}
    for torque in (0.0, 1e-300):  # 1e-300 N m: the full section, no torque worth the name
        sim = HealingSimulation(cfg3d(**{"loading.peak_force": 0.0, "loading.shear_force": 100.0,
                                         "loading.torque": torque}))
        r = sim.advance(sim.initial_state())
        out[sim.geometry.section] = r
    half, full = out["half"], out["full"]
    assert half.row["ifm_shear_mm"] == pytest.approx(full.row["ifm_shear_mm"], rel=1e-6)
    assert half.ifs == pytest.approx(abs(half.row["ifm_shear_mm"]) / 10.0, rel=1e-12)


def test_torsion_day_reports_the_rotation_and_the_shear_ifs():
    from tcallus.healing.simulation import HealingSimulation

    sim = HealingSimulation(cfg3d(**{"loading.peak_force": 0.0, "loading.torque": 5.0}))
    r = sim.advance(sim.initial_state())
    assert sim.geometry.section == "full"
    angle = np.radians(r.row["torsion_angle_deg"])
    assert r.ifs == pytest.approx(angle * 12.0 / 10.0, rel=1e-6)  # r_mid / gap
    assert abs(r.row["ifm_shear_mm"]) < 1e-6  # no shear movement in torsion
    assert "ifs_axial" not in r.row and r.ifs > 0.1


@pytest.mark.parametrize("section, loads", [
    ("quarter", {"force": 500.0}), ("half", {"force": 500.0, "bending_moment": 2.0}),
    ("full", {"force": 0.0, "torque": 5.0}), ("half", {"force": 0.0, "shear_force": 100.0}),
    ("full", {"force": 0.0, "torque": 5.0, "shear_force": 100.0})])
def test_no_rigid_motion_is_left_free(section, loads):
    """Each of the six rigid motions moves some held displacement (else the stiffness
    is singular: the half model's y translation was, once)."""
    from tcallus.healing.voxel_mechanics import boundary_conditions
    from tcallus.poro.structured_model import StructuredPoroModel

    m = build_callus_model_3d(geo.CallusDimensions(), H, section=section)
    bc = boundary_conditions(m, **{"bending_moment": 0.0, "torque": 0.0, **loads})
    model = StructuredPoroModel(m.grid, bc, E=1.0, nu=0.3, perm=1.0)
    X = m.grid.node_coordinates()
    held = np.repeat(m.grid.active_nodes(), 3)
    held[model.u_index] = False
    for group in bc.tied:  # a tied group holds a mode that moves its members unequally
        held[3 * group[1:, 0] + group[1:, 1]] = False
    modes = [np.tile(np.eye(3)[d], m.grid.n_nodes) for d in range(3)]
    for W in (np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]]), np.array([[0, 0, 1], [0, 0, 0],
                                                                      [-1, 0, 0]]),
              np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]])):
        modes.append((X @ W.T).ravel())
    for i, r in enumerate(modes):
        unequal = any(np.ptp(r[3 * grp[:, 0] + grp[:, 1]]) > 1e-9 for grp in bc.tied)
        assert np.abs(r[held]).max() > 0 or unequal, \
            f"rigid mode {i} is free in the {section} model"


def test_mechanics_every_2_in_3d_reads_the_last_analysis():
    from tcallus.healing.simulation import HealingSimulation

    sim = HealingSimulation(cfg3d(**{"model.mechanics_every": 2}))
    state = sim.initial_state()
    rows = [sim.advance(state).row for _ in range(3)]
    assert rows[1]["gap_gamma_mean"] == rows[0]["gap_gamma_mean"]  # day 1: day 0's
    assert rows[2]["gap_gamma_mean"] != rows[0]["gap_gamma_mean"]  # day 2 analysed


def test_mf_mg_follows_the_days_materials_in_3d():
    """mf-mg's on-the-fly operator takes each day's materials (not day 0's): its days
    agree with the direct solver's."""
    from tcallus.healing.simulation import HealingSimulation

    ifs = {}
    for name in ("direct", "mf-mg"):
        sim = HealingSimulation(cfg3d(**{"solver.name": name}))
        state = sim.initial_state()
        ifs[name] = [sim.advance(state).ifs for _ in range(3)]
    np.testing.assert_allclose(ifs["mf-mg"], ifs["direct"], rtol=1e-5)


def test_shear_where_only_a_matrix_free_solver_fits_is_refused():
    from tcallus.errors import InputError
    from tcallus.io.preflight import check_run

    with pytest.raises(InputError, match=r"loading.shear_force with model.voxel_size = 0.25 mm"
                                         r".*guided end's shared unknown"):
        check_run(cfg3d(**{"model.voxel_size": 0.25, "loading.peak_force": 0.0,
                           "loading.shear_force": 100.0}))


@pytest.mark.parametrize("section", ["quarter", "half", "full"])
def test_no_rigid_motion_is_left_free_under_the_axial_force(section):
    """The supports of every cross-section under the axial force alone hold all six rigid
    motions: the free stiffness is positive definite (its smallest eigenvalue well above
    round-off). The full section, built directly (the config takes it only with a torque),
    was free to translate along x and turn about z before: singular, its direct solves
    passed or failed with the round-off."""
    import scipy.sparse.linalg as spla

    from tcallus.healing.voxel_mechanics import boundary_conditions
    from tcallus.poro.structured_model import StructuredPoroModel

    m = build_callus_model_3d(geo.CallusDimensions(), 3.0, section=section)
    bc = boundary_conditions(m, force=500.0, bending_moment=0.0, torque=0.0)
    model = StructuredPoroModel(m.grid, bc, E=np.where(m.region.ravel() == geo.CORTEX, 2e4,
                                                       1.0), nu=0.3, perm=1e-2)
    K = model.Kf.tocsc()
    d = 1.0 / np.sqrt(K.diagonal())
    Ks = (K.multiply(d[:, None]).multiply(d[None, :])).tocsc()  # unit diagonal
    lo = spla.eigsh(Ks, k=1, sigma=-1e-3, which="LM", return_eigenvectors=False)[0]
    assert lo > 1e-12, (section, lo)  # measured: quarter 4e-6, half 3e-8, full 8.5e-10
    # (the full section before its x and turn were held: -1.5e-16)
