"""The built-in regulation theories: bands and their boundaries, the pressure sign
convention, the derived stimuli, a coarse run per rule, and that the rules give
different tissue maps on the same day."""
import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing import regulation as rg
from tcallus.healing.simulation import HealingSimulation
from tcallus.healing.stimuli import UNITS, mechanical_stimuli
from tcallus.healing.theories import carter, claes_heigele as ch, deviatoric
from tcallus.healing.tissues import DIFFERENTIATED_CODES, TissueCode as T

COARSE = {"model.element_size": 2.0, "model.origin": "all"}


def coarse(**kw):
    return Config.default().replace(**{**COARSE, **kw})


def stim(**arrays):
    """Stimuli of a handful of 'elements' from base arrays (the derived ones computed)."""
    n = len(next(iter(arrays.values())))
    base = {k: np.zeros(n) for k in ("eps_1", "eps_3", "hydrostatic_stress_mpa",
                                     "pore_pressure_mpa", "octahedral_shear_strain")}
    base.update({k: np.asarray(v, dtype=float) for k, v in arrays.items()})
    return mechanical_stimuli(base, (n,))


# --- Claes & Heigele ---------------------------------------------------------
def test_claes_heigele_bands_and_boundaries():
    B, C, F = T.IMMATURE_BONE, T.CARTILAGE, T.FIBROUS
    #            strain  p_c (compression +)   expected
    cases = [(0.0, 0.0, B), (0.05, 0.15, B), (-0.05, -0.15, B),  # limits inclusive, |.|
             (0.0500001, 0.0, F), (0.0, -0.1500001, F),             # just outside: fibrous
             (0.0, 0.1500001, C), (0.15, 1.0, C), (-0.15, 5.0, C),  # compressive: cartilage
             (0.1500001, 1.0, F), (0.10, 0.1, F), (0.10, -1.0, F), (0.5, 0.0, F)]
    eps, p, want = (np.array(c) for c in zip(*cases))
    np.testing.assert_array_equal(ch.classify(eps, p), want.astype(int))
    mature = ch.ClaesHeigeleParams(bone_tissue="mature_bone")
    assert ch.classify([0.01], [0.0], mature)[0] == T.MATURE_BONE
    with pytest.raises(ValueError, match="NaN"):
        ch.classify([np.nan], [0.0])


def test_claes_heigele_pressure_sign_convention():
    """sigma_h < 0 (compression, tension-positive stresses) is compressive pressure: with a
    small strain it lands in the endochondral (cartilage) band, the same tension in fibrous."""
    rule = ch.ClaesHeigeleRule()
    st = stim(eps_1=[0.01, 0.01], eps_3=[-0.02, -0.02], hydrostatic_stress_mpa=[-0.3, 0.3])
    np.testing.assert_array_equal(st["hydrostatic_pressure_mpa"], [0.3, -0.3])
    assert list(rule.regulate(st).codes) == [T.CARTILAGE, T.FIBROUS]
    # pressure = "pore": the pore pressure, positive when pressurised
    pore = ch.ClaesHeigeleRule(ch.ClaesHeigeleParams(pressure="pore"))
    st = stim(eps_1=[0.01, 0.01], eps_3=[0.0, 0.0], pore_pressure_mpa=[0.3, -0.3],
              hydrostatic_stress_mpa=[0.0, 0.0])
    assert list(pore.regulate(st).codes) == [T.CARTILAGE, T.FIBROUS]
    assert pore.stimuli == ("max_abs_principal_strain", "pore_pressure_mpa")
    # strain = "min_principal": |e3| decides (a large tensile e1 is then ignored)
    e3 = ch.ClaesHeigeleRule(ch.ClaesHeigeleParams(strain="min_principal"))
    st = stim(eps_1=[0.3, 0.3], eps_3=[-0.01, -0.2], hydrostatic_stress_mpa=[0.0, 0.0])
    assert list(ch.ClaesHeigeleRule().regulate(st).codes) == [T.FIBROUS, T.FIBROUS]
    assert list(e3.regulate(st).codes) == [T.IMMATURE_BONE, T.FIBROUS]


# --- Carter ------------------------------------------------------------------
def test_carter_bands_and_boundaries():
    B, C, F = T.IMMATURE_BONE, T.CARTILAGE, T.FIBROUS
    cases = [(0.0, 0.0, B), (0.05, 0.2, B), (0.05, -5.0, B), (-0.5, 0.0, B),  # e1 compressive
             (0.0500001, 0.2, F), (0.3, -1.0, F),
             (0.0, 0.2000001, C), (0.3, 1.0, C)]  # compressive pressure wins
    e1, p, want = (np.array(c) for c in zip(*cases))
    np.testing.assert_array_equal(carter.classify(e1, p), want.astype(int))


def test_carter_pressure_sign_convention():
    rule = carter.CarterRule()
    st = stim(eps_1=[0.0, 0.0], hydrostatic_stress_mpa=[-0.25, 0.25])
    assert list(rule.regulate(st).codes) == [T.CARTILAGE, T.IMMATURE_BONE]


# --- deviatoric ---------------------------------------------------------------
def test_deviatoric_is_prendergast_without_flow():
    """Defaults: Prendergast's bands on gamma/a with v = 0 (independent: the Prendergast rule)."""
    g = np.concatenate([np.geomspace(1e-6, 1.0, 400),
                        0.0375 * np.array([0.01, 0.267, 1.0, 3.0])])  # the limits themselves
    np.testing.assert_array_equal(deviatoric.classify(g), rg.regulate(g, np.zeros_like(g)))
    a = 0.0375
    lim = [0.01 * a, 0.267 * a, a, 3 * a]
    codes = deviatoric.classify(lim + [np.nextafter(x, 1) for x in lim])
    assert list(codes) == [T.RESORPTION, T.MATURE_BONE, T.IMMATURE_BONE, T.CARTILAGE,
                           T.MATURE_BONE, T.IMMATURE_BONE, T.CARTILAGE, T.FIBROUS]


# --- derived stimuli -----------------------------------------------------------
def test_derived_stimuli():
    st = stim(eps_1=[0.02, 0.001], eps_3=[-0.03, -0.0005], hydrostatic_stress_mpa=[-1.0, 2.0])
    np.testing.assert_array_equal(st["max_abs_principal_strain"], [0.03, 0.001])
    np.testing.assert_array_equal(st["hydrostatic_pressure_mpa"], [1.0, -2.0])
    for k in ("hydrostatic_pressure_mpa", "max_abs_principal_strain"):
        assert st.units[k] == UNITS[k]
    # a name the formulation provides itself is kept as given
    kept = mechanical_stimuli({"eps_1": np.ones(2), "eps_3": np.zeros(2),
                               "max_abs_principal_strain": np.full(2, 7.0)}, (2,))
    np.testing.assert_array_equal(kept["max_abs_principal_strain"], [7.0, 7.0])


# --- config ---------------------------------------------------------------------
def test_config_sections_build_the_rules():
    c = load_config(overrides=["regulation.theory=claes-heigele",
                               "regulation.claes_heigele.pressure_limit=0.3",
                               "regulation.claes_heigele.pressure=pore"])
    rule = rg.rule_from_config(c.regulation)
    assert isinstance(rule, ch.ClaesHeigeleRule)
    assert (rule.params.pressure_limit, rule.params.pressure) == (0.3, "pore")
    c = load_config(overrides=["regulation.theory=carter", "regulation.carter.tensile_strain_limit=0.1"])
    assert rg.rule_from_config(c.regulation).params.tensile_strain_limit == 0.1
    c = load_config(overrides=["regulation.theory=deviatoric"])
    assert rg.rule_from_config(c.regulation).params == deviatoric.DEFAULT_PARAMS
    with pytest.raises(ConfigError, match=r"regulation\.claes_heigele\.bone_strain_max = 0\.2: "
                                          r"must be < regulation\.claes_heigele\.cartilage_strain_max"):
        load_config(overrides=["regulation.claes_heigele.bone_strain_max=0.2"])
    with pytest.raises(ConfigError, match=r"regulation\.deviatoric\.cartilage_max = 0\.01: must be > "
                                          r"regulation\.deviatoric\.immature_bone_max"):
        load_config(overrides=["regulation.deviatoric.cartilage_max=0.01"])
    with pytest.raises(ConfigError, match=r"regulation\.theory = 'carterr'.*did you mean 'carter'"):
        load_config(overrides=["regulation.theory=carterr"])


# --- coarse runs -------------------------------------------------------------------
@pytest.fixture(scope="module")
def day1_maps():
    """Tissue codes of the callus on day 1 for every built-in theory (coarse grid)."""
    maps, fields = {}, {}
    for theory in rg.THEORIES:
        sim = HealingSimulation(coarse(**{"regulation.theory": theory}))
        state = sim.initial_state()
        r0 = sim.advance(state)
        r1 = sim.advance(state)
        assert 0.01 < r0.ifs < 1.0 and np.isfinite(r1.ifs)
        maps[theory] = np.where(sim.regulated, r1.fields["tissue_code"], -1)
        fields[theory] = (sim, r0.fields)
    return maps, fields


def test_every_theory_runs_the_paper_model(day1_maps):
    maps, _ = day1_maps
    for theory, m in maps.items():
        callus = m[m >= 0]
        assert set(np.unique(callus)) <= {int(c) for c in DIFFERENTIATED_CODES}, theory


def test_rules_give_different_tissue_maps_on_the_same_day(day1_maps):
    maps, _ = day1_maps
    names = list(maps)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.any(maps[a] != maps[b]), f"{a} and {b} give the same day-1 tissue map"


def test_the_compressed_gap_is_in_the_compressive_band(day1_maps):
    """Under the axial compressive load the gap is in compression (sigma_h < 0, so p_c > 0);
    Claes-Heigele elements there with p_c above the limit and |eps| <= 15 % are cartilage."""
    from tcallus.healing import geometry as geo
    _, fields = day1_maps
    sim, f = fields["claes-heigele"]
    gap = sim.region == geo.GAP
    assert np.median(f["hydrostatic_stress_mpa"][gap]) < 0
    assert np.median(f["hydrostatic_pressure_mpa"][gap]) > 0
    sel = (sim.regulated & (f["hydrostatic_pressure_mpa"] > 0.15)
           & (f["max_abs_principal_strain"] <= 0.15))
    assert sel.any()
    assert np.all(f["tissue_code"][sel] == T.CARTILAGE)


def test_config_show_documents_the_theories():
    from tcallus.config import config_to_commented_toml

    text = config_to_commented_toml(Config.default())
    for theory in ("prendergast", "claes-heigele", "carter", "deviatoric", "python:MODULE:FUNCTION"):
        assert theory in text
    for section in ("[regulation.claes_heigele]", "[regulation.carter]", "[regulation.deviatoric]"):
        assert section in text


def _section_values(theory, draw_seed):
    """Every key of the theory's section drawn from its documented range (seeded)."""
    from tcallus import config as tconfig

    rng = np.random.default_rng(draw_seed)
    prefix = f"regulation.{rg.theory_section(theory)}."
    out = {}
    for key, f in tconfig._FIELDS.items():
        if not key.startswith(prefix):
            continue
        m = f.metadata
        if m["choices"]:
            out[key] = str(rng.choice(m["choices"]))
        elif m["kind"] == "float":
            lo, hi = m["min"] or 0.0, m["max"] if m["max"] is not None else 10.0
            out[key] = float(np.exp(rng.uniform(np.log(max(lo, 1e-4)), np.log(hi))))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_theory_sections_fuzzed(seed):
    """Random values of each theory's section (tests/test_fuzz_config.py draws only the
    default theory): either a clean ConfigError naming the section, or a coarse day that
    runs with differentiated codes."""
    for theory in ("claes-heigele", "carter", "deviatoric"):
        values = _section_values(theory, 1000 * seed + len(theory))
        try:
            cfg = coarse(**{"regulation.theory": theory, **values})
        except ConfigError as exc:
            assert f"regulation.{rg.theory_section(theory)}." in str(exc)
            continue
        sim = HealingSimulation(cfg)
        r = sim.advance(sim.initial_state())
        codes = r.fields["tissue_code"][sim.regulated]
        assert set(np.unique(codes)) <= {int(c) for c in DIFFERENTIATED_CODES}
        assert np.isfinite(r.ifs)
