"""A GPU backend's code paths, run on the CPU (``runtime.init(emulate_device=True)`` /
``TCALLUS_EMULATE_DEVICE=1``): the kernel arrays as Taichi ndarrays copied to and
from numpy, no bound launches, the parallel loop forms, the solvers' device forms.

No GPU has been lent to the project, so these are the tests of those paths: each
model computed with them must give what the CPU paths give (the same physics; the
iteration counts may differ where the device form of a preconditioner differs, e.g.
the double-precision solves of the large-strain preconditioner, the f32 coarse levels
of ``mf-mg``). The emulation is switched in this process (the backend stays the CPU,
so no Taichi reset): objects made while it is on take the device paths.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tcallus import runtime
from tcallus.config import Config

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: the history columns that are not physics (timings, iteration counts)
NOT_PHYSICS = ("seconds", "seconds_fe", "solver_iterations", "newton_iterations")


@pytest.fixture
def emulated(monkeypatch):
    """Objects made inside take a GPU backend's code paths (on the CPU backend)."""
    def switch(on: bool):
        monkeypatch.setitem(runtime._state, "emulate", bool(on))
    return switch


def _days(keys: dict, days: int):
    """The history rows of day 0..days of a simulation with ``keys``."""
    from tcallus.healing.simulation import HealingSimulation

    sim = HealingSimulation(Config.default().replace(keys))
    state = sim.initial_state()
    rows = [sim.advance(state).row for _ in range(days + 1)]
    sim.poro.solver.close()
    return rows


def _worst(rows_a, rows_b) -> tuple[float, str]:
    """The largest relative difference of the physical history columns."""
    worst, where = 0.0, ""
    for ra, rb in zip(rows_a, rows_b):
        for k, a in ra.items():
            if k in NOT_PHYSICS or not isinstance(a, (int, float, np.floating, np.integer)):
                continue
            b = rb[k]
            if isinstance(a, bool) or np.isnan(a) and np.isnan(b):
                continue
            d = abs(float(a) - float(b))
            if d <= 1e-14:
                continue
            r = d / max(abs(float(a)), abs(float(b)))
            if r > worst:
                worst, where = r, f"{k} day {ra.get('day')}: {a!r} vs {b!r}"
    return worst, where


def _compare(emulated, keys: dict, days: int, rtol: float):
    emulated(False)
    cpu = _days(keys, days)
    emulated(True)
    assert not runtime.on_cpu() and runtime.emulating_device()
    dev = _days(keys, days)
    emulated(False)
    assert len(cpu) == len(dev) == days + 1
    worst, where = _worst(cpu, dev)
    assert worst <= rtol, f"device paths differ from the CPU paths: {where}"
    return cpu, dev


def test_emulation_switches_the_paths(emulated):
    """With the emulation on: kernel arrays are Taichi ndarrays, a bound kernel launches
    the ordinary way, the cell diffusion takes the parallel loop, the on-the-fly operators
    copy their vectors; off: the CPU forms. (Fails if a site still asks for the arch.)"""
    import taichi as ti

    from tcallus.bound_kernel import BoundKernel
    from tcallus.grid import AxisymGrid
    from tcallus.healing.diffusion import CellDiffusion
    from tcallus.kernel_arrays import host, kernel_array

    @ti.kernel
    def twice(a: ti.types.ndarray(), b: ti.types.ndarray()):
        for i in range(a.shape[0]):
            b[i] = 2.0 * a[i]

    grid = AxisymGrid(np.linspace(0.0, 3.0, 7), np.linspace(-1.0, 2.0, 9))
    for on in (False, True):
        emulated(on)
        arr = kernel_array((3, 2))
        assert isinstance(arr, np.ndarray) is (not on)
        assert host(arr).shape == (3, 2)
        a, b = np.arange(4.0), np.zeros(4)
        bound = BoundKernel(twice, a, b)
        bound()
        bound.launch_with(a, b)
        np.testing.assert_array_equal(b, 2.0 * a)
        assert (bound._launch is None) is on  # no bound launch context on a device
        diff = CellDiffusion(grid, np.ones((grid.nr, grid.nz), bool),
                             np.zeros((grid.nr, grid.nz), bool))
        assert diff.loop == ("parallel" if on else "fused")
    emulated(False)
    assert runtime.on_cpu() and not runtime.emulating_device()


def test_repeated_init_with_the_emulation_asked_on_a_gpu_is_a_no_op(monkeypatch):
    """On a GPU backend the emulation is off whatever was asked; calling init again with
    the same arguments (the env var set on a GPU machine) must not restart Taichi (a
    restart invalidates what the first start made)."""
    def no_probe(arch, timeout=120.0):
        raise AssertionError("init started Taichi again")

    monkeypatch.setattr(runtime, "probe", no_probe)
    for k, v in {"arch": "cuda", "threads": None, "actual": "cuda", "emulate": False,
                 "emulate_asked": True}.items():
        monkeypatch.setitem(runtime._state, k, v)
    assert runtime.init("cuda", emulate_device=True) == "cuda"
    assert not runtime.emulating_device()


def test_default_model_on_the_device_paths(emulated):
    """The default model (2D, large strain, direct solver: the preconditioner's solves in
    double through the Python substitution, the element kernel on ndarrays copied each
    launch): day 0-2 as on the CPU paths, to the 10 digits of history.csv."""
    _compare(emulated, {"model.max_days": 2}, 2, 1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("keys, days, rtol", [
    # mf-mg: the device form's own GMRES (classical Gram-Schmidt) stops elsewhere within the
    # block tolerance 5e-8; an element's maximum velocity moves by ~1e-6 (issue 23's
    # bar for mf-mg against direct: 1e-5 on IFS)
    ({"mechanics.kinematics": "small", "solver.name": "mf-mg"}, 2, 1e-5),
    ({"mechanics.kinematics": "small", "solver.name": "mg-gmres"}, 2, 1e-8),
    ({"mechanics.kinematics": "small", "cells.model": "lineages"}, 2, 1e-9),
    ({"mechanics.kinematics": "small", "cells.model": "proliferation"}, 2, 1e-9),
    ({"model.dimension": 3, "model.voxel_size": 2.0, "mechanics.kinematics": "small"}, 1, 1e-9),
    ({"model.dimension": 3, "model.voxel_size": 2.0, "mechanics.kinematics": "small",
      "solver.name": "mf-mg"}, 2, 1e-5),
], ids=["mf-mg 2D", "mg-gmres", "lineages", "proliferation", "3D direct", "3D mf-mg"])
def test_models_on_the_device_paths(emulated, keys, days, rtol):
    """Solvers, cell models and the 3D model on the device paths: the CPU paths' days
    (the solvers' iterative tolerances set ``rtol``)."""
    _compare(emulated, keys, days, rtol)


@pytest.mark.slow
def test_cli_run_emulating_a_device(tmp_path):
    """``TCALLUS_EMULATE_DEVICE=1 tcallus run`` runs on the device paths and says so in
    summary.json; its history is the CPU run's."""
    out = {}
    for on in (False, True):
        env = dict(os.environ)
        env.pop(runtime.EMULATE_ENV, None)
        if on:
            env[runtime.EMULATE_ENV] = "1"
        folder = tmp_path / ("dev" if on else "cpu")
        r = subprocess.run([sys.executable, "-m", "tcallus", "run", "-q", "--days", "1",
                            "--out", str(folder), "--set", "mechanics.kinematics=small"],
                           cwd=_ROOT, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        summary = json.loads((folder / "summary.json").read_text())
        assert summary.get("arch_emulated_device", False) is on
        out[on] = (folder / "history.csv").read_text().splitlines()
    import csv

    rows = [list(csv.DictReader(out[on])) for on in (False, True)]
    num = [[{k: float(v) for k, v in r.items()} for r in rs] for rs in rows]
    worst, where = _worst(*num)
    assert worst <= 1e-9, where
