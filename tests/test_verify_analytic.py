"""Checks of the closed-form benchmark solutions in :mod:`tcallus.verify.analytic`."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, trapezoid
from scipy.optimize import minimize_scalar

from tcallus.verify import analytic as an

# --------------------------------------------------------------------------
# Terzaghi / confined compression
# --------------------------------------------------------------------------
TZ = dict(E=0.8, nu=0.2, k=0.05, h=2.0, sigma0=0.1)


def _tz_time_scale() -> float:
    """h^2 / c."""
    return TZ["h"] ** 2 / (TZ["k"] * an.aggregate_modulus(TZ["E"], TZ["nu"]))


def test_terzaghi_initial_pressure_equals_load_inside():
    z = np.linspace(0.05, 0.9, 12) * TZ["h"]
    p = an.terzaghi_pressure(z, 1e-6 * _tz_time_scale(), **TZ, n_terms=2000)
    np.testing.assert_allclose(p, TZ["sigma0"], rtol=1e-3)


def test_terzaghi_drained_top_and_decay():
    t = np.array([0.0, 1e-3, 0.1, 1.0]) * _tz_time_scale()
    np.testing.assert_allclose(an.terzaghi_pressure(TZ["h"], t, **TZ), 0.0, atol=1e-12)
    p_late = an.terzaghi_pressure(np.linspace(0, TZ["h"], 5), 20 * _tz_time_scale(), **TZ)
    np.testing.assert_allclose(p_late, 0.0, atol=1e-12)


def test_terzaghi_top_displacement_limits():
    H_A = an.aggregate_modulus(TZ["E"], TZ["nu"])
    w_inf = TZ["sigma0"] * TZ["h"] / H_A
    T = _tz_time_scale()
    # t = 0: only the truncation remainder sum_{n>=N} 2/m_n^2 ~ 0.2/N is left
    assert an.terzaghi_top_displacement(0.0, **TZ, n_terms=5000) == pytest.approx(0.0, abs=1e-4 * w_inf)
    assert an.terzaghi_top_displacement(20 * T, **TZ) == pytest.approx(w_inf, rel=1e-12)
    w = an.terzaghi_top_displacement(np.linspace(0, 2, 50) * T, **TZ)
    assert np.all(np.diff(w) > 0)
    # early time: w ~ (sigma0 h/H_A) * 2 sqrt(c t / (pi h^2))
    s = 1e-4
    assert an.terzaghi_top_displacement(s * T, **TZ, n_terms=5000) == pytest.approx(
        w_inf * 2 * np.sqrt(s / np.pi), rel=1e-3)


def test_terzaghi_broadcasting():
    z = np.linspace(0, TZ["h"], 7)
    t = np.array([0.01, 0.1, 1.0]) * _tz_time_scale()
    grid = an.terzaghi_pressure(z[:, None], t[None, :], **TZ)
    assert grid.shape == (7, 3)
    np.testing.assert_allclose(grid[:, 1], an.terzaghi_pressure(z, t[1], **TZ))


@pytest.mark.parametrize("s", [0.02, 0.1, 0.3, 0.8])
def test_terzaghi_ramp_matches_numeric_duhamel(s):
    T = _tz_time_scale()
    t0, t = 0.2 * T, s * T
    kw = {key: v for key, v in TZ.items() if key != "sigma0"}
    zs = (0.0, 0.4 * TZ["h"], 0.9 * TZ["h"])
    for z in zs:
        num = quad(lambda u: an.terzaghi_pressure(z, t - u, **kw, sigma0=1.0), 0, min(t, t0),
                   limit=200)[0] * TZ["sigma0"] / t0
        assert an.terzaghi_pressure_ramp(z, t, **TZ, t0=t0) == pytest.approx(num, rel=1e-6, abs=1e-9)
    num = quad(lambda u: an.terzaghi_top_displacement(t - u, **kw, sigma0=1.0), 0, min(t, t0),
               limit=200)[0] * TZ["sigma0"] / t0
    assert an.terzaghi_top_displacement_ramp(t, **TZ, t0=t0) == pytest.approx(num, rel=1e-6)


def test_terzaghi_ramp_limits():
    T = _tz_time_scale()
    H_A = an.aggregate_modulus(TZ["E"], TZ["nu"])
    assert an.terzaghi_top_displacement_ramp(0.0, **TZ, t0=0.3 * T) == pytest.approx(0.0, abs=1e-15)
    assert an.terzaghi_top_displacement_ramp(20 * T, **TZ, t0=0.3 * T) == pytest.approx(
        TZ["sigma0"] * TZ["h"] / H_A, rel=1e-12)
    # very slow ramp: drained, p -> 0 and w follows the load
    t0 = 1e4 * T
    assert an.terzaghi_top_displacement_ramp(0.5 * t0, **TZ, t0=t0) == pytest.approx(
        0.5 * TZ["sigma0"] * TZ["h"] / H_A, rel=1e-3)


# --------------------------------------------------------------------------
# Armstrong, Lai & Mow 1984 / unconfined compression
# --------------------------------------------------------------------------
@pytest.mark.parametrize("nu, expected", [
    (0.3, [2.0095, 5.3775, 8.5645]),
    (0.17, [1.7937, 5.3197, 8.5292]),
])
def test_armstrong_roots_known_values(nu, expected):
    np.testing.assert_allclose(an.armstrong_roots(nu, 3), expected, atol=6e-5)


@pytest.mark.parametrize("nu", [-0.9, 0.0, 0.17, 0.3, 0.45, 0.499])
def test_armstrong_roots_are_roots_and_ordered(nu):
    from scipy.special import j0, j1
    lam, mu = an.lame(1.0, nu)
    H_A = lam + 2 * mu
    x = an.armstrong_roots(nu, 500)
    assert x.size == 500 and np.all(np.diff(x) > 2.5) and x[0] > 0
    np.testing.assert_allclose(3 * H_A * j0(x) - 8 * mu * j1(x) / x, 0.0, atol=1e-10)


UC = dict(E=1.0, nu=0.17, k=1.0, a=1.0, sigma0=0.05)


def _tau(p: dict) -> float:
    return p["a"] ** 2 / (an.aggregate_modulus(p["E"], p["nu"]) * p["k"])


def test_unconfined_instantaneous_response():
    lam, mu = an.lame(UC["E"], UC["nu"])
    s0 = UC["sigma0"]
    # t = 0 exactly: only the truncation tail (~1e-5 relative at 3000 terms)
    assert an.unconfined_axial_strain(0.0, **UC, n_terms=3000) == pytest.approx(s0 / (3 * mu), rel=1e-4)
    assert an.unconfined_rim_displacement(0.0, **UC, n_terms=3000) == pytest.approx(s0 / (6 * mu), rel=1e-4)
    # t = 1e-6 tau: the true response has already moved by ~3e-4 (grows like sqrt(t))
    t = 1e-6 * _tau(UC)
    assert an.unconfined_axial_strain(t, **UC, n_terms=3000) == pytest.approx(s0 / (3 * mu), rel=1e-3)
    assert an.unconfined_rim_displacement(t, **UC, n_terms=3000) == pytest.approx(s0 / (6 * mu), rel=1e-3)
    # p(0, 0+) = sigma0/3; at 1e-6 tau the true p(0) is already ~1e-3 above it
    assert an.unconfined_pressure(0.0, t, **UC, n_terms=3000) == pytest.approx(s0 / 3, rel=2e-3)
    r = np.array([0.0, 0.3, 0.6]) * UC["a"]
    np.testing.assert_allclose(an.unconfined_pressure(r, t, **UC, n_terms=3000), s0 / 3, rtol=2e-3)


def test_unconfined_series_sum_identity():
    """sum_n C_n = 1/E - 1/(3 mu) (so eps(0+) = sigma0/(3 mu) exactly)."""
    nu = UC["nu"]
    lam, mu = an.lame(UC["E"], nu)
    H_A = lam + 2 * mu
    x = an.armstrong_roots(nu, 20000)
    C = 4 * H_A / (9 * H_A**2 * x**2 - 48 * mu * H_A + 64 * mu**2)
    tail = 4 / (9 * H_A * np.pi**2 * x.size)  # sum_{n>N} 4/(9 H_A (n pi)^2)
    assert C.sum() + tail == pytest.approx(1 / UC["E"] - 1 / (3 * mu), rel=1e-6)


def test_unconfined_strain_sum_and_long_time():
    t = np.array([0.0, 1e-3, 0.05, 0.3, 1.0, 3.0]) * _tau(UC)
    eps = an.unconfined_axial_strain(t, **UC)
    ur = an.unconfined_rim_displacement(t, **UC)
    np.testing.assert_allclose(eps + ur, (1 + UC["nu"]) * UC["sigma0"] / UC["E"], rtol=1e-12)
    assert np.all(np.diff(eps) > 0) and np.all(np.diff(ur) < 0)
    late = 30 * _tau(UC)
    assert an.unconfined_axial_strain(late, **UC) == pytest.approx(UC["sigma0"] / UC["E"], rel=1e-10)
    assert an.unconfined_rim_displacement(late, **UC) == pytest.approx(
        UC["nu"] * UC["sigma0"] / UC["E"], rel=1e-10)
    np.testing.assert_allclose(an.unconfined_pressure([0.0, 0.5, 1.0], late, **UC), 0.0, atol=1e-12)


def test_unconfined_pressure_rim_and_force_balance():
    """p(a) = 0 and the area-mean pressure balances the load with the solid stress.

    mean(p) = sigma0 + lam (2 u_a/a - eps) - 2 mu eps (axial equilibrium with
    uniform axial strain and mean volumetric strain 2 u_a/a - eps); this ties
    the pressure series to the independent C_n series.
    """
    lam, mu = an.lame(UC["E"], UC["nu"])
    r = np.linspace(0, UC["a"], 4001)
    for s in (0.005, 0.05, 0.2, 1.0):
        t = s * _tau(UC)
        p = an.unconfined_pressure(r, t, **UC, n_terms=400)
        assert p[-1] == pytest.approx(0.0, abs=1e-12)
        mean_p = trapezoid(p * 2 * r, r) / UC["a"] ** 2
        eps = an.unconfined_axial_strain(t, **UC, n_terms=400)
        ur = an.unconfined_rim_displacement(t, **UC, n_terms=400)
        expected = UC["sigma0"] + lam * (2 * ur - eps) - 2 * mu * eps
        assert mean_p == pytest.approx(expected, rel=1e-5)


def _peak_center_pressure(nu: float) -> tuple[float, float]:
    p = dict(UC, nu=nu, sigma0=1.0)
    tau = _tau(p)
    res = minimize_scalar(lambda s: -an.unconfined_pressure(0.0, s * tau, **p, n_terms=200),
                          bounds=(1e-3, 0.5), method="bounded", options={"xatol": 1e-6})
    return -res.fun, res.x


@pytest.mark.parametrize("nu, p_max, s_max", [
    (0.17, 0.43184, 0.0663),  # found here; cross-checked with a finite-difference solution
    (0.3, 0.39596, 0.0563),   # the "about 0.395 sigma0 near 0.05 tau" value
])
def test_unconfined_mandel_cryer_overshoot(nu, p_max, s_max):
    peak, s = _peak_center_pressure(nu)
    assert peak == pytest.approx(p_max, abs=1e-4)
    assert s == pytest.approx(s_max, abs=1e-3)
    assert peak > 1 / 3


# E = 1 MPa, nu = 0.17, a = 1 mm, t0 = 0.5 s; eps E / sigma0 at t = 0.25, 0.5, 1 s
@pytest.mark.parametrize("k, expected", [
    (1.0, [0.4365, 0.9102, 0.9843]),   # k = 1e-12 m^4/(N s)
    (1e-2, [0.3941, 0.7917, 0.8018]),  # k = 1e-14 m^4/(N s), near undrained E/(3 mu) = 0.78
])
def test_unconfined_ramp_reference_values(k, expected):
    eps = an.unconfined_axial_strain_ramp([0.25, 0.5, 1.0], E=1.0, nu=0.17, k=k, a=1.0,
                                          sigma0=1.0, t0=0.5)
    np.testing.assert_allclose(eps, expected, atol=2e-3)


@pytest.mark.parametrize("s", [0.01, 0.1, 0.25, 0.6])
def test_unconfined_ramp_matches_numeric_duhamel(s):
    tau = _tau(UC)
    t0, t = 0.2 * tau, s * tau
    kw = {key: v for key, v in UC.items() if key != "sigma0"}
    lim = min(t, t0)
    scale = UC["sigma0"] / t0

    def duhamel(step):
        return quad(lambda u: step(t - u), 0, lim, limit=200)[0] * scale

    assert an.unconfined_axial_strain_ramp(t, **UC, t0=t0) == pytest.approx(
        duhamel(lambda x: an.unconfined_axial_strain(x, **kw, sigma0=1.0)), rel=1e-7)
    assert an.unconfined_rim_displacement_ramp(t, **UC, t0=t0) == pytest.approx(
        duhamel(lambda x: an.unconfined_rim_displacement(x, **kw, sigma0=1.0)), rel=1e-7)
    for r in (0.0, 0.5 * UC["a"]):
        assert an.unconfined_pressure_ramp(r, t, **UC, t0=t0) == pytest.approx(
            duhamel(lambda x: an.unconfined_pressure(r, x, **kw, sigma0=1.0)), rel=1e-5, abs=1e-10)


def test_unconfined_ramp_consistency_and_limits():
    tau = _tau(UC)
    t0 = 0.3 * tau
    t = np.array([0.0, 0.1, 0.3, 0.7, 30.0]) * tau
    eps = an.unconfined_axial_strain_ramp(t, **UC, t0=t0)
    ur = an.unconfined_rim_displacement_ramp(t, **UC, t0=t0)
    load = UC["sigma0"] * np.minimum(t, t0) / t0
    np.testing.assert_allclose(eps + ur, (1 + UC["nu"]) * load / UC["E"], rtol=1e-12, atol=1e-18)
    assert eps[0] == 0.0 and eps[-1] == pytest.approx(UC["sigma0"] / UC["E"], rel=1e-10)
    p = an.unconfined_pressure_ramp(np.array([0.0, 1.0])[:, None], t, **UC, t0=t0)
    assert p.shape == (2, t.size)
    np.testing.assert_allclose(p[:, 0], 0.0, atol=0)       # no load yet
    np.testing.assert_allclose(p[:, -1], 0.0, atol=1e-12)  # drained
    np.testing.assert_allclose(p[1], 0.0, atol=1e-12)      # drained rim
    # very fast ramp -> step response after the ramp
    t0 = 1e-7 * tau
    for x in (0.05, 0.3):
        assert an.unconfined_axial_strain_ramp(x * tau, **UC, t0=t0) == pytest.approx(
            an.unconfined_axial_strain(x * tau, **UC), rel=1e-6)
        assert an.unconfined_pressure_ramp(0.0, x * tau, **UC, t0=t0) == pytest.approx(
            an.unconfined_pressure(0.0, x * tau, **UC), rel=1e-6)


# --------------------------------------------------------------------------
# argument validation
# --------------------------------------------------------------------------
@pytest.mark.parametrize("func, kwargs, name", [
    (an.terzaghi_top_displacement, dict(TZ, E=0.0), "E"),
    (an.terzaghi_top_displacement, dict(TZ, nu=0.5), "nu"),
    (an.terzaghi_top_displacement, dict(TZ, nu=-1.0), "nu"),
    (an.terzaghi_top_displacement, dict(TZ, k=-1.0), "k"),
    (an.terzaghi_top_displacement, dict(TZ, h=0.0), "h"),
    (an.terzaghi_top_displacement_ramp, dict(TZ, t0=0.0), "t0"),
    (an.unconfined_axial_strain, dict(UC, E=-2.0), "E"),
    (an.unconfined_axial_strain, dict(UC, nu=0.6), "nu"),
    (an.unconfined_axial_strain, dict(UC, k=0.0), "k"),
    (an.unconfined_axial_strain, dict(UC, a=-1.0), "a"),
    (an.unconfined_axial_strain_ramp, dict(UC, t0=-1.0), "t0"),
])
def test_invalid_parameters_raise(func, kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        func(1.0, **kwargs)


def test_invalid_time_and_roots_raise():
    with pytest.raises(ValueError, match="t must"):
        an.unconfined_axial_strain(-1.0, **UC)
    with pytest.raises(ValueError, match="nu"):
        an.armstrong_roots(0.5, 3)
    with pytest.raises(ValueError, match="n_terms"):
        an.armstrong_roots(0.3, 0)
