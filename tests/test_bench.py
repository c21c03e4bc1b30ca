"""bench/solver.py on a fresh install: a missing optional peer is a
"not installed" row (it crashed with UnboundLocalError before)."""
import sys

import pytest

solver_bench = pytest.importorskip("bench.solver")


@pytest.mark.parametrize("name,module", [("pypardiso", "pypardiso"), ("mumps", "mumps"),
                                         ("pyamg-gmres", "pyamg")])
def test_missing_peer_gives_a_not_installed_row(monkeypatch, name, module):
    from bench.common import setup

    monkeypatch.setitem(sys.modules, module, None)  # import -> ImportError
    row, states = solver_bench.run_solver(setup(0, h=2.0), name, 10.0, False)
    assert row["status"] == "not installed" and states == []
    assert solver_bench.PEERS[name].split()[0] in row["note"]


def test_default_solver_list_includes_the_peers():
    assert {"pypardiso", "mumps", "pyamg-gmres"} <= set(solver_bench.DEFAULT_SOLVERS)


def test_main_with_missing_peers_prints_their_rows(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pypardiso", None)
    monkeypatch.setitem(sys.modules, "mumps", None)
    rows = solver_bench.main(["--levels", "0", "--solvers", "pypardiso", "mumps", "--no-scipy"])
    assert [r["status"] for r in rows] == ["not installed", "not installed"]
    assert "not installed" in capsys.readouterr().out


@pytest.mark.slow
def test_large_strain_bench_rows_at_level0(capsys):
    """bench/large_strain.py: one small and one large-strain day at L0 give a table row each
    with the ratio against small measured in the same process."""
    ls_bench = pytest.importorskip("bench.large_strain")
    rows = [ls_bench.run_variant(0, v, days=1, warm_days=0) for v in ("small", "large-modified")]
    ls_bench.print_table(rows)
    small, large = rows
    assert small["ratio_to_small"] == 1.0 and large["ratio_to_small"] > 0
    assert small["newton_per_step"] == 1.0 and large["newton_per_step"] > 1  # non-linear
    assert large["factorisations"] >= 1 and large["gmres_iterations"] >= 1
    assert abs(large["ifs_day0"] - small["ifs_day0"]) > 1e-3  # large strain changes the IFS
    assert "large-modified" in capsys.readouterr().out


def test_gpu_bench_case_on_the_cpu():
    """bench/gpu.py's measurement of one case (in this process, on the CPU): timed
    iterations, bytes per unknown, and the full solve against the direct solver."""
    from bench import gpu

    row = gpu.run_case("3d-8", "f64", 3, 10_000)
    assert row["unknowns"] == 4734 and row["s_per_iteration"] > 0
    assert 500 < row["bytes_per_unknown"] < 4000
    assert row["solve_iterations"] > 0 and row["diff_to_direct"] < 1e-6
    assert "3d-8" in gpu.fmt({**row, "status": "ok", "arch": "cpu"})


@pytest.mark.slow
def test_gpu_bench_healing_day_rows():
    """bench/gpu.py's healing-day rows: day 0 and day 1 of mf-mg on the 3D callus, the
    vectors' place (the host on the CPU backend), and the table line."""
    from bench import gpu

    row = gpu.mfmg_case("3d-3")
    assert row["unknowns"] > 0 and row["day1_s"] > 0 and row["day1_iterations"] > 0
    assert row["vectors"] == "host"
    assert "mf-mg 3d-3" in gpu.fmt({**row, "status": "ok", "arch": "cpu"})


@pytest.mark.slow
def test_transfer_counter_sees_launches_host_arrays_and_copies():
    """bench/transfers.py: a 3D day (3 mm, direct) is counted: kernel launches, numpy
    arrays passed to kernels with their bytes, and explicit ndarray copies; nothing is
    counted while the counter is off."""
    from bench import transfers

    counter = transfers.TrafficCounter()
    r = transfers.count_day(counter, {"model.dimension": 3, "mechanics.kinematics": "small",
                                      "model.voxel_size": 3.0}, warm_days=1)
    assert r["launches"] > 0 and r["host_args"] > 0 and r["host_mb"] > 0
    assert r["unknowns"] > 0
    import numpy as np
    import taichi as ti

    counter.reset()
    ti.ndarray(ti.f64, 100).from_numpy(np.zeros(100))  # off: not counted
    assert counter.copies["to_device"] == 0
    counter.on = True
    ti.ndarray(ti.f64, 100).from_numpy(np.zeros(100))
    ti.ndarray(ti.f64, 4).to_numpy()  # <= 64 entries: a scalar read, not a vector copy
    counter.on = False
    assert counter.copies["to_device"] == 1 and counter.copy_bytes["to_device"] == 800
    assert counter.copies["to_host"] == 0 and counter.scalar_reads == 1
    assert counter.launches == 0  # Taichi's own copy kernels are not counted as launches


@pytest.mark.slow
def test_mf_mg_3d_bench_operator_rows():
    """bench/mf_mg_3d.py's operator table at 3 mm: one and many threads, both blocks."""
    from bench import mf_mg_3d

    rows = mf_mg_3d.operator_rows(3.0, repeat=2)
    assert {(r["serial"], r["block"]) for r in rows} == {(True, "full"), (True, "u"),
                                                         (False, "full"), (False, "u")}
    assert all(r["ms"] > 0 and r["elements"] > 0 for r in rows)
