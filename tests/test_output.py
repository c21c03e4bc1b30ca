"""Run-folder outputs: the lean default (fields of some days, float32, map days
always saved), ``output.full`` (every day, float64), the tissue-map animation,
and ``tcallus plot`` from a lean folder."""
import json

import meshio
import numpy as np
import pytest
from PIL import Image

from tcallus.config import Config
from tcallus.plot import figures
from tcallus.io.checkpoint import CHECKPOINT
from tcallus.io.writers import GRID_ARRAYS, field_unit, read_pvd
from tcallus.plot.replot import load_day, replot, saved_days
from tcallus.io.run_folder import run_to_folder

BASE = {"model.origin": "soft_tissue", "model.element_size": 1.0}


@pytest.fixture(scope="module")
def lean(tmp_path_factory):
    """12 days with the default [output] but map days 1 and 7."""
    out = tmp_path_factory.mktemp("lean") / "run"
    cfg = Config.default().replace(**BASE, **{"model.max_days": 12, "output.map_days": [1, 7]})
    run_to_folder(cfg, out, quiet=True)
    return out


def test_lean_folder_saves_day0_map_days_every_nth_and_last(lean):
    o = Config.default().output
    assert (o.fields_every, o.vtk_every, o.precision, o.full) == (5, 10, "float32", False)
    assert saved_days(lean) == [0, 1, 5, 7, 10, 12]
    assert [int(t) for t, _ in read_pvd(lean / "vtk" / "healing.pvd")] == [0, 1, 7, 10, 12]
    assert sorted(p.name for p in (lean / "vtk").glob("day_*.vtu")) == \
        [f"day_{d:04d}.vtu" for d in (0, 1, 7, 10, 12)]


def test_lean_fields_are_float32_with_units(lean):
    z = load_day(lean, 7)
    floats = [k for k, v in z.items() if v.dtype.kind == "f" and k not in GRID_ARRAYS]
    assert "fraction_mature_bone" in floats and "u_z" in floats and "E" in floats
    for k in floats:
        assert z[k].dtype == np.float32, k
    assert z["r_nodes"].dtype == np.float64 and z["z_nodes"].dtype == np.float64
    units = json.loads(str(z["units"]))
    assert units == {k: field_unit(k) for k in z if k != "units"}
    assert units["u_z"] == "mm" and units["p"] == "MPa" and units["fluid_velocity_um_s"] == "um/s"
    assert units["fraction_cartilage"] == "-" and units["permeability_mm4"] == "mm^4/(N s)"
    assert all(u != "see docs/model.md" for u in units.values()), units  # every array documented
    mesh = meshio.read(lean / "vtk" / "day_0007.vtu")
    assert mesh.point_data["u_z"].dtype == np.float32
    assert mesh.cell_data["fraction_mature_bone"][0].dtype == np.float32
    np.testing.assert_array_equal(mesh.point_data["u_z"], z["u_z"].ravel())


def test_lean_checkpoint_stays_float64(lean):
    with np.load(lean / CHECKPOINT) as z:
        assert int(z["day"]) == 12
        assert z["cells"].dtype == np.float64


def test_plot_works_from_a_lean_folder(lean):
    for f in (lean / "figures").glob("*"):
        f.unlink()
    paths = {p.name for p in replot(lean)}
    assert paths == {"tissue_maps.png", "tissue_maps.gif", "ifs.png", "probe_stimuli.png"}
    for name in paths:
        assert (lean / "figures" / name).stat().st_size > 1000, name
    with Image.open(lean / "figures" / "tissue_maps.gif") as im:
        assert im.n_frames == len(saved_days(lean))  # one frame per saved day


def test_full_output_keeps_every_day_in_float64(tmp_path):
    cfg = Config.default().replace(**BASE, **{"model.max_days": 3, "output.full": True,
                                              "output.figures": False})
    run_to_folder(cfg, tmp_path / "run", quiet=True)
    assert saved_days(tmp_path / "run") == [0, 1, 2, 3]
    assert [int(t) for t, _ in read_pvd(tmp_path / "run" / "vtk" / "healing.pvd")] == [0, 1, 2, 3]
    z = load_day(tmp_path / "run", 3)
    assert z["fraction_mature_bone"].dtype == np.float64 and z["u_z"].dtype == np.float64
    assert meshio.read(tmp_path / "run" / "vtk" / "day_0002.vtu").point_data["u_z"].dtype == np.float64


def test_run_writes_the_animation(tmp_path):
    cfg = Config.default().replace(**BASE, **{"model.max_days": 2, "output.map_days": [1]})
    run_to_folder(cfg, tmp_path / "run", quiet=True)
    with Image.open(tmp_path / "run" / "figures" / "tissue_maps.gif") as im:
        assert im.n_frames == 3  # days 0, 1 (map day) and 2 (the last)


def test_animation_frame_count_is_capped(tmp_path):
    region = np.full((3, 4), 3)
    fr = {t: np.full((3, 4), 1.0 / 6) for t in figures.FRACTION_NAMES}
    loaded = []

    def load(day):
        loaded.append(day)
        return fr

    p = figures.animate_tissue_maps(range(10), load, np.arange(4.0), np.arange(5.0), region,
                                    tmp_path / "a.gif", title="t", max_frames=4)
    with Image.open(p) as im:
        assert im.n_frames == 4
    assert loaded[0] == 0 and loaded[-1] == 9 and len(loaded) == 4
