"""Mechano-regulation bands; the rule of mixtures, temporal smoothing and tissue fractions
(healing.materials)."""
import dataclasses

import numpy as np
import pytest

from tcallus.healing import materials as mt
from tcallus.healing import regulation as rg
from tcallus.healing.tissues import (CODE_DTYPE, DIFFERENTIATED_CODES, GRANULATION, TISSUES,
                                     TissueCode, tissue)

T = TissueCode


# --------------------------------------------------------------------------
# tissues (Table 1)
# --------------------------------------------------------------------------
def test_table1_values_and_units():
    expect = {  # name: (E MPa, k m^4/Ns, nu, porosity)
        "granulation": (1, 1e-14, 0.17, 0.8), "fibrous": (2, 1e-14, 0.17, 0.8),
        "cartilage": (10, 5e-15, 0.17, 0.8), "marrow": (2, 1e-14, 0.17, 0.8),
        "immature_bone": (1000, 1e-13, 0.30, 0.8), "mature_bone": (6000, 3.7e-13, 0.30, 0.8),
        "cortical_bone": (20000, 1e-17, 0.30, 0.04)}
    assert set(TISSUES) == set(expect)
    for name, (E, k, nu, phi) in expect.items():
        t = TISSUES[name]
        assert (t.E, t.permeability, t.nu, t.porosity) == (E, k, nu, phi)
        assert t.permeability_mm4 == pytest.approx(k * 1e12, rel=1e-15)
        assert tissue(t.code) is t and tissue(name) is t and t.source
    assert "Hori & Lewis 1982" in TISSUES["cartilage"].source
    assert "Cowin 1999" in TISSUES["cortical_bone"].source
    with pytest.raises(dataclasses.FrozenInstanceError):
        GRANULATION.E = 3.0
    with pytest.raises(KeyError, match="RESORPTION"):
        tissue(T.RESORPTION)
    with pytest.raises(ValueError, match="porosity"):
        dataclasses.replace(GRANULATION, porosity=1.5)


# --------------------------------------------------------------------------
# stimulus and bands
# --------------------------------------------------------------------------
def test_stimulus_formula():
    p = rg.RegulationParams()
    assert rg.stimulus(0.0375, 0.0) == pytest.approx(1.0)
    assert rg.stimulus(0.0, 3.0) == pytest.approx(1.0)
    g, v = np.array([0.01, 0.2]), np.array([1.5, 12.0])
    np.testing.assert_allclose(rg.stimulus(g, v, p), g / 0.0375 + v / 3.0, rtol=1e-15)
    q = rg.RegulationParams(a=0.05, b_um_per_s=2.0)
    np.testing.assert_allclose(rg.stimulus(g, v, q), g / 0.05 + v / 2.0, rtol=1e-15)
    with pytest.raises(ValueError, match="gamma"):
        rg.stimulus(-0.1, 1.0)
    with pytest.raises(ValueError, match="v_um_s"):
        rg.stimulus(0.1, np.nan)


def test_classify_every_band_and_threshold():
    S = np.array([10.0, 3.0 + 1e-12, 3.0, 2.0, 1.0 + 1e-12, 1.0, 0.5, 0.267 + 1e-12, 0.267,
                  0.1, 0.01 + 1e-12, 0.01, 0.001, 0.0])
    expect = [T.FIBROUS, T.FIBROUS, T.CARTILAGE, T.CARTILAGE, T.CARTILAGE, T.IMMATURE_BONE,
              T.IMMATURE_BONE, T.IMMATURE_BONE, T.MATURE_BONE, T.MATURE_BONE, T.MATURE_BONE,
              T.RESORPTION, T.RESORPTION, T.RESORPTION]
    codes = rg.classify(S)
    assert codes.dtype == CODE_DTYPE
    np.testing.assert_array_equal(codes, np.array(expect))
    assert rg.classify(np.inf) == T.FIBROUS
    np.testing.assert_array_equal(rg.classify(S.reshape(2, 7)), np.array(expect).reshape(2, 7))
    with pytest.raises(ValueError, match="NaN"):
        rg.classify([np.nan])
    # custom thresholds
    p = rg.RegulationParams(cartilage_max=5.0)
    assert rg.classify(4.0, p) == T.CARTILAGE and rg.classify(5.0 + 1e-9, p) == T.FIBROUS
    assert rg.regulate(0.0375 * 3.0, 0.0) == T.CARTILAGE  # S == 3 exactly


@pytest.mark.parametrize("field, value, match", [
    ("a", 0.0, r"RegulationParams\.a=0\.0 must be a finite number > 0"),
    ("b_um_per_s", -3.0, r"RegulationParams\.b_um_per_s"),
    ("resorption_max", np.inf, r"RegulationParams\.resorption_max"),
    ("mature_bone_max", 0.005, r"RegulationParams\.mature_bone_max=0\.005 must be > "
                               r"resorption_max=0\.01"),
    ("immature_bone_max", 4.0, r"cartilage_max=3 must be > immature_bone_max=4"),
    ("cartilage_max", 1.0, r"RegulationParams\.cartilage_max=1 must be > immature_bone_max=1 "
                           r"\(thresholds must increase: resorption_max < mature_bone_max"),
])
def test_bad_params_name_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        rg.RegulationParams(**{field: value})


# --------------------------------------------------------------------------
# rule of mixtures
# --------------------------------------------------------------------------
def test_mix_endpoints_linearity_and_log():
    f = np.linspace(0.0, 1.0, 11)
    m = mt.mix(1.0, 1000.0, f)
    assert m[0] == 1.0 and m[-1] == 1000.0
    np.testing.assert_allclose(np.diff(m, 2), 0.0, atol=1e-10)  # linear in f
    assert mt.mix(1.0, 1000.0, 0.3) == pytest.approx(0.7 + 300.0)
    lg = mt.mix(1e-2, 1e2, f, mode="log")
    np.testing.assert_allclose(lg[[0, 5, -1]], [1e-2, 1.0, 1e2], rtol=1e-12)
    np.testing.assert_allclose(np.diff(np.log(lg), 2), 0.0, atol=1e-12)  # log-linear
    assert mt.mix(2.0, 4.0, 1.0 + 1e-12) == 4.0  # round-off above 1 clipped
    with pytest.raises(ValueError, match="n_over_nmax"):
        mt.mix(1.0, 2.0, 1.1)
    with pytest.raises(ValueError, match="mode"):
        mt.mix(1.0, 2.0, 0.5, mode="cubic")


def test_mixed_properties():
    bone = TISSUES["mature_bone"]
    kb = bone.permeability_mm4
    E, nu, k = mt.mixed_properties(bone.E, bone.nu, kb, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(E, [1.0, 3000.5, 6000.0])
    np.testing.assert_allclose(nu, [0.17, 0.235, 0.30])
    np.testing.assert_allclose(k, [1e-2, 0.5 * (1e-2 + 0.37), 0.37])  # mm^4/(N s)
    _, _, klog = mt.mixed_properties(bone.E, bone.nu, kb, 0.5, perm_mixing="log")
    assert klog == pytest.approx(np.sqrt(1e-2 * 0.37))
    with pytest.raises(ValueError, match="perm_mixing"):
        mt.mixed_properties(1.0, 0.2, 1.0, 0.5, perm_mixing="harmonic")


# --------------------------------------------------------------------------
# temporal smoothing and fractions
# --------------------------------------------------------------------------
def test_history_window_mean_before_and_after_ten_days():
    h = mt.TissueHistory(3, window_days=10)
    E0, nu0, k0 = h.mean_properties()  # nothing recorded yet: granulation
    np.testing.assert_allclose(E0, 1.0)
    np.testing.assert_allclose(nu0, 0.17)
    np.testing.assert_allclose(k0, 1e-2)
    fib, bone = TISSUES["fibrous"], TISSUES["mature_bone"]
    for _ in range(4):  # 4 days fibrous
        h.push(np.full(3, T.FIBROUS))
    assert h.days_filled == 4
    np.testing.assert_allclose(h.mean_properties()[0], fib.E)
    for _ in range(4):  # + 4 days mature bone: mean over 8 filled days
        h.push(np.full(3, T.MATURE_BONE))
    E, nu, k = h.mean_properties()
    np.testing.assert_allclose(E, 0.5 * (fib.E + bone.E))
    np.testing.assert_allclose(nu, 0.5 * (fib.nu + bone.nu))
    np.testing.assert_allclose(k, 0.5 * (fib.permeability_mm4 + bone.permeability_mm4))
    for _ in range(8):  # 16 days: the last 10 are all bone
        h.push(np.full(3, T.MATURE_BONE))
    assert h.days_filled == 10
    np.testing.assert_allclose(h.mean_properties()[0], bone.E)
    h.push(np.array([T.CARTILAGE, T.MATURE_BONE, T.RESORPTION]))  # day 17 drops day 7
    E, _, k = h.mean_properties()
    np.testing.assert_allclose(E, [(9 * bone.E + 10.0) / 10, bone.E, (9 * bone.E + 1.0) / 10])
    _, _, klog = h.mean_properties(perm_mixing="log")
    assert klog[2] == pytest.approx(np.exp((9 * np.log(0.37) + np.log(1e-2)) / 10))


def test_history_mixed_window_exact_mean():
    rng = np.random.default_rng(5)
    days = rng.choice([int(c) for c in DIFFERENTIATED_CODES], size=(23, 50))
    h = mt.TissueHistory(50)
    E_tab, nu_tab, k_tab = mt.property_table()
    for d in days:
        h.push(d)
    np.testing.assert_allclose(h.mean_properties()[0], E_tab[days[-10:]].mean(0), rtol=1e-14)
    np.testing.assert_allclose(h.mean_properties()[2], k_tab[days[-10:]].mean(0), rtol=1e-14)


def test_resorption_property_set_is_configurable():
    E, nu, k = mt.property_table()
    assert (E[T.RESORPTION], nu[T.RESORPTION]) == (GRANULATION.E, GRANULATION.nu)
    E, _, k = mt.property_table(resorbed_as="marrow")
    assert E[T.RESORPTION] == TISSUES["marrow"].E
    h = mt.TissueHistory(2, resorbed_as="marrow")
    h.push(np.array([T.RESORPTION, T.RESORPTION]))
    np.testing.assert_allclose(h.mean_properties()[0], 2.0)
    with pytest.raises(ValueError, match="resorbed_as"):
        mt.TissueHistory(2, resorbed_as="bone")
    with pytest.raises(ValueError, match="differentiated tissue codes"):
        h.push(np.array([T.GRANULATION, T.FIBROUS]))
    with pytest.raises(ValueError, match="shape"):
        h.push(np.array([T.FIBROUS]))


def test_history_with_custom_table():
    E, nu, k = (a.copy() for a in mt.property_table())
    E[T.GRANULATION], E[T.CARTILAGE] = 0.5, 15.0
    h = mt.TissueHistory(2, table=(E, nu, k))
    np.testing.assert_allclose(h.mean_properties()[0], 0.5)  # empty: granulation row
    h.push(np.array([T.CARTILAGE, T.FIBROUS]))
    np.testing.assert_allclose(h.mean_properties()[0], [15.0, 2.0])
    with pytest.raises(ValueError, match="table"):
        mt.TissueHistory(2, table=(E[:3], nu, k))


def test_tissue_fractions_sum_to_one():
    rng = np.random.default_rng(6)
    h = mt.TissueHistory(40)
    f = rng.random(40)
    fr = h.tissue_fractions(f)
    np.testing.assert_allclose(fr["granulation"], 1.0)
    for day in range(13):
        h.push(rng.choice([int(c) for c in DIFFERENTIATED_CODES], size=40))
        fr = h.tissue_fractions(f)
        assert tuple(fr) == mt.FRACTION_NAMES
        np.testing.assert_allclose(sum(fr.values()), 1.0, rtol=0, atol=1e-14)
        assert all(np.all(v >= 0) for v in fr.values())
    np.testing.assert_allclose(fr["granulation"], 1.0 - f)
    h2 = mt.TissueHistory(1)
    for c in (T.FIBROUS, T.FIBROUS, T.CARTILAGE, T.RESORPTION):
        h2.push(np.array([c]))
    fr = h2.tissue_fractions(0.8)
    assert fr["fibrous"][0] == pytest.approx(0.4) and fr["cartilage"][0] == pytest.approx(0.2)
    assert fr["resorbed"][0] == pytest.approx(0.2) and fr["granulation"][0] == pytest.approx(0.2)
