"""The intramedullary nail (tcallus.healing.nail): its region, the marrow source it
removes, its refusals, the rod against beam theory, and what it does to the callus."""
import numpy as np
import pytest

from tcallus.config import Config, ConfigError
from tcallus.healing import geometry as geo
from tcallus.healing.geometry3d import build_callus_model_3d


def test_the_nail_region_in_2d_and_3d():
    dims = geo.CallusDimensions()
    m2 = geo.build_callus_model(dims, h=0.5, nail_radius=4.0, marrow_source=False,
                                lock_length=5.0)
    rc, zc = m2.grid.element_centres()
    nail = m2.region == geo.NAIL
    assert 4.0 in m2.grid.r_nodes  # a grid line at the nail radius
    np.testing.assert_array_equal(nail & (zc < 35.0), (rc < 4.0) & (zc < 35.0) & m2.grid.active)
    ring = (zc > 35.0) & (rc < dims.cortex_inner_radius)
    assert nail[ring].all() and not (m2.region == geo.MARROW)[zc > 35.0].any()
    assert not m2.cell_domain[nail].any() and not m2.origin_masks["marrow"].any()
    np.testing.assert_array_equal(m2.origin_masks["all"], m2.origin_masks["soft_tissue"]
                                  | m2.origin_masks["periosteum"])  # no marrow in "all"
    assert m2.region.ravel()[m2.probes["medullary"]] == geo.INTERNAL_CALLUS
    kept = geo.build_callus_model(dims, h=0.5, nail_radius=4.0)
    assert kept.origin_masks["marrow"].any()  # the source kept: marrow on internal callus
    assert (kept.region[kept.origin_masks["marrow"]] == geo.MARROW).all()
    m3 = build_callus_model_3d(dims, 2.0, nail_radius=5.0, marrow_source=False)
    X, Y, Z = m3.grid.element_centres()
    np.testing.assert_array_equal(m3.region == geo.NAIL, np.hypot(X, Y) < 5.0)


@pytest.mark.parametrize("keys, match", [
    ({"nail.radius": 9.0}, r"nail.radius = 9 mm: the nail must fit the canal, < "
                           r"geometry.cortex_inner_radius = 9 mm"),
    ({"nail.radius": 4.0, "model.origin": "marrow"}, r"the nail removes the marrow source"),
    ({"nail.radius": -1.0}, r"nail.radius = -1.0: must be >= 0"),
])
def test_nail_refusals(keys, match):
    with pytest.raises(ConfigError, match=match):
        Config.default().replace(**keys)


def test_marrow_origin_with_a_kept_source_is_allowed():
    c = Config.default().replace(**{"nail.radius": 4.0, "model.origin": "marrow",
                                    "nail.removes_marrow_source": False})
    assert c.nail.radius == 4.0


@pytest.mark.parametrize("kind", ["bending", "torsion"])
def test_the_nail_alone_is_a_beam(kind):
    """A solid voxel rod of the nail's radius (5 mm, 1 mm voxels) against Timoshenko
    (Cowper's solid-section coefficient) and T L / (G J) of the voxel section: within
    3 % (measured below)."""
    from tcallus.verify.tube3d import tube_bending, tube_torsion

    fn = tube_bending if kind == "bending" else tube_torsion
    r = fn(1.0, length=60.0, E=110e3, r_out=5.0, r_in=0.0)
    assert r["rel_error"] < 0.03, r["rel_error"]


def test_a_locked_nail_shares_the_load_an_unlocked_one_less():
    """Day 0 (small strain, 2D): IFS with a locked nail << unlocked < none; the nail
    carries load only when tied to the cortex."""
    from tcallus.healing.simulation import HealingSimulation

    ifs = {}
    for name, keys in (("none", {}), ("unlocked", {"nail.radius": 5.0, "nail.locked": False}),
                       ("locked", {"nail.radius": 5.0})):
        cfg = Config.default().replace(**{"mechanics.kinematics": "small", **keys})
        sim = HealingSimulation(cfg)
        ifs[name] = sim.advance(sim.initial_state()).ifs
    assert ifs["locked"] < 0.05 * ifs["unlocked"] < ifs["unlocked"] < ifs["none"]
