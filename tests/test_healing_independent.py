"""IFS of a uniform-material callus against an independent finite-element code.

All tissues get the same drained elastic properties and a permeability so high
that the 0.5 s ramp is fully drained; the healing pipeline's day-0 IFS must
then equal the linear-elastic IFS of the same geometry computed with
scikit-fem (its own axisymmetric weak form, quadrature, facet load integration
and Dirichlet handling), to the quadrature-level difference between the two.
"""
import numpy as np
import pytest

from tcallus.config import Config
from tcallus.healing.simulation import HealingSimulation

skfem = pytest.importorskip("skfem")

E, NU, K_SI = 50.0, 0.3, 1e-8  # MPa, -, m^4/(N s): drained within one ramp step


def skfem_ifs(model, force=500.0):
    from skfem import (Basis, BilinearForm, ElementQuad1, ElementVector, FacetBasis,
                       LinearForm, MeshQuad, condense, solve)

    g = model.grid
    R, Z = g.node_coords()
    act = g.active.ravel()
    en = g.element_nodes()[act]
    used, inv = np.unique(en, return_inverse=True)
    mesh = MeshQuad(np.stack([R.ravel()[used], Z.ravel()[used]]), inv.reshape(en.shape).T)
    e = ElementVector(ElementQuad1())
    basis = Basis(mesh, e, intorder=4)
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    mu = E / (2 * (1 + NU))

    def strains(u, r):
        return u.grad[0][0], u.grad[1][1], u[0] / r, u.grad[0][1] + u.grad[1][0]

    @BilinearForm
    def stiffness(u, v, w):
        r = w.x[0]
        eu, ev = strains(u, r), strains(v, r)
        tr_u, tr_v = eu[0] + eu[1] + eu[2], ev[0] + ev[1] + ev[2]
        return 2 * np.pi * r * (lam * tr_u * tr_v
                                + 2 * mu * (eu[0] * ev[0] + eu[1] * ev[1] + eu[2] * ev[2])
                                + mu * eu[3] * ev[3])

    d = model.dims
    L = d.model_half_length
    area = np.pi * (d.cortex_outer_radius ** 2 - d.cortex_inner_radius ** 2)
    top = mesh.facets_satisfying(lambda x: (np.abs(x[1] - L) < 1e-9)
                                 & (x[0] > d.cortex_inner_radius - 1e-9)
                                 & (x[0] < d.cortex_outer_radius + 1e-9))
    fb = FacetBasis(mesh, e, facets=top, intorder=4)

    @LinearForm
    def traction(v, w):
        return -2 * np.pi * w.x[0] * (force / area) * v[1]

    A = stiffness.assemble(basis)
    b = traction.assemble(fb)
    D = np.concatenate([basis.get_dofs(lambda x: np.abs(x[0]) < 1e-12).nodal["u^1"],
                        basis.get_dofs(lambda x: np.abs(x[1]) < 1e-12).nodal["u^2"]])
    u = solve(*condense(A, b, D=D))
    uz = u[basis.nodal_dofs[1]]  # per mesh node
    ifs_nodes = np.flatnonzero(model.ifs_nodes.ravel())
    pos = np.searchsorted(used, ifs_nodes)
    return -uz[pos].mean() / (d.gap / 2)


def test_uniform_drained_ifs_matches_scikit_fem():
    kw = {"model.element_size": 1.0, "mechanics.kinematics": "small"}  # linear elasticity
    for t in ("granulation", "marrow", "cortical_bone"):
        kw.update({f"tissues.{t}.E": E, f"tissues.{t}.nu": NU, f"tissues.{t}.permeability": K_SI})
    sim = HealingSimulation(Config.default().replace(**kw))
    r = sim.advance(sim.initial_state())
    assert np.abs(r.fields["p"]).max() < 1e-3 * 500 / 452  # drained: pressure ~0 vs the traction
    ref = skfem_ifs(sim.geometry)
    assert r.ifs == pytest.approx(ref, rel=1e-3)  # measured 1.5e-4
