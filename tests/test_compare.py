"""``tcallus compare``: labels from what differs between configs, the table's numbers
against the runs' own summary.json, the figures, and sweep folders."""
import csv
import json

import pytest

from tcallus.cli import main
from tcallus.config import Config
from tcallus.io.run_folder import run_to_folder
from tcallus.plot.compare import CompareError, compare, differing_keys, expand_run_dirs, run_labels

COARSE = {"model.element_size": 2.0, "model.max_days": 3, "output.vtk": False,
          "output.figures": False}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Three runs in a 'sweep-like' folder: two theories, and one other origin."""
    root = tmp_path_factory.mktemp("cmp") / "study"
    cases = {"a_prendergast": {"regulation.theory": "prendergast"},
             "b_deviatoric": {"regulation.theory": "deviatoric"},
             "c_deviatoric_marrow": {"regulation.theory": "deviatoric", "model.origin": "marrow"}}
    for name, kw in cases.items():
        run_to_folder(Config.default().replace(**{**COARSE, **kw}), root / name, quiet=True)
    return root


def test_labels_name_what_differs():
    cfgs = [{"model.origin": "all", "regulation.theory": "prendergast", "output.vtk": True},
            {"model.origin": "all", "regulation.theory": "carter", "output.vtk": False},
            {"model.origin": "marrow", "regulation.theory": "carter", "output.vtk": False}]
    assert differing_keys(cfgs) == ["model.origin", "regulation.theory"]  # output.* ignored
    assert run_labels(["x", "y", "z"], cfgs) == ["origin=all, theory=prendergast",
                                                 "origin=all, theory=carter",
                                                 "origin=marrow, theory=carter"]
    # nothing differs: the folder names; a repeated label gets its folder name
    assert run_labels(["x", "y"], cfgs[1:2] * 2) == ["x", "y"]
    two = [{"model.origin": "all", "model.level": 0}, {"model.origin": "all", "model.level": 1},
           {"model.origin": "all", "model.level": 1}]
    assert run_labels(["p", "q", "r"], two) == ["level=0", "level=1 (q)", "level=1 (r)"]


def test_compare_a_sweep_folder(runs, tmp_path):
    folders = expand_run_dirs([runs])
    assert [f.name for f in folders] == ["a_prendergast", "b_deviatoric", "c_deviatoric_marrow"]
    res = compare([runs], tmp_path / "out")
    labels = [r["run"] for r in res["runs"]]
    assert labels == ["origin=all, theory=prendergast", "origin=all, theory=deviatoric",
                      "origin=marrow, theory=deviatoric"]
    for row, f in zip(res["runs"], folders):  # the table agrees with each run's summary.json
        s = json.loads((f / "summary.json").read_text())
        assert row["ifs_day0"] == pytest.approx(s["ifs_initial"])
        assert row["day_ifs_below_0.01"] == s["day_ifs_below_0.01"]
        assert row["bridging_day"] == s["bridging_day"] and row["days_run"] == s["days_run"]
    # same origin, same day 0; different theories, different day 3
    a, b, c = res["runs"]
    assert a["ifs_day0"] == pytest.approx(b["ifs_day0"], rel=1e-12)
    assert a["ifs_final"] != pytest.approx(b["ifs_final"], rel=1e-3)
    for name in ("compare.csv", "compare.md", "ifs.png", "tissue_maps.png", "compare.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    with open(tmp_path / "out" / "compare.csv", newline="") as fh:
        assert [r["run"] for r in csv.DictReader(fh)] == labels
    assert res["days"] and res["days"][-1] == 3


def test_cli_compare(runs, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["compare", str(runs / "a_prendergast"), str(runs / "b_deviatoric"),
                 "--out", str(out), "--days", "0", "2", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "theory=prendergast" in text and "theory=deviatoric" in text
    assert json.loads((out / "compare.json").read_text())["days"] == [0, 2]
    assert main(["compare", str(tmp_path / "nothing_here"), "--out", str(out), "--quiet"]) == 2
    assert "not a tcallus run folder" in capsys.readouterr().err
    with pytest.raises(CompareError):
        expand_run_dirs([tmp_path])


def test_one_map_day_rule():
    """plot, compare and reproduce choose map days by one rule: the wanted days that were
    saved plus the last saved day, in order, thinned evenly to at most max_maps."""
    from tcallus.plot.replot import choose_map_days

    saved = [0, 1, 2, 4, 5, 7, 9]
    assert choose_map_days(saved, (1, 5, 6, 30)) == [1, 5, 9]
    assert choose_map_days(saved, ()) == [9]
    assert choose_map_days(saved, (9, 1)) == [1, 9]
    assert choose_map_days(saved) == saved  # no wanted days: every saved day
    assert choose_map_days(saved, None, 3) == [0, 4, 9]
    assert choose_map_days(saved, saved, 2) == [0, 9]
    assert choose_map_days([], (1, 2)) == []


def test_labels_leave_out_the_keys_inert_in_a_runs_dimension():
    """A 2D run is not labelled by 3D keys (voxel_size) nor a 3D run by the 2D spacing."""
    cfgs = [{"model.dimension": 2, "model.voxel_size": 1.0, "model.element_size": 0.5},
            {"model.dimension": 3, "model.voxel_size": 2.0, "model.element_size": 0.25}]
    assert run_labels(["a", "b"], cfgs) == ["dimension=2, element_size=0.5",
                                            "dimension=3, voxel_size=2"]
