"""Each example runs at coarse resolution and returns its result; each test pins numbers.

The pinned values come from the examples' own runs at ``COARSE`` (1 mm elements, 2 days,
the default large-strain neo-Hookean model; small strain on main 7558555 before the
default changed); they are round-off stable to far better than the rel=1e-6
used here, so a change of the model's answer (not of its round-off) fails them."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

EX = Path(__file__).resolve().parents[1] / "examples"
COARSE = {"model.element_size": 1.0, "model.max_days": 2, "output.vtk": False,
          "output.figures": False}


def load(name):
    spec = importlib.util.spec_from_file_location(name, EX / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_paper_scenarios(tmp_path):
    res = load("paper_scenarios").main(tmp_path, overrides=COARSE, scenarios=("soft_tissue", "instant"))
    rows = {r["scenario"]: r for r in res["scenarios"]}
    assert set(rows) == {"soft_tissue", "instant"}
    assert rows["soft_tissue"]["ifs_initial"] == pytest.approx(rows["instant"]["ifs_initial"])
    # day 0 is the same mechanics for every origin (granulation tissue everywhere)
    assert rows["soft_tissue"]["ifs_initial"] == pytest.approx(0.153359827, rel=1e-6)
    assert all(r["days_run"] == 2 for r in rows.values())
    # in large strain the instant origin heals by day 2 (reproduce: day 2), soft tissue not
    assert rows["soft_tissue"]["day_ifs_below_0.01"] is None
    assert rows["instant"]["day_ifs_below_0.01"] == 2, rows["instant"]
    assert (tmp_path / "reproduce.json").exists() and (tmp_path / "fig6_tissue_maps.png").exists()


def test_gap_size_study(tmp_path):
    res = load("gap_size_study").main(tmp_path, gaps=(4.0, 10.0), overrides=COARSE)
    # each case is its own geometry: different initial IFS, both in a plausible range
    a, b = res[4.0]["ifs_initial"], res[10.0]["ifs_initial"]
    assert a == pytest.approx(0.09998057807, rel=1e-6)
    assert b == pytest.approx(0.153359827, rel=1e-6)
    # the 4 mm gap heals faster: its IFS is below 0.01 after two days, the 10 mm gap's not
    assert res[4.0]["ifs_final"] == pytest.approx(0.008871104508, rel=1e-6)
    assert res[10.0]["ifs_final"] == pytest.approx(0.07942828998, rel=1e-6)


def test_load_study(tmp_path):
    res = load("load_study").main(tmp_path, loads=(250.0, 500.0), overrides=COARSE)
    # same materials on day 0; large strain stiffens the gap with the load, so the IFS
    # grows less than the load (1.85x for 2x; exactly 2x in small strain, test_sweep)
    ratio = res[500.0]["ifs_initial"] / res[250.0]["ifs_initial"]
    assert 1.7 < ratio < 1.95
    assert res[250.0]["ifs_initial"] == pytest.approx(0.08270413236, rel=1e-6)
    # after day 0 the tissue differs with the load: the lower load heals faster
    assert res[250.0]["ifs_final"] == pytest.approx(0.002969788541, rel=1e-6)
    assert res[500.0]["ifs_final"] == pytest.approx(0.07942828998, rel=1e-6)


def test_read_run_folder(tmp_path):
    load("load_study").main(tmp_path, loads=(500.0,), overrides=COARSE)
    arr, path = load("read_run_folder").main(tmp_path / "load_500N", day=1)
    assert path.exists() and arr.shape == (24, 30)
    # the saved field is float32: pinned to its precision
    assert float(np.nanmax(arr)) == pytest.approx(0.3517332375049591, rel=1e-5)
    assert float(np.nanmean(arr)) == pytest.approx(0.03958389535546303, rel=1e-5)


def test_reproduce_skips_finished_scenario_folders_on_a_rerun(tmp_path):
    """reproduce runs each scenario as a study case: a rerun skips the finished folders
    (nothing rewritten) and gives the same table."""
    import json

    from tcallus.config import Config
    from tcallus.studies.reproduce import reproduce

    cfg = Config.default().replace(**COARSE)
    first = reproduce(cfg, tmp_path, quiet=True, scenarios=("soft_tissue", "instant"), jobs=1)
    hist = {n: (tmp_path / n / "history.csv").stat().st_mtime_ns for n in ("soft_tissue", "instant")}
    again = reproduce(cfg, tmp_path, quiet=True, scenarios=("soft_tissue", "instant"), jobs=1)
    strip = lambda res: [{k: v for k, v in r.items() if k != "wall_seconds"}  # noqa: E731
                         for r in res["scenarios"]]
    assert strip(again) == strip(first)
    for n, mtime in hist.items():
        assert (tmp_path / n / "history.csv").stat().st_mtime_ns == mtime  # not run again
        attempts = json.loads((tmp_path / n / "sweep_case.json").read_text())["attempts"]
        assert [a["status"] for a in attempts] == ["finished"]
    assert (tmp_path / "reproduce.json").exists() and (tmp_path / "fig6_tissue_maps.png").exists()
