"""The multifrontal signed-Cholesky factorisation (tcallus.linsolve.direct.multifrontal)
against scipy's SuperLU on the same assembled step matrices."""
import logging

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tcallus.healing import geometry as geo
from tcallus.poro.assembly import PoroSystem
from tcallus.poro.dofs import BoundaryConditions
from tcallus.linsolve.direct.multifrontal import (FactorisationError, MultifrontalFactor, Symbolic,
                                       task_roots)
from tcallus.linsolve.base import StepSystem
from tcallus.linsolve.direct.solver import DirectSolver
from tcallus.verify.callus_case import contrast_materials

DT = 0.05


def callus_system(h=1.0, load_mode="traction", seed=None):
    """The callus model with cortex / callus / marrow contrast (1 MPa .. 20 GPa),
    void elements outside the callus; ``seed``: random per-element E and k."""
    cm = geo.build_callus_model(h=h)
    bc = BoundaryConditions(fix_ur=cm.axis_nodes, fix_uz=cm.symmetry_nodes,
                            drained=cm.drained_nodes, load_mode=load_mode,
                            load_faces=cm.load_faces, load_nodes=cm.load_nodes)
    system = PoroSystem(cm.grid, bc)
    system.set_materials(contrast_materials(cm, seed))
    return system


def refined_splu(A, b):
    lu = spla.splu(A.tocsc())
    x = lu.solve(b)
    for _ in range(3):
        x = x + lu.solve(b - A @ x)
    return x


@pytest.fixture(scope="module")
def callus():
    system = callus_system(h=1.0)
    A = system.matrix(DT)
    return system, A, Symbolic(system.hints, system.dofs.n_u, A)


def rhs_for(A, seed=0):
    return np.random.default_rng(seed).standard_normal(A.shape[0])


def test_symbolic_eliminates_every_unknown_once(callus):
    system, A, sym = callus
    own = np.concatenate([f.own for f in sym.fronts])
    assert np.array_equal(np.sort(own), np.arange(system.n))
    assert np.array_equal(np.sort(sym.pos), np.arange(system.n))
    for f, fr in enumerate(sym.fronts):
        # the boundary is eliminated later than the front, by an ancestor
        assert np.all(sym.pos[fr.bnd] > sym.pos[fr.own].max())
        # displacements before pressures within a front
        assert np.all(fr.own[:fr.n_own_u] < system.dofs.n_u)
        assert np.all(fr.own[fr.n_own_u:] >= system.dofs.n_u)
        for c in fr.children:
            assert c < f and sym.first[f] <= sym.first[c]
    assert sym.fronts[-1].bnd.size == 0


def test_solution_matches_scipy_splu(callus):
    _, A, sym = callus
    b = rhs_for(A)
    x = MultifrontalFactor(sym, A).solve(b)
    ref = refined_splu(A, b)
    assert np.linalg.norm(A @ x - b) / np.linalg.norm(b) < 1e-11
    assert np.abs(x - ref).max() / np.abs(ref).max() < 1e-9


def test_factor_reconstructs_the_matrix():
    """L J L^T == A entry by entry on a small system (dense check)."""
    system = callus_system(h=3.0, seed=1)
    A = system.matrix(DT)
    sym = Symbolic(system.hints, system.dofs.n_u, A, leaf=4)
    F = MultifrontalFactor(sym, A)
    n = system.n
    L = np.zeros((n, n))
    for fid, fr in enumerate(sym.fronts):
        L[np.ix_(fr.own, fr.own)] = F.lower(fid)
        if F.L21[fid] is not None:
            L[np.ix_(fr.bnd, fr.own)] = F.L21[fid]
    LJLt = L @ np.diag(sym.sign) @ L.T
    Ad = A.toarray()
    assert np.abs(LJLt - Ad).max() < 1e-12 * np.abs(Ad).max()


@pytest.mark.parametrize("leaf", [4, 16, 64])
def test_leaf_size_changes_nothing_but_rounding(callus, leaf):
    system, A, sym = callus
    b = rhs_for(A, 2)
    x0 = MultifrontalFactor(sym, A).solve(b)
    x = MultifrontalFactor(Symbolic(system.hints, system.dofs.n_u, A, leaf=leaf), A).solve(b)
    assert np.abs(x - x0).max() / np.abs(x0).max() < 1e-10


@pytest.mark.parametrize("threads", [2, 3])
def test_threads_give_bitwise_identical_factors(callus, threads):
    _, A, sym = callus
    b = rhs_for(A, 3)
    x1 = MultifrontalFactor(sym, A, threads=1).solve(b)
    xt = MultifrontalFactor(sym, A, threads=threads).solve(b)
    assert np.array_equal(x1, xt)


def test_task_roots_are_independent_subtrees(callus):
    _, _, sym = callus
    roots, tops = task_roots(sym, 4)
    assert len(roots) >= 4
    covered = np.zeros(len(sym.fronts), dtype=int)
    for r in roots:
        covered[sym.first[r]:r + 1] += 1
    covered[tops] += 1
    assert np.all(covered == 1)  # every front exactly once


def test_rigid_platen_unknown_shared_by_many_nodes():
    system = callus_system(h=1.5, load_mode="rigid", seed=4)
    assert system.dofs.load_dof >= 0
    A = system.matrix(DT)
    sym = Symbolic(system.hints, system.dofs.n_u, A)
    assert system.dofs.load_dof in sym.fronts[-1].own  # eliminated last, at the root
    b = rhs_for(A, 5)
    x = MultifrontalFactor(sym, A).solve(b)
    ref = refined_splu(A, b)
    assert np.abs(x - ref).max() / np.abs(ref).max() < 1e-9


def test_new_materials_reuse_the_symbolic_analysis(callus):
    system, A, sym = callus
    other = callus_system(h=1.0, seed=7)
    A2 = other.matrix(0.5)
    assert sym.matches(A2)
    b = rhs_for(A2, 6)
    x = MultifrontalFactor(sym, A2).solve(b)
    assert np.linalg.norm(A2 @ x - b) / np.linalg.norm(b) < 1e-11


def test_pattern_mismatch_is_refused(callus):
    _, A, sym = callus
    B = A.tolil()
    B[0, A.shape[0] - 1] = B[A.shape[0] - 1, 0] = 1e-3
    with pytest.raises(ValueError, match="pattern"):
        MultifrontalFactor(sym, B.tocsr())


def test_not_quasi_definite_raises_and_direct_falls_back(callus, caplog):
    system, A, sym = callus
    n_u = system.dofs.n_u
    bad = A.copy()  # same pattern, K block negated: not quasi-definite
    rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    bad.data[(rows < n_u) & (A.indices < n_u)] *= -1.0
    with pytest.raises(FactorisationError, match="not definite"):
        MultifrontalFactor(sym, bad)

    st = system.step_system(DT)  # a step system whose matrix is the bad one
    fake = StepSystem(K=st.K, Q=st.Q, C=st.C, hints=system.hints, structure="bad", dt=DT,
                      full=lambda: bad)

    solver = DirectSolver()
    with caplog.at_level(logging.WARNING, logger="tcallus.linsolve.direct.solver"):
        solver.prepare(fake)
    assert "falling back" in caplog.text and solver.active_method == "colamd"
    b = rhs_for(A, 8)
    x = solver.solve(b)
    assert np.linalg.norm(bad @ x - b) / np.linalg.norm(b) < 1e-8


def test_direct_solver_methods_agree(callus):
    system, A, _ = callus
    b = rhs_for(A, 9)
    xs = {}
    for method in ("multifrontal", "superlu"):
        s = DirectSolver(method=method)
        s.prepare(system, DT)
        xs[method] = s.solve(b)
        assert s.factor_bytes > 0 and s.active_method == method
    ref = xs["superlu"]
    assert np.abs(xs["multifrontal"] - ref).max() / np.abs(ref).max() < 1e-9


def test_factor_stores_less_than_superlu(callus):
    """One triangle of dense fronts vs SuperLU's L and U in the same order."""
    system, A, sym = callus
    mf, lu = DirectSolver(method="multifrontal"), DirectSolver(method="superlu")
    mf.prepare(system, DT)
    lu.prepare(system, DT)
    assert mf.factor_bytes < lu.factor_bytes


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="method"):
        DirectSolver(method="cholmod")
    with pytest.raises(ValueError, match=r"processes=-1 must be >= 0"):
        DirectSolver(processes=-1)


def _box_tree_2d_before(n_i, n_j, leaf):
    """box_tree as it was before the N-D version (the 2-D fronts must stay the same)."""
    fronts = []

    def build(i0, i1, j0, j1):
        if (i1 - i0) * (j1 - j0) <= leaf or (i1 - i0 < 3 and j1 - j0 < 3):
            ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
            fronts.append(((ii * n_j + jj).ravel(), []))
            return len(fronts) - 1
        if i1 - i0 >= j1 - j0:
            m = (i0 + i1) // 2
            kids = [build(i0, m, j0, j1), build(m + 1, i1, j0, j1)]
            nodes = m * n_j + np.arange(j0, j1)
        else:
            m = (j0 + j1) // 2
            kids = [build(i0, i1, j0, m), build(i0, i1, m + 1, j1)]
            nodes = np.arange(i0, i1) * n_j + m
        fronts.append((nodes, [k for k in kids if k >= 0]))
        return len(fronts) - 1

    build(0, n_i, 0, n_j)
    return fronts


@pytest.mark.parametrize("shape, leaf", [((49, 81), 48), ((7, 3), 4), ((30, 31), 16), ((2, 50), 48)])
def test_nd_box_tree_keeps_the_2d_fronts(shape, leaf):
    from tcallus.linsolve.direct.ordering import box_tree_nd

    new, old = box_tree_nd(shape, leaf), _box_tree_2d_before(*shape, leaf)
    assert len(new) == len(old)
    for (a, ka), (b, kb) in zip(new, old):
        np.testing.assert_array_equal(a, b)
        assert ka == kb


def test_3d_box_tree_covers_every_node_once_with_plane_separators():
    from tcallus.linsolve.direct.ordering import box_tree_nd

    shape = (9, 6, 13)
    fronts = box_tree_nd(shape, 20)
    nodes = np.concatenate([f for f, _ in fronts])
    assert np.array_equal(np.sort(nodes), np.arange(np.prod(shape)))
    root = np.array(np.unravel_index(fronts[-1][0], shape))
    assert np.all(root[2] == 6) and fronts[-1][0].size == 9 * 6  # the middle z plane
    for i, (_, kids) in enumerate(fronts):  # postorder: children come first
        assert all(k < i for k in kids)


def test_multifrontal_factorises_a_3d_step_system():
    """The 3D hexahedral model's step system through the direct solver's multifrontal
    method (3D nested dissection): the same solution as SuperLU."""
    import scipy.sparse.linalg as spla

    from tcallus.linsolve.direct.solver import DirectSolver
    from tcallus.verify.column3d import column_model
    from tcallus.grids import StructuredGrid
    from tcallus.poro.structured_model import StructuredBC, StructuredPoroModel

    g = StructuredGrid((np.linspace(0, 4, 5), np.linspace(0, 3, 4), np.linspace(0, 6, 7)))
    bc = StructuredBC(fixed={(2, 0): (0, 1, 2)}, drained=[(2, 1), (0, 1)],
                      traction=[((2, 1), 2, -0.1), ((0, 1), 0, 0.02)])
    rng = np.random.default_rng(1)
    m = StructuredPoroModel(g, bc, E=10 ** rng.uniform(0, 3, g.n_elements), nu=0.3,
                            perm=10 ** rng.uniform(-3, 0, g.n_elements))
    system = m.step_system(0.05)
    solver = DirectSolver()
    solver.prepare(system)
    assert solver.active_method == "multifrontal"
    b = rng.standard_normal(system.n)
    x = solver.solve(b)
    ref = spla.spsolve(system.matrix().tocsc(), b)
    assert np.linalg.norm(x - ref) / np.linalg.norm(ref) < 1e-10
    assert column_model(4, E=1.0, nu=0.3, k=1.0, h=1.0, sigma0=1.0).hints.shape == (2, 2, 5)


def test_runs_split_where_the_front_own_unknowns_end():
    """A child's run never straddles its parent's own / boundary split: the extend-add
    writes a run into either the panel or the update block."""
    from tcallus.linsolve.direct.multifrontal import _runs

    m = np.array([2, 3, 4, 5, 6, 9, 10])
    assert _runs(m) == [(0, 2, 5), (5, 9, 2)]
    assert _runs(m, 5) == [(0, 2, 3), (3, 5, 2), (5, 9, 2)]
    assert _runs(m, 9) == [(0, 2, 5), (5, 9, 2)]  # already a break there
    assert _runs(np.zeros(0, dtype=int), 3) == []


def _subtree_nodes(fronts, f):
    nodes, kids = fronts[f]
    return np.concatenate([nodes] + [_subtree_nodes(fronts, k) for k in kids])


@pytest.mark.parametrize("shape", [(40, 30), (17, 15, 21)])
def test_active_tree_covers_the_active_nodes_and_its_separators_separate(shape):
    """box_tree_active on a quarter disc (2D) / quarter cylinder with a narrower end (3D):
    every active node in exactly one front; fronts in postorder; the two subtrees under
    each separator share no element (no two of their active nodes within one node step
    along every axis), so eliminating them independently is exact."""
    from tcallus.linsolve.direct.ordering import box_tree_active

    grids = np.meshgrid(*[np.arange(n) for n in shape], indexing="ij")
    r = np.hypot(grids[0], grids[1])
    active = r <= shape[0] - 1
    if len(shape) == 3:
        active &= (r <= 0.5 * shape[0]) | (grids[2] < shape[2] // 2)
    fronts = box_tree_active(active, leaf=20)
    nodes = np.concatenate([f for f, _ in fronts])
    act_nodes = np.flatnonzero(active.ravel())
    mine = nodes[active.ravel()[nodes]]
    assert np.array_equal(np.sort(mine), act_nodes)  # each active node once
    coords = np.array(np.unravel_index(np.arange(active.size), shape)).T
    for i, (_, kids) in enumerate(fronts):
        assert all(k < i for k in kids)
        if len(kids) == 2:
            a, b = (_subtree_nodes(fronts, k) for k in kids)
            a, b = a[active.ravel()[a]], b[active.ravel()[b]]
            ca, cb = coords[a], coords[b]
            # the two sides' active nodes never touch (a plane of nodes between them)
            gap = np.abs(ca[:, None, :] - cb[None, :, :]).max(axis=2) if a.size * b.size < 4e6 \
                else None
            if gap is not None:
                assert gap.min() >= 2


def test_symbolic_takes_the_active_tree_where_it_saves_work(monkeypatch):
    """On the 3D callus the active-node tree is kept only when it saves ACTIVE_TREE_GAIN
    of the flops; forced (gain 0) its factor solves the step system as the box tree's."""
    import scipy.sparse as sp_

    from bench.common import random_voxel_model
    from tcallus.linsolve.direct import multifrontal as mfm
    from tcallus.linsolve.direct.solver import _hints

    _, model = random_voxel_model(2.0)
    system = model.step_system(0.05)
    A = sp_.csr_matrix(system.matrix())
    box = mfm.Symbolic(_hints(system), system.n_u, A)
    assert box.tree == "box"  # at 2 mm the active tree is not cheaper (measured 1.02x)
    monkeypatch.setattr(mfm, "ACTIVE_TREE_GAIN", -1.0)  # any tree that is not 2x dearer
    act = mfm.Symbolic(_hints(system), system.n_u, A)
    assert act.tree == "active"
    assert act.flops.sum() <= 2.0 * box.flops.sum()
    b = np.random.default_rng(3).standard_normal(A.shape[0])
    xa, xb = mfm.MultifrontalFactor(act, A).solve(b), mfm.MultifrontalFactor(box, A).solve(b)
    assert np.linalg.norm(A @ xa - b) <= 1e-9 * np.linalg.norm(b)
    assert np.abs(xa - xb).max() <= 1e-8 * np.abs(xb).max()
