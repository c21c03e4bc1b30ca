"""Quarter model of the fractured tibia: regions, masks, node sets, validation."""
import dataclasses
import math

import numpy as np
import pytest

from tcallus.healing.geometry import (CORTEX, DRAINABLE_FACES, EXTERNAL_CALLUS, GAP,
                                      INTERNAL_CALLUS, MARROW, REGION_NAMES, VOID,
                                      CallusDimensions, build_callus_model)

D = CallusDimensions()


@pytest.fixture(scope="module")
def model():
    return build_callus_model()


def _areas(m):
    a = np.outer(m.grid.hr, m.grid.hz)
    return {REGION_NAMES[c]: a[m.region == c].sum() for c in REGION_NAMES if c != VOID}


def test_defaults_are_the_paper_tibia():
    assert 2 * D.cortex_outer_radius == 30 and 2 * D.cortex_inner_radius == 18
    assert D.gap == 10 and 2 * D.callus_outer_radius == 48


def test_breakpoints_are_grid_lines(model):
    r, z = model.grid.r_nodes, model.grid.z_nodes
    for x in (0, D.cortex_inner_radius, D.cortex_outer_radius, D.callus_outer_radius):
        assert np.isclose(r, x, atol=1e-12).any(), x
    for x in (0, D.gap / 2, D.internal_callus_half_length, D.external_callus_half_length,
              D.model_half_length):
        assert np.isclose(z, x, atol=1e-12).any(), x
    assert r[-1] == D.callus_outer_radius and z[-1] == D.model_half_length
    assert np.diff(r).max() <= 0.5 + 1e-12
    near = z[1:] <= D.external_callus_half_length + 1e-12
    assert np.diff(z)[near].max() <= 0.5 + 1e-12


@pytest.mark.parametrize("level", [0, 1])
def test_rectangular_region_areas_and_volumes_exact(level):
    m = build_callus_model(level=level)
    exact = D.analytic_areas()
    got = _areas(m)
    for k in ("cortex", "marrow", "gap", "internal_callus"):
        assert got[k] == pytest.approx(exact[k], rel=1e-12), k
    vol = m.grid.element_volumes()
    ri, ro, g = D.cortex_inner_radius, D.cortex_outer_radius, D.gap / 2
    v_cortex = math.pi * (ro ** 2 - ri ** 2) * (D.model_half_length - g)
    assert vol[m.region == CORTEX].sum() == pytest.approx(v_cortex, rel=1e-12)
    assert m.summary()["area_mm2"]["cortex"] == pytest.approx(exact["cortex"])


@pytest.mark.parametrize("profile", ["ellipse", "linear"])
def test_external_callus_staircase_area_converges(profile):
    dims = CallusDimensions(callus_profile=profile)
    exact = dims.analytic_areas()["external_callus"]
    errs = []
    for level in range(4):
        m = build_callus_model(dims, level=level)
        err = abs(_areas(m)["external_callus"] - exact)
        # a monotone curve crosses at most (span_r + span_z)/h + 1 cells
        bound = m.h * (dims.callus_outer_radius - dims.cortex_outer_radius
                       + dims.external_callus_half_length + m.h)
        assert err <= bound, (level, err, bound)
        errs.append(err)
    assert errs[-1] < 0.02 * exact
    if profile == "ellipse":  # the straight taper is cut symmetrically: error ~ 0
        assert errs[-1] < errs[1] < errs[0]


def test_region_classification(model):
    rc, zc = model.grid.element_centres()
    reg = model.region
    assert np.all(rc[reg == CORTEX] > D.cortex_inner_radius)
    assert np.all(rc[reg == CORTEX] < D.cortex_outer_radius)
    assert np.all(zc[reg == CORTEX] > D.gap / 2)
    assert np.all(zc[reg == GAP] < D.gap / 2)
    assert np.all(zc[reg == INTERNAL_CALLUS] < D.internal_callus_half_length)
    assert np.all(zc[reg == MARROW] > D.internal_callus_half_length)
    ext = reg == EXTERNAL_CALLUS
    assert np.all(rc[ext] < D.callus_outer_surface(zc[ext]))
    assert np.all(zc[ext] < D.external_callus_half_length)
    assert np.array_equal(model.grid.active, reg != VOID)
    # nothing but void beyond the cortex above the external callus
    assert np.all(reg[(rc > D.cortex_outer_radius) & (zc > D.external_callus_half_length)] == VOID)


def test_element_count_levels():
    n = [build_callus_model(level=k).grid.n_active for k in range(3)]
    assert 2000 <= n[0] <= 3000  # paper: 2536 quadrilaterals
    assert 3.9 <= n[1] / n[0] <= 4.1
    assert 3.9 <= n[2] / n[1] <= 4.1


def test_origin_masks(model):
    om = model.origin_masks
    assert set(om) == {"soft_tissue", "periosteum", "marrow", "all", "internal"}
    for k, m in om.items():
        assert m.shape == model.region.shape and m.any(), k
        assert not (m & ~model.cell_domain).any(), k
    assert np.all(model.region[om["soft_tissue"]] == EXTERNAL_CALLUS)
    assert np.all(model.region[om["periosteum"]] == EXTERNAL_CALLUS)
    assert np.all(model.region[om["marrow"]] == MARROW)
    assert not (om["marrow"] & (om["soft_tissue"] | om["periosteum"])).any()
    assert np.array_equal(om["all"], om["soft_tissue"] | om["periosteum"] | om["marrow"])
    rc, zc = model.grid.element_centres()
    r = model.grid.r_nodes
    # periosteum: the first callus column along the cortex, z > gap/2, the whole callus length
    i_co = int(np.argmin(abs(r - D.cortex_outer_radius)))
    peri = om["periosteum"]
    assert np.all(np.nonzero(peri)[0] == i_co)
    assert np.all(zc[peri] > D.gap / 2)
    assert peri.sum() == np.sum((model.grid.z_nodes[1:] > D.gap / 2)
                                & (model.grid.z_nodes[1:] <= D.external_callus_half_length))
    # soft tissue: touching the void; only the thin callus tip is also periosteum
    soft = om["soft_tissue"]
    assert rc[soft].max() > D.callus_outer_radius - model.h
    overlap = soft & peri
    assert overlap.sum() <= 2 and np.all(zc[overlap] > 0.9 * D.external_callus_half_length)
    # marrow: the row just above the internal callus
    assert np.allclose(zc[om["marrow"]], D.internal_callus_half_length + model.h / 2)
    assert om["marrow"].sum() == np.sum(rc[:, 0] < D.cortex_inner_radius)


def test_cell_domain(model):
    cd = model.cell_domain
    assert not cd[model.region == CORTEX].any() and not cd[model.region == VOID].any()
    assert cd.sum() == (model.grid.n_active - (model.region == CORTEX).sum())


def test_node_sets(model):
    R, Z = model.grid.node_coords()
    act = model.grid.active_nodes()
    ri, ro, g, L = D.cortex_inner_radius, D.cortex_outer_radius, D.gap / 2, D.model_half_length
    ln = model.load_nodes
    assert ln.any() and np.all(Z[ln] == L)
    assert np.all((R[ln] >= ri - 1e-12) & (R[ln] <= ro + 1e-12))
    assert ln.sum() == np.sum((R[:, -1] >= ri - 1e-12) & (R[:, -1] <= ro + 1e-12))
    ifs = model.ifs_nodes
    assert np.allclose(Z[ifs], g) and ifs.sum() == ln.sum()
    assert np.all((R[ifs] >= ri - 1e-12) & (R[ifs] <= ro + 1e-12))
    assert np.all(R[model.axis_nodes] == 0) and model.axis_nodes[0, :].sum() == act[0, :].sum()
    assert np.all(Z[model.symmetry_nodes] == 0) and np.all(act[model.symmetry_nodes])
    assert model.symmetry_nodes.sum() == model.grid.nr + 1
    # load faces: the top row of cortex elements, their area the annulus
    lf = model.load_faces
    assert np.all(np.nonzero(lf)[1] == model.grid.nz - 1)
    assert np.all(model.region[lf] == CORTEX)
    ring = 2 * math.pi * np.outer(model.grid.hr * 0.5 * (model.grid.r_nodes[1:]
                                                         + model.grid.r_nodes[:-1]),
                                  np.ones(model.grid.nz))
    assert ring[lf].sum() == pytest.approx(D.load_area, rel=1e-12)
    for m in (ln, ifs, model.drained_nodes, *model.surface_nodes.values()):
        assert not (m & ~act).any()


def test_drained_faces(model):
    R, Z = model.grid.node_coords()
    s = model.surface_nodes
    assert set(s) == set(DRAINABLE_FACES)
    assert np.array_equal(model.drained_nodes, s["marrow_end"] | s["periosteal_surface"])
    assert np.all(Z[s["marrow_end"]] == D.model_half_length)
    assert np.all(R[s["marrow_end"]] <= D.cortex_inner_radius + 1e-12)
    peri = s["periosteal_surface"]
    assert np.allclose(R[peri], D.cortex_outer_radius)
    assert Z[peri].min() >= D.external_callus_half_length - model.h - 1e-12
    assert Z[peri].max() == D.model_half_length
    # the impermeable callus surface is not drained by default (tip node shared)
    assert (s["callus_surface"] & model.drained_nodes).sum() <= 1
    assert np.all(Z[s["callus_surface"]] <= D.external_callus_half_length + 1e-12)
    assert not model.drained_nodes[:, 0].any()  # the symmetry plane carries no flux
    every = build_callus_model(drained=DRAINABLE_FACES)
    assert np.array_equal(every.drained_nodes, np.logical_or.reduce(list(s.values())))
    with pytest.raises(ValueError, match="mesh.drained.*marrow_end"):
        build_callus_model(drained=("muscle",))


def test_ifs(model):
    u = np.zeros((model.grid.nr + 1, model.grid.nz + 1))
    u[model.ifs_nodes] = -0.05
    assert model.interfragmentary_strain(u) == pytest.approx(-0.05 / (D.gap / 2))
    assert model.interfragmentary_strain(u.ravel()) == pytest.approx(-0.01)


def test_probes(model):
    want = {"external_callus": EXTERNAL_CALLUS, "gap": GAP, "medullary": INTERNAL_CALLUS}
    assert set(model.probes) == set(want)
    flat = model.region.ravel()
    for k, code in want.items():
        assert flat[model.probes[k]] == code, k
    m = build_callus_model(probes={"tip": (15.2, 19.9)})
    assert m.region.ravel()[m.probes["tip"]] == EXTERNAL_CALLUS
    with pytest.raises(ValueError, match="probes.out.*void"):
        build_callus_model(probes={"out": (23.9, 19.9)})


def test_summary(model):
    s = model.summary()
    assert s["active_elements"] == model.grid.n_active == sum(s["elements"].values())
    assert s["area_mm2"]["active"] == pytest.approx(sum(v for k, v in s["area_mm2"].items()
                                                        if k != "active"))


@pytest.mark.parametrize("change, key", [
    (dict(gap=90.0), r"geometry\.gap = 90 mm: must be < 2\*geometry\.model_half_length = 80"),
    (dict(callus_outer_radius=14.0), "geometry.callus_outer_radius"),
    (dict(cortex_inner_radius=16.0), "geometry.cortex_inner_radius"),
    (dict(gap=-1.0), "geometry.gap"),
    (dict(cortex_outer_radius=0.0), "geometry.cortex_outer_radius"),
    (dict(model_half_length=float("nan")), "geometry.model_half_length"),
    (dict(external_callus_half_length=4.0), r"geometry\.external_callus_half_length = 4 mm.*\(5, 40\]"),
    (dict(external_callus_half_length=41.0), "geometry.external_callus_half_length"),
    (dict(internal_callus_half_length=40.0), r"geometry\.internal_callus_half_length.*\(5, 40\)"),
    (dict(callus_profile="spline"), "geometry.callus_profile"),
])
def test_bad_dimensions(change, key):
    with pytest.raises(ValueError, match=key):
        dataclasses.replace(D, **change)


def test_from_mapping_rejects_unknown_key():
    assert CallusDimensions.from_mapping({"gap": 6.0}).gap == 6.0
    with pytest.raises(ValueError, match="geometry.gapp"):
        CallusDimensions.from_mapping({"gapp": 6.0})


@pytest.mark.parametrize("kw, what", [
    (dict(h=6.5), "1 element across the cortex wall"),
    (dict(dims=CallusDimensions(gap=1.0), h=0.6), "half-gap"),
    (dict(h=-1.0), "mesh.h"),
    (dict(level=-1), "mesh.level"),
    (dict(far_field_factor=0.5), "mesh.far_field_factor"),
])
def test_too_coarse_or_bad_mesh_options(kw, what):
    with pytest.raises(ValueError, match=what):
        build_callus_model(**kw)


def test_plot_regions(tmp_path, model):
    pytest.importorskip("matplotlib")
    from tcallus.plot.regions import plot_regions
    p = plot_regions(model, tmp_path / "regions.png", origin="all", dpi=50)
    assert p.stat().st_size > 5_000
    with pytest.raises(ValueError, match="origin"):
        plot_regions(model, tmp_path / "x.png", origin="muscle")
