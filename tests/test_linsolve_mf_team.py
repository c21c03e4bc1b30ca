"""The multifrontal factorisation and solves on worker processes
(tcallus.linsolve.direct.mf_team): the same factor bit for bit, the same solutions, a
deterministic result, and a clean fallback when a worker dies."""
import logging
import os

import numpy as np
import pytest

from bench.common import setup
from tcallus.poro.assembly import PoroSystem
from tcallus.linsolve.direct.mf_team import SubtreeTeam
from tcallus.linsolve.direct.multifrontal import FactorisationError, MultifrontalFactor, Symbolic
from tcallus.linsolve.direct.solver import DirectSolver


@pytest.fixture(scope="module")
def callus():
    case = setup(0)
    system = PoroSystem(case.grid, case.bc)
    system.set_materials(case.materials)
    A = system.matrix(0.05)
    b = np.random.default_rng(3).standard_normal(system.n)
    return system, A, b


@pytest.fixture(scope="module")
def sym(callus):
    system, A, _ = callus
    return Symbolic(system.hints, system.dofs.n_u, A, leaf=16)  # more fronts, more subtrees


@pytest.mark.parametrize("procs", [2, 3])
def test_team_factor_is_bitwise_the_serial_one_and_solves_agree(callus, sym, procs):
    _, A, b = callus
    serial = MultifrontalFactor(sym, A)
    x_ref = serial.solve(b)
    team = SubtreeTeam(sym, procs)
    try:
        assert len(team.procs) == procs - 1 and all(p.poll() is None for p in team.procs)
        fac = MultifrontalFactor(sym, A, team=team)
        np.testing.assert_array_equal(fac.buf, serial.buf)
        x = fac.solve(b)
        assert np.abs(x - x_ref).max() <= 1e-12 * np.abs(x_ref).max()
        assert np.linalg.norm(A @ x - b) <= 1e-9 * np.linalg.norm(b)
        np.testing.assert_array_equal(fac.solve(b), x)  # the same bits again
        # a second factorisation in the same team (the next day) overwrites cleanly
        A2 = A.copy()
        A2.data = A2.data * 1.5
        fac2 = MultifrontalFactor(sym, A2, team=team)
        x2 = fac2.solve(b)
        assert np.linalg.norm(A2 @ x2 - b) <= 1e-9 * np.linalg.norm(b)
    finally:
        names = list(team.shared.names.values())
        procs_ = list(team.procs)
        team.close()
    assert not any(os.path.exists(f"/dev/shm/{n}") for n in names)
    assert all(p.poll() is not None for p in procs_)  # the workers have exited


def test_threaded_top_fronts_agree_with_the_serial_factor(callus, sym, monkeypatch):
    """Top fronts above THREADED_TOP_FLOPS run BLAS on the team's cores: the factor is the
    serial one to round-off (not bit for bit) and solves as well; the small tree of the
    default threshold has no such front (its bits are the serial ones, test above)."""
    _, A, b = callus
    serial = MultifrontalFactor(sym, A)
    x_ref = serial.solve(b)
    assert not SubtreeTeam.THREADED_TOP_FLOPS <= sym.flops.max()
    monkeypatch.setattr(SubtreeTeam, "THREADED_TOP_FLOPS", 0.0)
    team = SubtreeTeam(sym, 2)
    try:
        assert team.threaded_tops == set(team.tops) and team.tops
        fac = MultifrontalFactor(sym, A, team=team)
        scale = np.abs(serial.buf).max()
        assert np.abs(fac.buf - serial.buf).max() <= 1e-12 * scale
        x = fac.solve(b)
        assert np.abs(x - x_ref).max() <= 1e-10 * np.abs(x_ref).max()
        assert np.linalg.norm(A @ x - b) <= 1e-9 * np.linalg.norm(b)
    finally:
        team.close()


def test_direct_solver_on_two_processes_matches_one(callus):
    system, A, b = callus
    one, two = DirectSolver(processes=1), DirectSolver(processes=2)
    try:
        one.prepare(system, 0.05)
        two.prepare(system, 0.05)
        assert one._team is None and two._team is not None
        assert two.active_method == "multifrontal"
        x1, x2 = one.solve(b), two.solve(b)
        assert np.abs(x2 - x1).max() <= 1e-12 * np.abs(x1).max()
    finally:
        two.close()


def test_a_factor_with_many_entries_solves_on_the_team(callus, monkeypatch):
    """The solves go through the team from TEAM_SOLVE_MIN_UNKNOWNS unknowns or from
    TEAM_SOLVE_MIN_FACTOR_ENTRIES factor entries (a 3D factor is dense for its size):
    the small 2D callus solves in this process by default, on the team when its factor
    counts as large; both give the same solution."""
    system, A, b = callus
    small, large = DirectSolver(processes=2), DirectSolver(processes=2)
    monkeypatch.setattr(large, "TEAM_SOLVE_MIN_FACTOR_ENTRIES", 1)
    try:
        small.prepare(system, 0.05)
        large.prepare(system, 0.05)
        assert A.shape[0] < small.TEAM_SOLVE_MIN_UNKNOWNS
        assert small._team is not None and small._mf.team is None
        assert large._mf.team is large._team is not None
        x1, x2 = small.solve(b), large.solve(b)
        assert np.abs(x2 - x1).max() <= 1e-12 * np.abs(x1).max()
    finally:
        small.close()
        large.close()


def test_a_dead_worker_falls_back_to_one_process(callus, caplog):
    system, A, b = callus
    s = DirectSolver(processes=2)
    s.TEAM_SOLVE_MIN_UNKNOWNS = 0  # solves through the team, too
    try:
        s.prepare(system, 0.05)
        x0 = s.solve(b)
        team = s._team
        team.procs[0].kill()
        team.procs[0].wait()
        with caplog.at_level(logging.WARNING, logger="tcallus.linsolve.direct.solver"):
            x = s.solve(b)
        assert "worker processes failed" in caplog.text
        assert s._team is None and s._mf.team is None
        np.testing.assert_allclose(x, x0, rtol=0, atol=1e-12 * np.abs(x0).max())
        # the next day factorises in one process
        s.prepare(system, 0.1)
        assert s._team is None and s.active_method == "multifrontal"
        xb = s.solve(b)
        assert np.linalg.norm(system.matrix(0.1) @ xb - b) <= 1e-9 * np.linalg.norm(b)
    finally:
        s.close()


def test_a_front_that_is_not_definite_in_a_worker_raises(callus, sym):
    _, A, _ = callus
    team = SubtreeTeam(sym, 2)
    try:
        # flip the sign of every displacement diagonal: the first front of
        # every subtree (the workers' too) meets a negative pivot
        bad = A.copy()
        rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
        bad.data = A.data.copy()
        bad.data[(rows == A.indices) & (rows < sym.n_u)] *= -1.0
        with pytest.raises(FactorisationError):
            MultifrontalFactor(sym, bad, team=team)
        # the team is still usable
        fac = MultifrontalFactor(sym, A, team=team)
        assert np.all(np.isfinite(fac.buf))
    finally:
        team.close()


def test_no_room_in_shared_memory_means_one_process(callus, monkeypatch, caplog):
    system, A, b = callus
    monkeypatch.setattr("tcallus.linsolve.direct.mf_team.shared_memory_free", lambda: 1024)
    s = DirectSolver(processes=2)
    with caplog.at_level(logging.WARNING, logger="tcallus.linsolve.direct.solver"):
        s.prepare(system, 0.05)
    assert "could not start 2 worker processes" in caplog.text and "/dev/shm" in caplog.text
    assert s._team is None and s.active_method == "multifrontal"
    x = s.solve(b)
    assert np.linalg.norm(A @ x - b) <= 1e-9 * np.linalg.norm(b)


def test_a_worker_that_cannot_start_is_reported_at_once(sym, monkeypatch):
    """A worker interpreter that dies before connecting (here: it cannot import
    tcallus) is a TeamError within seconds, not a hang."""
    import time

    from tcallus.linsolve.direct.mf_team import TeamError

    real = __import__("subprocess").Popen

    def broken(args, **kw):
        return real([args[0], "-c", "import sys; sys.exit(3)"], **kw)

    monkeypatch.setattr("subprocess.Popen", broken)
    t0 = time.monotonic()
    with pytest.raises(TeamError, match="exited with status 3"):
        SubtreeTeam(sym, 2)
    assert time.monotonic() - t0 < 30
