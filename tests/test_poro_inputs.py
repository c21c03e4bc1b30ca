"""Bad input to the poroelastic core raises ValueError naming the parameter."""
import numpy as np
import pytest

from tcallus.grid import AxisymGrid
from tcallus.healing.geometry import build_callus_model
from tcallus.poro.assembly import ElementMaterials, PoroSystem
from tcallus.poro.dofs import BoundaryConditions, DofMap
from tcallus.poro.ramp import PoroelasticModel, ramp_history
from tcallus.linsolve.registry import make_solver
from tcallus.poro.stimuli import compute_stimuli


def grid():
    return AxisymGrid(np.linspace(0, 1, 5), np.linspace(0, 2, 7))


def bc_for(g, **kw):
    faces = np.zeros((g.nr, g.nz), bool)
    faces[:, -1] = True
    args = dict(fix_ur=g.boundary_nodes("axis"), fix_uz=g.boundary_nodes("bottom"),
                drained=g.boundary_nodes("outer"), load_mode="traction", load_faces=faces)
    args.update(kw)
    return BoundaryConditions(**args)


GOOD = dict(E=1.0, nu=0.2, perm=1e-2, porosity=0.8)


def mats(g, **kw):
    return ElementMaterials.uniform(g, **{**GOOD, **kw})


@pytest.fixture(scope="module")
def model():
    g = grid()
    return PoroelasticModel(g, bc_for(g), mats(g))


# --------------------------------------------------------------- materials
@pytest.mark.parametrize("key, value, word", [
    ("E", -1.0, "material.E"),
    ("E", 0.0, "material.E"),
    ("E", np.nan, "material.E"),
    ("nu", 0.5, "material.nu"),
    ("nu", 0.6, "material.nu"),
    ("nu", -1.0, "material.nu"),
    ("perm", 0.0, "material.perm"),
    ("perm", -1e-3, "material.perm"),
    ("perm", np.inf, "material.perm"),
    ("porosity", 0.0, "material.porosity"),
    ("porosity", 1.5, "material.porosity"),
    ("alpha", 0.0, "material.alpha"),
    ("storage", -1.0, "material.storage"),
])
def test_bad_material_names_the_property(key, value, word):
    g = grid()
    with pytest.raises(ValueError, match=word):
        mats(g, **{key: value}).flat(g)
    system = PoroSystem(g, bc_for(g))
    with pytest.raises(ValueError, match=word):
        system.set_materials(mats(g, **{key: value}))
    with pytest.raises(ValueError, match=word):
        PoroelasticModel(g, bc_for(g), mats(g, **{key: value}))


def test_bad_material_in_one_element_names_the_element():
    g = grid()
    m = mats(g)
    m.nu = m.nu.copy()
    m.nu[7] = 0.5
    with pytest.raises(ValueError, match=r"material\.nu.*element 7"):
        m.flat(g)


def test_void_elements_are_not_validated():
    act = np.ones((4, 6), bool)
    act[-1, -1] = False
    g = AxisymGrid(np.linspace(0, 1, 5), np.linspace(0, 2, 7), act)
    m = mats(g)
    m.E = m.E.copy()
    m.E[g.active.ravel() == 0] = 0.0
    m.flat(g)  # no error


def test_material_array_of_wrong_size():
    g = grid()
    m = ElementMaterials(np.ones(5), np.full(24, 0.2), np.ones(24), np.full(24, 0.8))
    with pytest.raises(ValueError, match="size 5"):
        m.flat(g)


def test_material_array_of_wrong_size_names_the_property():
    g = grid()
    m = ElementMaterials(np.ones(24), np.full(24, 0.2), np.ones(7), np.full(24, 0.8))
    with pytest.raises(ValueError, match="perm"):
        m.flat(g)


def test_negative_stab_factor():
    g = grid()
    with pytest.raises(ValueError, match="stab_factor"):
        PoroSystem(g, bc_for(g), stab_factor=-0.1)


# ------------------------------------------------------ boundary conditions
def test_empty_traction_load_set():
    g = grid()
    with pytest.raises(ValueError, match="bc.load_faces.*empty"):
        DofMap.build(g, bc_for(g, load_faces=np.zeros((g.nr, g.nz), bool)))


def test_traction_load_on_void_elements_only_is_empty():
    act = np.ones((4, 6), bool)
    act[:, -1] = False
    g = AxisymGrid(np.linspace(0, 1, 5), np.linspace(0, 2, 7), act)
    faces = np.zeros((g.nr, g.nz), bool)
    faces[:, -1] = True
    with pytest.raises(ValueError, match="bc.load_faces"):
        DofMap.build(g, bc_for(g, load_faces=faces))


def test_empty_rigid_load_set():
    g = grid()
    with pytest.raises(ValueError, match="bc.load_nodes.*empty"):
        DofMap.build(g, bc_for(g, load_mode="rigid", load_nodes=np.zeros((5, 7), bool)))
    with pytest.raises(ValueError, match="bc.load_nodes"):
        DofMap.build(g, bc_for(g, load_mode="rigid", load_nodes=None))


def test_rigid_load_nodes_overlapping_fixed_uz():
    g = grid()
    with pytest.raises(ValueError, match="bc.load_nodes.*overlap"):
        DofMap.build(g, bc_for(g, load_mode="rigid", load_nodes=g.boundary_nodes("bottom")))


def test_no_fixed_uz():
    g = grid()
    with pytest.raises(ValueError, match="bc.fix_uz"):
        DofMap.build(g, bc_for(g, fix_uz=np.zeros((5, 7), bool)))


def test_fixed_uz_only_on_inactive_nodes_is_none():
    act = np.ones((4, 6), bool)
    act[:, 0] = False
    g = AxisymGrid(np.linspace(0, 1, 5), np.linspace(0, 2, 7), act)
    bottom = np.zeros((5, 7), bool)
    bottom[:, 0] = True  # these nodes carry no unknowns
    with pytest.raises(ValueError, match="bc.fix_uz"):
        DofMap.build(g, bc_for(g, fix_uz=bottom))


@pytest.mark.parametrize("name", ["fix_ur", "fix_uz", "drained"])
def test_wrong_node_mask_shape(name):
    g = grid()
    with pytest.raises(ValueError, match=f"bc.{name}"):
        DofMap.build(g, bc_for(g, **{name: np.zeros((4, 6), bool)}))
    with pytest.raises(ValueError, match=f"bc.{name}"):
        DofMap.build(g, bc_for(g, **{name: None}))


def test_wrong_load_face_shape():
    g = grid()
    with pytest.raises(ValueError, match="bc.load_faces"):
        DofMap.build(g, bc_for(g, load_faces=np.ones((5, 7), bool)))


def test_bad_load_mode():
    g = grid()
    with pytest.raises(ValueError, match="bc.load_mode"):
        DofMap.build(g, bc_for(g, load_mode="pressure"))


# --------------------------------------------------------------------- grid
@pytest.mark.parametrize("r, z, word", [
    ([0, 1, 1, 2], [0, 1], "r_nodes"),
    ([0, 2, 1], [0, 1], "r_nodes"),
    ([0, 1], [0, 1, 0.5], "z_nodes"),
    ([0, 1], [0, 0, 1], "z_nodes"),
    ([0], [0, 1], "r_nodes"),
    ([-1, 1], [0, 1], "r_nodes"),
])
def test_bad_grid_coordinates(r, z, word):
    with pytest.raises(ValueError, match=word):
        AxisymGrid(np.array(r, float), np.array(z, float))


def test_wrong_active_mask_shape():
    with pytest.raises(ValueError, match="active mask shape"):
        AxisymGrid(np.linspace(0, 1, 3), np.linspace(0, 1, 4), np.ones((3, 3), bool))
    with pytest.raises(ValueError, match="no active element"):
        AxisymGrid(np.linspace(0, 1, 3), np.linspace(0, 1, 4), np.zeros((2, 3), bool))


# ------------------------------------------------------- solvers and stimuli
def test_bad_solver_name():
    with pytest.raises(ValueError, match="solver=.no-such-solver."):
        make_solver("no-such-solver")
    g = grid()
    with pytest.raises(ValueError, match="solver='amg'"):
        PoroelasticModel(g, bc_for(g), mats(g), solver="amg")


def test_bad_velocity_definition(model):
    with pytest.raises(ValueError, match="velocity"):
        compute_stimuli(model.system, np.zeros(model.system.n), velocity="relative")


# ------------------------------------------------------------- load history
@pytest.mark.parametrize("times, forces", [
    ([0.2, 0.1], [1.0, 1.0]),       # decreasing
    ([0.1, 0.1], [1.0, 1.0]),       # repeated
    ([0.0, 0.1], [0.0, 1.0]),       # starts at t = 0 (no step)
    ([-0.1, 0.1], [0.0, 1.0]),
    ([0.1, 0.2], [1.0]),            # length mismatch
    ([], []),
    ([[0.1, 0.2]], [[1.0, 2.0]]),   # not 1-D
])
def test_bad_load_history(model, times, forces):
    with pytest.raises(ValueError, match="load history"):
        model.run(times, forces)


@pytest.mark.parametrize("args, kw, word", [
    ((500.0, 0.5, 0), {}, "n_steps"),
    ((500.0, 0.5, -3), {}, "n_steps"),
    ((500.0, 0.0, 5), {}, "ramp_time"),
    ((500.0, -0.5, 5), {}, "ramp_time"),
    ((500.0, np.nan, 5), {}, "ramp_time"),
])
def test_bad_ramp_history(args, kw, word):
    with pytest.raises(ValueError, match=word):
        ramp_history(*args, **kw)


def test_ramp_history_good():
    t, f = ramp_history(500.0, 0.5, 5, hold_time=1.0, hold_steps=2)
    assert np.allclose(t, [0.1, 0.2, 0.3, 0.4, 0.5, 1.0, 1.5])
    assert np.allclose(f, [100, 200, 300, 400, 500, 500, 500])


@pytest.mark.parametrize("args, kw, word", [
    ((500.0, 0.5, 5), dict(hold_time=0.0, hold_steps=3), "hold_time"),
    ((500.0, 0.5, 5), dict(hold_time=-1.0, hold_steps=3), "hold_time"),
    ((500.0, 0.5, 5), dict(hold_time=1.0, hold_steps=-2), "hold_steps"),
    ((500.0, 0.5, 2.5), {}, "n_steps"),
])
def test_ramp_history_bad_hold_or_step_count(args, kw, word):
    with pytest.raises(ValueError, match=word):
        ramp_history(*args, **kw)


# ----------------------------------------------------------------- geometry
@pytest.mark.parametrize("h, word", [(6.0, "cortex wall"), (5.0, "half-gap")])
def test_geometry_grid_too_coarse(h, word):
    with pytest.raises(ValueError, match=f"grid too coarse.*{word}"):
        build_callus_model(h=h)


def test_geometry_bad_mesh_parameters():
    with pytest.raises(ValueError, match="mesh.level"):
        build_callus_model(h=3.0, level=-1)
    with pytest.raises(ValueError, match="mesh.h"):
        build_callus_model(h=0.0)
    with pytest.raises(ValueError, match="mesh.drained"):
        build_callus_model(h=3.0, drained=("nowhere",))
