"""The generic checkpoint: every named array of the state round-trips bit for bit,
whatever the cell model, and a checkpoint that does not match the model is refused."""
import numpy as np
import pytest

from tcallus.config import Config
from tcallus.io.checkpoint import (CHECKPOINT, FORMAT_VERSION, CheckpointError,
                                        checkpoint_arrays, load_checkpoint, write_checkpoint)
from tcallus.healing.simulation import HealingSimulation

from test_seams import GrowingCells

CFG = {"model.element_size": 1.0, "model.origin": "soft_tissue"}


@pytest.fixture(scope="module", params=["diffusion", "growing"])
def ran(request):
    """A simulation and its state after day 2 (the paper's cell model, and one with
    two arrays defined in the tests)."""
    kw = {"cell_model": GrowingCells} if request.param == "growing" else {}
    sim = HealingSimulation(Config.default().replace(**CFG), **kw)
    st = sim.initial_state()
    for _ in range(3):
        sim.advance(st)
    return sim, st


def test_round_trip_every_named_array_bit_for_bit(ran, tmp_path):
    sim, st = ran
    write_checkpoint(tmp_path, checkpoint_arrays(st, "h"))
    back = load_checkpoint(tmp_path, sim)
    assert set(back.arrays) == set(st.arrays) and len(st.arrays) >= 7
    for name, a in st.arrays.items():
        b = back.arrays[name]
        assert b.dtype == a.dtype and b.shape == a.shape, name
        assert a.tobytes() == b.tobytes(), name
    assert (back.day, back.bridged_day) == (st.day, st.bridged_day) == (2, st.bridged_day)
    assert back.ifs_log == st.ifs_log
    assert all(np.array_equal(x, y) for x, y in zip(back.fraction_log, st.fraction_log))
    # the restored history is live: the next day from it equals the next day from st
    r1 = sim.advance(back)
    r2 = sim.advance(st)
    for k in r1.row:
        if not k.startswith("seconds"):
            assert r1.row[k] == r2.row[k], k


def _tamper(sim, st, folder, change):
    arrays = checkpoint_arrays(st, "h")
    change(arrays)
    write_checkpoint(folder, arrays)
    return folder


def test_mismatched_checkpoints_are_refused(ran, tmp_path):
    sim, st = ran
    name = sim.cells.state_names[0]

    def extra(a):
        a["lineage_msc"] = np.zeros(3)

    def missing(a):
        del a[name]

    def reshaped(a):
        a["history.codes"] = a["history.codes"][:-1]

    def retyped(a):
        a[name] = a[name].astype(np.float32)

    def old(a):
        a["format_version"] = np.array(1)

    for change, msg in ((extra, r"has lineage_msc that this model does not"),
                        (missing, rf"lacks {name}\b"),
                        (reshaped, r"state array 'history.codes' is int8 \(9, \d+\) in the "
                                   r"checkpoint, int8 \(10, \d+\) in the model"),
                        (retyped, rf"state array '{name}' is float32"),
                        (old, rf"checkpoint format 1 is not supported \(expected {FORMAT_VERSION}")):
        folder = tmp_path / change.__name__
        _tamper(sim, st, folder, change)
        with pytest.raises(CheckpointError, match=msg):
            load_checkpoint(folder, sim)
        assert (folder / CHECKPOINT).exists()


def test_checkpoint_of_another_cell_model_is_refused(tmp_path):
    a = HealingSimulation(Config.default().replace(**CFG))
    b = HealingSimulation(Config.default().replace(**CFG), cell_model=GrowingCells)
    st = a.initial_state()
    a.advance(st)
    write_checkpoint(tmp_path, checkpoint_arrays(st, "h"))
    with pytest.raises(CheckpointError, match=r"do not match the model \(lacks growth_factor\)"):
        load_checkpoint(tmp_path, b)
