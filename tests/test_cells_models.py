"""Cell models beyond diffusion: proliferation (paper eq. 4), lineages, moving origin.

Verification against analytic solutions and invariants (tcallus.verify.cells), the
s = k = 0 limit bit for bit, checkpoints of the new state arrays, the moving
origin's rule, the lineage tissue fractions, config errors and the preflight.
"""
import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing import geometry as geo
from tcallus.io import preflight
from tcallus.healing.cells import DiffusionCells, make_cell_model
from tcallus.healing.moving_origin import origin_source, soft_tissue_layer
from tcallus.healing.proliferation import ProliferationCells
from tcallus.healing.materials import FRACTION_NAMES
from tcallus.healing.simulation import HealingSimulation
from tcallus.healing.tissues import TissueCode
from tcallus.io.checkpoint import checkpoint_arrays, load_checkpoint, write_checkpoint
from tcallus.verify import cells as vc

COARSE = {"model.element_size": 1.0, "model.origin": "soft_tissue"}


def coarse(**kw):
    return Config.default().replace({**COARSE, **kw})


def callus(cfg):
    m = cfg.model
    return geo.build_callus_model(geo.CallusDimensions(**cfg.geometry_dims_dict()),
                                  h=m.element_size, level=m.level,
                                  far_field_factor=m.far_field_factor,
                                  drained=tuple(cfg.geometry.drained_faces))


# -- verification (the same functions as `tcallus verify`) -----------------------------
@pytest.mark.parametrize("case", sorted(vc.CELL_CASES))
def test_verification_case_passes(case):
    rows = vc.CELL_CASES[case][0]({})
    assert rows and all(r.passed for r in rows), [r.as_dict() for r in rows]


def test_exponential_growth_exact_and_splitting_first_order():
    e = vc.exponential_errors()
    assert e["growth"] < 1e-13 and e["decay"] < 1e-13  # measured 3e-15, 1.2e-15
    errs, order = vc.splitting_order()
    assert errs[0] > 1e-2  # the coupled case does have a time-step error ...
    assert 0.95 < order < 1.05  # ... of first order (measured 1.014)


def test_fisher_front_speed_within_two_percent():
    v, ref = vc.fisher_front()
    assert abs(v - ref) / ref < 0.02  # measured 1.9715 vs 2 (Bramson's log term: 1.979)
    # the front is slower for a smaller D, as 2 sqrt(D s)
    v4, ref4 = vc.fisher_front(D=0.25, s=1.0, h=0.125)
    assert ref4 == 1.0 and abs(v4 - ref4) / ref4 < 0.02


@pytest.mark.parametrize("error", [vc.growth_factor_profile_error, vc.growth_factor_bessel_error])
def test_growth_factor_steady_profile_second_order(error):
    """1-D exponential/cosh profile and the axisymmetric I0/K0 one (r-weighted volumes)."""
    e = [error(h) for h in (0.4, 0.2, 0.1)]
    rates = np.diff(np.log(e)) / np.log(0.5)
    assert np.all(rates > 1.8) and e[-1] < 1e-3, (e, rates)  # measured 6.5e-4, 8.0e-4


# -- s = k = 0 is the diffusion model, bit for bit ------------------------------------
@pytest.mark.parametrize("origin", ["soft_tissue", "all", "instant"])
def test_zero_rates_equal_diffusion_bit_for_bit_in_the_loop(origin):
    zero = {"cells.proliferation.mitosis_rate": 0.0, "cells.proliferation.basal_rate": 0.0,
            "cells.proliferation.death_rate": 0.0, "model.origin": origin}
    a = HealingSimulation(coarse(**zero))
    b = HealingSimulation(coarse(**zero, **{"cells.model": "proliferation"}))
    assert isinstance(a.cells, DiffusionCells) and isinstance(b.cells, ProliferationCells)
    sa, sb = a.initial_state(), b.initial_state()
    for _ in range(4):
        ra, rb = a.advance(sa), b.advance(sb)
        assert sa.arrays["cells"].tobytes() == sb.arrays["cells"].tobytes()
        for k, v in ra.row.items():
            if not k.startswith("seconds"):
                assert v == rb.row[k], k
    assert np.any(sb.arrays["growth_factor"] > 0)  # the growth factor did evolve


def test_proliferation_raises_cells_and_stays_below_n_max():
    cfg = coarse(**{"cells.model": "proliferation", "cells.n_max": 2.0})
    gm = callus(cfg)
    p = make_cell_model(cfg, gm)
    d = DiffusionCells.from_config(cfg, gm)
    sp, sd = p.initial_arrays(), d.initial_arrays()
    for _ in range(5):
        sp.update(p.step(sp, 1.0))
        sd = d.step(sd, 1.0)
    dom = gm.cell_domain
    assert sp["cells"][dom].sum() > 1.2 * sd["cells"][dom].sum()
    assert sp["cells"].max() <= 2.0 and sp["cells"].min() >= 0.0
    assert np.all(sp["growth_factor"] >= 0.0)


# -- checkpoints carry the new state arrays ---------------------------------------------
@pytest.mark.parametrize("model", ["proliferation", "lineages"])
def test_checkpoint_round_trip_of_new_arrays(model, tmp_path):
    sim = HealingSimulation(coarse(**{"cells.model": model, "cells.moving_origin": True}))
    st = sim.initial_state()
    for _ in range(3):
        sim.advance(st)
    names = set(sim.cells.state_names)
    assert names == ({"cells", "growth_factor"} if model == "proliferation"
                     else {"msc", "fibroblasts", "chondrocytes", "osteoblasts"})
    write_checkpoint(tmp_path, checkpoint_arrays(st, "h"))
    back = load_checkpoint(tmp_path, sim)
    for name in names:
        assert back.arrays[name].tobytes() == st.arrays[name].tobytes(), name
    r1, r2 = sim.advance(back), sim.advance(st)
    for k in r1.row:
        if not k.startswith("seconds"):
            assert r1.row[k] == r2.row[k], k


# -- moving origin ------------------------------------------------------------------------
def test_moving_origin_rule():
    cfg = coarse()
    gm = callus(cfg)
    fixed = gm.origin_masks["soft_tissue"]
    # no day yet, or nothing resorbed: the paper's soft-tissue layer
    assert np.array_equal(soft_tissue_layer(gm.region, gm.grid.active, None), fixed)
    bone = np.full(gm.region.shape, int(TissueCode.IMMATURE_BONE))
    assert np.array_equal(soft_tissue_layer(gm.region, gm.grid.active, bone), fixed)
    # the outer layer resorbs: the source moves one element inward
    codes = bone.copy()
    codes[fixed] = int(TissueCode.RESORPTION)
    moved = soft_tissue_layer(gm.region, gm.grid.active, codes)
    assert moved.any() and not (moved & fixed).any()
    inner = np.zeros_like(fixed)
    inner[:-1] |= fixed[1:]  # r- neighbours of the old layer
    inner[:, :-1] |= fixed[:, 1:]  # z- neighbours
    assert np.all(inner[moved] | fixed[moved]) and moved.sum() >= 0.5 * fixed.sum()
    # resorbed elements NOT connected to the surrounding tissue do not move it
    hole = bone.copy()
    i, j = np.argwhere(gm.region == geo.GAP)[0]
    hole[i, j] = int(TissueCode.RESORPTION)
    assert np.array_equal(soft_tissue_layer(gm.region, gm.grid.active, hole), fixed)
    # periosteum and marrow origins stay; "all" keeps them next to the moved layer
    assert np.array_equal(origin_source(gm, "periosteum", codes), gm.origin_masks["periosteum"])
    allm = origin_source(gm, "all", codes)
    assert np.array_equal(allm, moved | gm.origin_masks["periosteum"] | gm.origin_masks["marrow"])


def test_moving_origin_changes_the_source_in_a_run():
    sim = HealingSimulation(coarse(**{"cells.model": "proliferation",
                                      "cells.moving_origin": True}))
    st = sim.initial_state()
    sim.advance(st)  # day 0: the rule's first codes
    src0 = sim.cells.source(st.arrays)
    fixed = sim.geometry.origin_masks["soft_tissue"]
    codes = st.arrays["history.codes"][0].reshape(fixed.shape)
    expect = soft_tissue_layer(sim.region, sim.grid.active, codes)
    assert np.array_equal(src0, expect)
    sim.advance(st)
    assert np.all(st.arrays["cells"][src0] == 1.0)


# -- lineages -----------------------------------------------------------------------------
def test_lineage_balance_and_differentiation_targets():
    w, arrays = vc.lineage_balance(days=4, seed=1, moving_origin=False)
    assert w < 1e-13
    for name in ("fibroblasts", "chondrocytes", "osteoblasts"):
        assert arrays[name].max() > 0, name
        assert arrays[name].min() >= 0, name


def test_lineage_tissue_fractions_follow_the_cells_in_the_loop():
    sim = HealingSimulation(coarse(**{"cells.model": "lineages", "model.origin": "all"}))
    st = sim.initial_state()
    for _ in range(6):
        r = sim.advance(st)
    fr = sim.cells.tissue_fractions(st.arrays)
    total = sum(fr[k] for k in FRACTION_NAMES)
    np.testing.assert_allclose(total, 1.0, atol=1e-12)
    R = sim.regulated
    np.testing.assert_allclose(r.fields["fraction_fibrous"][R], st.arrays["fibroblasts"][R])
    bone = r.fields["fraction_immature_bone"] + r.fields["fraction_mature_bone"]
    np.testing.assert_allclose(bone[R], st.arrays["osteoblasts"][R], atol=1e-12)
    # materials: the rule of mixtures over those fractions
    E, nu, k, _ = sim.table
    mats = sim._materials(st)
    Em = sum(fr[n] * E[c] for n, c in zip(FRACTION_NAMES, (0, 1, 2, 3, 4, 5)))
    np.testing.assert_allclose(mats.E.reshape(R.shape)[R], Em[R], rtol=1e-12)
    assert st.arrays["osteoblasts"][R].sum() > 0


def test_lineage_migration_stays_within_n_max_where_differentiated_cells_crowd():
    """MSCs migrate into free space only: m + sum n_L <= n_max everywhere, every substep
    (the case that broke it before: dense differentiated cells next to the origin, where
    plain diffusion carried MSCs on top of them to ~1.9 n_max); no reaction, so the
    cell number changes only by the origin's inflow (balance to round-off)."""
    from tcallus.healing.reaction_diffusion import LineageSolver

    cfg = coarse(**{"model.origin": "soft_tissue"})
    gm = callus(cfg)
    src = gm.origin_masks["soft_tissue"]
    dom = gm.cell_domain & ~src
    rng = np.random.default_rng(5)
    crowd = np.where(dom, 0.6 + 0.4 * rng.random(src.shape), 0.0)  # 0.6..1.0 n_max
    lin0 = [crowd * 0.5, crowd * 0.3, crowd * 0.2]
    m0 = np.where(dom, (1.0 - crowd) * rng.random(src.shape), 0.0)
    target = np.zeros(src.shape, dtype=np.int32)
    for lp in ("fused", "parallel"):
        s = LineageSolver(gm.grid, gm.cell_domain, src, loop=lp)
        m, lin = m0, lin0
        for day in range(6):
            before = s.total(m, lin)
            m, lin = s.step(m, lin, target, 1.0, D=0.5, rates=[0.0] * 10)
            N = m + sum(lin)
            assert N[gm.cell_domain].max() <= 1.0 + 1e-12, (lp, day, N.max())
            assert m.min() >= 0.0
            b = s.last_balance
            assert s.total(m, lin) - before == pytest.approx(b["pinned"] + b["origin_flux"],
                                                              rel=1e-11, abs=1e-12)
        # the immobile cells did not move
        for x, y in zip(lin, lin0):
            np.testing.assert_array_equal(x, y)
        assert m[dom].max() > 0.01  # MSCs did migrate into the remaining room


def test_lineage_migration_without_differentiated_cells_is_the_diffusion_model():
    """With no differentiated cells (F = 0) and no reaction, the MSCs spread exactly as the
    diffusion cell model's cells (bit for bit: the volume-exclusion terms are 0)."""
    from tcallus.healing.reaction_diffusion import LineageSolver

    cfg = coarse(**{"model.origin": "all", "cells.model": "diffusion"})
    gm = callus(cfg)
    diffusion = make_cell_model(cfg, gm)
    a = diffusion.initial_arrays()
    src = gm.origin_masks["all"]
    s = LineageSolver(gm.grid, gm.cell_domain, src)
    zero = np.zeros(src.shape)
    m, lin = a["cells"].copy(), [zero, zero, zero]
    for _ in range(3):
        a.update(diffusion.step(a, 1.0))
        m, lin = s.step(m, lin, np.zeros(src.shape, dtype=np.int32), 1.0,
                        D=cfg.diffusion_coefficient(), rates=[0.0] * 10)
    np.testing.assert_array_equal(m, a["cells"])


def test_lineage_total_density_within_n_max_in_the_healing_loop():
    """The reported overshoot (1.115 n_max, soft tissue, day 20, next to the origin): in
    the loop with the default rates the total stays <= n_max on every day."""
    sim = HealingSimulation(coarse(**{"cells.model": "lineages", "model.origin": "soft_tissue"}))
    st = sim.initial_state()
    for _ in range(12):
        sim.advance(st)
        N = st.arrays["msc"] + sum(st.arrays[k] for k in ("fibroblasts", "chondrocytes",
                                                           "osteoblasts"))
        assert N.max() <= 1.0 + 1e-12


# -- config and preflight ------------------------------------------------------------------
def test_config_errors_name_the_key_and_range():
    with pytest.raises(ConfigError, match=r"cells\.proliferation\.death_rate = -1: must be in"
                                          r" \[0, 10\] \(1/day\)"):
        load_config(overrides=["cells.proliferation.death_rate=-1"])
    with pytest.raises(ConfigError, match=r"cells\.growth_factor\.diffusion"):
        load_config(overrides=["cells.growth_factor.diffusion=1000"])
    with pytest.raises(ConfigError, match=r"cells\.reaction_step = 0\.9"):
        load_config(overrides=["cells.reaction_step=0.9"])
    with pytest.raises(ConfigError, match=r"cells\.lineages\.differentiation_rate"):
        load_config(overrides=["cells.lineages.differentiation_rate=nan"])


@pytest.mark.parametrize("sets", [["cells.model=proliferation"], ["cells.model=lineages"],
                                  ["cells.model=diffusion", "cells.moving_origin=true"],
                                  ["cells.model=proliferation", "cells.reaction_step=0.01",
                                   "cells.growth_factor.decay=50"],
                                  ["cells.model=proliferation", "model.origin=instant"]])
def test_preflight_predicts_the_models_substeps(sets):
    cfg = load_config(None, ["model.element_size=1.0", "model.origin=soft_tissue", *sets])
    gm = callus(cfg)
    model = make_cell_model(cfg, gm)
    p = preflight.predict(cfg)
    got = model.substeps_per_day()
    n = got[0] if isinstance(got, tuple) else got
    assert p.diffusion_substeps_per_day == n


def test_preflight_refuses_absurd_growth_factor_naming_it():
    from tcallus.errors import InputError

    cfg = load_config(None, ["cells.model=proliferation", "cells.growth_factor.diffusion=100",
                             "model.level=5"])
    with pytest.raises(InputError, match=r"cells\.growth_factor\.diffusion = 100"):
        preflight.check_run(cfg)


# -- the study's tissue-class comparison --------------------------------------------------
def test_study_class_match_counts_callus_elements(tmp_path):
    from tcallus.studies.cells_study import class_match

    def write(folder, winner):
        (folder / "fields").mkdir(parents=True)
        fr = {f"fraction_{k}": np.zeros((2, 3), np.float32) for k in FRACTION_NAMES}
        for (i, j), name in winner.items():
            fr[f"fraction_{name}"][i, j] = 1.0
        np.savez(folder / "fields" / "day_0005.npz", **fr)

    a = {(0, 0): "fibrous", (0, 1): "cartilage", (1, 1): "immature_bone", (1, 2): "granulation"}
    b = {(0, 0): "fibrous", (0, 1): "fibrous", (1, 1): "immature_bone", (1, 2): "granulation"}
    write(tmp_path / "a", a)
    write(tmp_path / "b", b)
    assert class_match(tmp_path / "a", tmp_path / "b", 5) == 0.75  # 3 of the 4 callus elements
    assert class_match(tmp_path / "a", tmp_path / "b", 10) is None  # day not saved


def test_parallel_loop_agrees_with_the_fused_one():
    """The GPU path (one launch per phase) against the serial fused kernel, on the CPU."""
    from tcallus.healing.reaction_diffusion import LineageSolver, ProliferationSolver

    cfg = coarse(**{"model.origin": "all"})
    gm = callus(cfg)
    src = gm.origin_masks["all"]
    rng = np.random.default_rng(2)
    n0 = np.where(gm.cell_domain, rng.random(src.shape) * 0.5, 0.0)
    c0 = np.where(gm.cell_domain, rng.random(src.shape), 0.0)
    kw = dict(D=0.34, s0=0.1, s1=0.6, K=0.1, k=0.05, D_c=0.5, decay=0.5, production=0.5)
    out = [ProliferationSolver(gm.grid, gm.cell_domain, src, loop=lp).step(n0, c0, 2.0, **kw)
           for lp in ("fused", "parallel")]
    for a, b in zip(*out):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)
    rates = [0.6, 0.05, 0.3, 0.55, 0.05, 0.2, 0.1, 0.3, 0.16, 0.3]
    target = rng.integers(0, 4, src.shape)
    lin0 = [n0 * 0.3, n0 * 0.2, n0 * 0.1]
    res = []
    for lp in ("fused", "parallel"):
        s = LineageSolver(gm.grid, gm.cell_domain, src, loop=lp)
        res.append((s.step(n0, lin0, target, 2.0, D=0.34, rates=rates), s.last_balance))
    (ma, la), ba = res[0]
    (mb, lb), bb = res[1]
    np.testing.assert_allclose(ma, mb, rtol=1e-13, atol=1e-15)
    for x, y in zip(la, lb):
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-15)
    for k in ("pinned", "origin_flux", "divisions", "deaths"):
        assert ba[k] == pytest.approx(bb[k], rel=1e-12, abs=1e-15), k


def test_growth_factor_produced_without_decay_or_diffusion_grows_linearly():
    """Instant origin (no cell diffusion), s = k = 0, D_c = d = 0: dc/dt = p n/n_max."""
    cfg = coarse(**{"cells.model": "proliferation", "model.origin": "instant",
                    "cells.proliferation.mitosis_rate": 0.0, "cells.proliferation.death_rate": 0.0,
                    "cells.growth_factor.diffusion": 0.0, "cells.growth_factor.decay": 0.0,
                    "cells.growth_factor.production": 0.25, "cells.growth_factor.initial": 0.0})
    gm = callus(cfg)
    model = make_cell_model(cfg, gm)
    a = model.initial_arrays()
    for _ in range(4):
        a.update(model.step(a, 1.0))
    dom = gm.cell_domain
    np.testing.assert_allclose(a["growth_factor"][dom], 1.0, rtol=1e-13)
    assert np.all(a["cells"][dom] == 1.0)
