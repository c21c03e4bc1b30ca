"""Cell diffusion on the 3D structured grid (tcallus.healing.diffusion3d) against the 2D
finite-volume scheme (tcallus.healing.diffusion, planar) and its invariants."""
import numpy as np
import pytest

from tcallus.grid import AxisymGrid
from tcallus.grids import StructuredGrid
from tcallus.healing.diffusion import CellDiffusion
from tcallus.healing.diffusion3d import CellDiffusion3D


def test_a_one_voxel_thick_slab_is_the_planar_2d_scheme():
    """ny = 1: no y fluxes, so the 3D scheme on an x-z slab equals the 2D planar scheme on
    the same (graded) x-z grid, with the same domain and source, to round-off."""
    x = np.array([0.0, 0.5, 1.2, 1.5, 2.5, 3.0, 4.1])
    z = np.array([0.0, 0.3, 1.0, 1.6, 2.0, 3.3])
    dom = np.ones((6, 5), bool)
    dom[4:, 3:] = False  # a corner outside the cell domain
    src = np.zeros((6, 5), bool)
    src[0, :] = True  # a source layer along x = 0
    n0 = np.random.default_rng(2).uniform(0, 0.5, (6, 5))
    d2 = CellDiffusion(AxisymGrid(x, z), dom, src, planar=True)
    d3 = CellDiffusion3D(StructuredGrid((x, np.array([0.0, 0.7]), z)), dom[:, None, :],
                         src[:, None, :])
    assert d3.stable_dt(2.0) == pytest.approx(d2.stable_dt(2.0), rel=1e-12)
    n2 = d2.step(n0, 2.0, 1.0)
    n3 = d3.step(n0[:, None, :], 2.0, 1.0)[:, 0, :]
    np.testing.assert_allclose(n3, n2, rtol=1e-13, atol=1e-15)
    assert np.all(n3[src] == 1.0)


@pytest.mark.parametrize("loop", ["fused", "parallel"])
def test_conservation_positivity_and_symmetry(loop):
    a = np.linspace(0.0, 3.0, 8)
    g = StructuredGrid((a, a, a))
    dom = np.ones(g.shape, bool)
    n0 = np.zeros(g.shape)
    n0[3, 3, 3] = 1.0
    n0[0, 0, 0] = 0.5
    d = CellDiffusion3D(g, dom, np.zeros(g.shape, bool), loop=loop)
    n = d.step(n0, 1.5, 0.8)
    assert d.total(n) == pytest.approx(d.total(n0), rel=1e-13)
    assert n.min() >= 0.0
    spike = np.zeros(g.shape)
    spike[3, 3, 3] = 1.0
    s = d.step(spike, 1.5, 0.8)  # a centred spike on a uniform cube spreads symmetrically
    for perm in ((1, 0, 2), (2, 1, 0), (0, 2, 1)):
        np.testing.assert_allclose(s, np.transpose(s, perm), rtol=0, atol=1e-15)
    np.testing.assert_allclose(s, s[::-1, ::-1, ::-1], atol=1e-15)


def test_stability_bound_on_a_uniform_grid():
    hx, hy, hz = 0.5, 0.25, 1.0
    g = StructuredGrid((np.arange(5) * hx, np.arange(5) * hy, np.arange(5) * hz))
    d = CellDiffusion3D(g, np.ones(g.shape, bool), np.zeros(g.shape, bool), safety=1.0)
    bound = 0.5 / (2.0 * (1 / hx ** 2 + 1 / hy ** 2 + 1 / hz ** 2))
    assert d.stable_dt(2.0) == pytest.approx(bound, rel=1e-12)


def test_bad_input():
    g2 = StructuredGrid((np.arange(3.0), np.arange(3.0)))
    with pytest.raises(ValueError, match="3 needed"):
        CellDiffusion3D(g2, np.ones(g2.shape, bool), np.zeros(g2.shape, bool))
    g = StructuredGrid((np.arange(3.0),) * 3)
    with pytest.raises(ValueError, match="mask shape"):
        CellDiffusion3D(g, np.ones((2, 2), bool), np.zeros(g.shape, bool))
    d = CellDiffusion3D(g, np.ones(g.shape, bool), np.zeros(g.shape, bool))
    with pytest.raises(ValueError, match="D=-1"):
        d.step(np.zeros(g.shape), -1.0, 1.0)
