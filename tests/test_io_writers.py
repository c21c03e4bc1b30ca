"""The day writer (fields, then checkpoint) on a worker thread: same files as
writing in the main loop, and a write error still stops the run with the last
finished day named and on disk."""
import errno
import json

import numpy as np
import pytest

from tcallus.config import Config
from tcallus.io import writers as output
from tcallus.io.checkpoint import CHECKPOINT
from tcallus.io.run_folder import RunIOError, run_to_folder

TIMING = {"seconds", "seconds_fe"}


def small(days=4):
    return Config.default().replace(**{"model.origin": "soft_tissue", "model.max_days": days,
                                       "model.element_size": 1.0, "output.figures": False,
                                       "output.full": True})  # every day written


def rows(out):
    return [{k: v for k, v in r.items() if k not in TIMING}
            for r in output.read_history(out / "history.csv")]


@pytest.fixture
def background(monkeypatch):
    def force(on):
        monkeypatch.setattr("tcallus.runtime.available_cores", lambda: 2 if on else 1)
    return force


def test_background_and_inline_writes_give_the_same_folder(tmp_path, background):
    folders = {}
    for on in (True, False):
        background(on)
        folders[on] = tmp_path / f"bg_{on}"
        run_to_folder(small(), folders[on], quiet=True)
    a, b = folders[True], folders[False]
    assert rows(a) == rows(b)
    days = sorted(p.name for p in (a / "fields").glob("day_*.npz"))
    assert days == sorted(p.name for p in (b / "fields").glob("day_*.npz")) and len(days) == 5
    for name in days:
        with np.load(a / "fields" / name) as za, np.load(b / "fields" / name) as zb:
            assert sorted(za.files) == sorted(zb.files)
            for k in za.files:
                np.testing.assert_array_equal(za[k], zb[k], err_msg=f"{name}:{k}")
    assert sorted(p.name for p in (a / "vtk").glob("*.vtu")) == \
        sorted(p.name for p in (b / "vtk").glob("*.vtu"))
    with np.load(a / CHECKPOINT) as za, np.load(b / CHECKPOINT) as zb:
        assert int(za["day"]) == int(zb["day"]) == 4
        np.testing.assert_array_equal(za["cells"], zb["cells"])


@pytest.mark.parametrize("on", [True, False])
def test_write_error_names_the_last_finished_day_on_disk(tmp_path, background, monkeypatch, on):
    background(on)
    real = output.FieldWriter.write

    def failing(self, sim, result):
        if result.day == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.folder))
        return real(self, sim, result)

    monkeypatch.setattr(output.FieldWriter, "write", failing)
    out = tmp_path / "run"
    with pytest.raises(RunIOError, match="last finished day on disk is day 2"):
        run_to_folder(small(6), out, quiet=True)
    with np.load(out / CHECKPOINT) as z:
        assert int(z["day"]) == 2
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    assert not (out / "fields" / "day_0003.npz").exists()


def test_day_writer_saves_the_day_in_flight_when_the_loop_fails(tmp_path, background, monkeypatch):
    """A failure of day 3's computation still leaves day 2 complete on disk."""
    background(True)
    from tcallus.healing.simulation import HealingSimulation, SimulationError

    real = HealingSimulation.advance

    def advance(self, state):
        if state.day == 2:
            raise SimulationError("day 3: injected failure")
        return real(self, state)

    monkeypatch.setattr(HealingSimulation, "advance", advance)
    out = tmp_path / "run"
    with pytest.raises(SimulationError, match="injected"):
        run_to_folder(small(6), out, quiet=True)
    with np.load(out / CHECKPOINT) as z:
        assert int(z["day"]) == 2
    assert (out / "fields" / "day_0002.npz").exists()
