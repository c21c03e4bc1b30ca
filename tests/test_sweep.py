"""Sweeps (tcallus.sweep): sweep-file validation, case folders, and a sweep on a
local Dask cluster that survives a worker killed mid-case."""
import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tcallus.sweep import SweepError, load_sweep, parse_sweep
from tcallus.studies.case import folder_state, read_record, run_case

EX = Path(__file__).resolve().parents[1] / "examples"
COARSE = {"model.origin": "soft_tissue", "model.element_size": 1.0, "output.vtk": False,
          "output.figures": False}
TIMING = {"seconds", "seconds_fe"}


def grid(vary, **extra):
    doc = {"sweep": {"mode": "grid", "name": "t"}, "base": dict(COARSE, **{"model.max_days": 3}),
           "vary": vary}
    doc.update(extra)
    return doc


def history(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


# ---------------------------------------------------------------------------
# sweep files
# ---------------------------------------------------------------------------
def test_grid_cases_names_and_configs():
    spec = parse_sweep(grid({"geometry.gap": [3, 6.0, 10.0], "loading": {"peak_force": [250.0, 500]}}))
    assert spec.keys == ("geometry.gap", "loading.peak_force")
    assert len(spec) == 6
    c = spec.cases[3]  # first key outermost
    assert c.values == {"geometry.gap": 6.0, "loading.peak_force": 500.0}
    assert isinstance(c.values["geometry.gap"], float)  # canonical (the config's) values
    assert c.name == "case_0003_geometry.gap=6_loading.peak_force=500"
    assert c.config.geometry.gap == 6.0 and c.config.loading.peak_force == 500.0
    assert c.config.model.origin == "soft_tissue" and c.config.model.max_days == 3
    assert len({x.config_hash for x in spec.cases}) == 6
    assert spec.result_days == (10, 30)


def test_list_mode_keys_missing_in_a_case_keep_the_base_value():
    spec = parse_sweep({"sweep": {"mode": "list"}, "base": COARSE,
                        "cases": [{"geometry.gap": 4.0}, {"cells.diffusion": 1.5, "geometry.gap": 8.0},
                                  {"cells.diffusion": 0.5}]})
    assert spec.keys == ("geometry.gap", "cells.diffusion")
    assert spec.cases[0].values == {"geometry.gap": 4.0, "cells.diffusion": 0.0}
    assert spec.cases[2].values["geometry.gap"] == spec.base.geometry.gap


def test_lhs_is_reproducible_stratified_and_in_range():
    doc = {"sweep": {"mode": "lhs", "seed": 7, "samples": 8}, "base": COARSE,
           "vary": {"cells.diffusion": [0.5, 4.5],
                    "tissues.granulation.E": {"low": 0.1, "high": 10.0, "scale": "log"},
                    "regulation.smoothing_days": [2, 12]}}
    a, b = parse_sweep(doc), parse_sweep(doc)
    assert [c.values for c in a.cases] == [c.values for c in b.cases]
    d = sorted(c.values["cells.diffusion"] for c in a.cases)
    assert sorted(int((x - 0.5) / 0.5) for x in d) == list(range(8))  # one sample per stratum
    import math

    e = [math.log10(c.values["tissues.granulation.E"]) for c in a.cases]
    assert sorted(int((x + 1) / 0.25) for x in e) == list(range(8))
    assert all(isinstance(c.values["regulation.smoothing_days"], int) for c in a.cases)
    doc["sweep"]["seed"] = 8
    assert [c.values for c in parse_sweep(doc).cases] != [c.values for c in a.cases]


@pytest.mark.parametrize("doc, words", [
    ({"sweep": {"mode": "grid"}, "vary": {"geometry.gap": [3.0]}, "extra": {}}, ["unknown key 'extra'"]),
    ({"sweep": {"mode": "grid", "sed": 1}, "vary": {"geometry.gap": [3.0]}}, ["'sed'", "did you mean 'seed'"]),
    ({"sweep": {"mode": "grd"}, "vary": {"geometry.gap": [3.0]}}, ["mode", "grid, list, lhs"]),
    (grid({"geometry.gapp": [3.0]}), ["[vary]", "geometry.gapp", "did you mean 'geometry.gap'"]),
    (grid({"geometry.gap": [3.0, -1.0]}), ["case 1", "geometry.gap = -1.0", "must be > 0"]),
    (grid({"geometry.gap": 3.0}), ["geometry.gap", "list of the values"]),
    (grid({"geometry.gap": []}), ["geometry.gap", "empty"]),
    (grid({"model.max_days": [2, 4]}), ["model.max_days", "both in [base] and varied"]),
    (grid({"geometry.gap": [3.0]}, results={"days": [10, "x"]}), ["[results] days"]),
    ({"sweep": {"mode": "lhs", "samples": 4}, "vary": {"cells.diffusion": [0.5, 4.0]}}, ["seed", "required"]),
    ({"sweep": {"mode": "lhs", "seed": 1, "samples": 4}, "vary": {"cells.diffusion": [4.0, 0.5]}},
     ["cells.diffusion", "must be < high"]),
    ({"sweep": {"mode": "lhs", "seed": 1, "samples": 4}, "vary": {"model.origin": ["a", "b"]}},
     ["model.origin", "samples numbers"]),
    ({"sweep": {"mode": "list"}, "cases": [{"geometry.gap": 4.0}, {"geometry.gap": 4}]},
     ["case 1", "same configuration as case_0000"]),
    ({"sweep": {"mode": "grid", "base_config": "nope.toml"}, "vary": {"geometry.gap": [3.0]}},
     ["base_config", "not found"]),
    ({"sweep": {"mode": "list"}, "base": {"model.orign": "marrow"}, "cases": [{"geometry.gap": 4.0}]},
     ["[base]", "model.orign", "did you mean 'model.origin'"]),
])
def test_invalid_sweep_files_name_the_key(doc, words, tmp_path):
    with pytest.raises(SweepError) as e:
        parse_sweep(doc, source="s.toml", root=tmp_path)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_set_overrides_the_base_but_not_a_varied_key():
    spec = parse_sweep(grid({"geometry.gap": [3.0, 6.0]}), overrides=["loading.peak_force=250"])
    assert all(c.config.loading.peak_force == 250.0 for c in spec.cases)
    with pytest.raises(SweepError, match="geometry.gap is varied"):
        parse_sweep(grid({"geometry.gap": [3.0, 6.0]}), overrides=["geometry.gap=5"])


def test_base_config_file_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "base.toml").write_text('[model]\norigin = "marrow"\nmax_days = 2\n')
    (tmp_path / "s.toml").write_text('[sweep]\nmode = "grid"\nbase_config = "base.toml"\n'
                                     '[vary]\n"loading.peak_force" = [250.0, 500.0]\n')
    spec = load_sweep(tmp_path / "s.toml")
    assert spec.name == "s" and spec.cases[1].config.model.origin == "marrow"


def test_example_sweep_files():
    gl = load_sweep(EX / "sweep_gap_load.toml")
    assert gl.mode == "grid" and len(gl) == 9
    assert {c.values["geometry.gap"] for c in gl.cases} == {3.0, 6.0, 10.0}
    assert {c.values["loading.peak_force"] for c in gl.cases} == {250.0, 500.0, 1000.0}
    sens = load_sweep(EX / "sweep_sensitivity.toml")
    assert sens.mode == "lhs" and sens.keys == ("cells.diffusion", "tissues.granulation.E")
    assert all(0.5 <= c.values["cells.diffusion"] <= 6.0 for c in sens.cases)


# ---------------------------------------------------------------------------
# one case, in this process (the task without Dask)
# ---------------------------------------------------------------------------
def payload(case, folder, **kw):
    # threads=None: the session's Taichi runtime (conftest) is kept, not re-initialised
    return {"case": case.name, "folder": str(folder), "config": case.config.to_dict(),
            "arch": "cpu", "threads": None, **kw}


def test_case_task_skips_resumes_and_refuses_a_changed_folder(tmp_path):
    spec = parse_sweep(grid({"geometry.gap": [6.0, 8.0]}))
    case, other = spec.cases
    folder = tmp_path / case.name
    assert folder_state(folder, case.config_hash) == "new"
    r = run_case(payload(case, folder))
    assert (r["status"], r["action"]) == ("finished", "ran")
    assert r["summary"]["days_run"] == 3
    assert folder_state(folder, case.config_hash) == "finished"
    ref = history(folder / "history.csv")
    assert run_case(payload(case, folder))["action"] == "skipped"

    # a killed run: status running, history one day ahead of the checkpoint
    s = json.loads((folder / "summary.json").read_text())
    (folder / "summary.json").write_text(json.dumps(dict(s, status="running")))
    assert folder_state(folder, case.config_hash) == "resumable"
    r = run_case(payload(case, folder))
    assert (r["status"], r["action"]) == ("finished", "resumed")
    assert history(folder / "history.csv") == ref
    assert [a["action"] for a in read_record(folder)["attempts"]] == ["ran", "resumed"]

    # a folder of another configuration is not touched without rerun_changed
    assert folder_state(folder, other.config_hash) == "changed"
    r = run_case(payload(other, folder))
    assert r["status"] == "failed" and "another configuration" in r["error"]
    r = run_case(payload(other, folder, rerun_changed=True))
    assert (r["status"], r["action"]) == ("finished", "restarted")


def test_case_task_returns_a_failure_instead_of_raising(tmp_path):
    spec = parse_sweep({"sweep": {"mode": "list"}, "base": dict(COARSE, **{"model.max_days": 2}),
                        "cases": [{"tissues.granulation.E": 1e-4}]})
    r = run_case(payload(spec.cases[0], tmp_path / "c"))
    assert r["status"] == "failed" and "day 0" in r["error"]
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["status"] == "failed"


# ---------------------------------------------------------------------------
# CLI (no cluster needed)
# ---------------------------------------------------------------------------
def sweep_cli(*args):
    return subprocess.run([sys.executable, "-m", "tcallus.cli", "sweep", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_dry_run_and_clear_errors(tmp_path):
    r = sweep_cli(str(EX / "sweep_gap_load.toml"), "--out", str(tmp_path / "o"), "--dry-run")
    assert r.returncode == 0, r.stderr
    assert "case_0008_geometry.gap=10_loading.peak_force=1000" in r.stdout and "new" in r.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nmode = "grid"\n[vary]\n"loading.peak_forse" = [250.0]\n')
    r = sweep_cli(str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "loading.peak_forse" in r.stderr and "did you mean 'loading.peak_force'" in r.stderr
    assert "Traceback" not in r.stderr


def test_cli_without_dask_says_how_to_install_it(tmp_path):
    """Without Dask a sweep runs on the local pool; only --scheduler really needs Dask."""
    code = ("import sys; sys.modules['distributed'] = None; from tcallus.cli import main; "
            f"sys.exit(main(['sweep', {str(EX / 'sweep_gap_load.toml')!r}, '--out', {str(tmp_path)!r}, "
            "'--scheduler', 'tcp://127.0.0.1:8786']))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "pip install 'tcallus[sweep]'" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------------------
# on a local Dask cluster
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 2}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def _running_attempt(folder: Path, min_days: int):
    """pid of the worker that runs the case in ``folder`` once it has ``min_days`` days."""
    rec = read_record(folder)
    if not rec["attempts"] or rec["attempts"][-1].get("status") != "running":
        return None
    hist = folder / "history.csv"
    if not hist.exists() or len(hist.read_text().splitlines()) < 1 + min_days:
        return None
    return rec["attempts"][-1]["pid"]


@pytest.mark.slow
def test_sweep_survives_a_killed_worker(client, tmp_path):
    """4 coarse cases on 2 workers; one worker is SIGKILLed in the middle of a case:
    its nanny restarts it, Dask runs the task again and the case resumes from its
    checkpoint; every case finishes with the history of an uninterrupted run."""
    from tcallus.sweep import read_results, run_sweep

    max_days = 25  # long enough that a case is always caught mid-run
    doc = grid({"geometry.gap": [4.0, 8.0], "loading.peak_force": [300.0, 600.0]},
               results={"days": [2, 5]})
    doc["base"].update({"model.max_days": max_days, "equilibrium.enabled": False})
    spec = parse_sweep(doc)
    out = tmp_path / "sweep"
    box = {}
    th = threading.Thread(target=lambda: box.update(res=run_sweep(spec, out, client=client,
                                                                  quiet=True, threads=1)))
    th.start()
    pids = set(client.run(os.getpid).values())
    killed = None
    t0 = time.time()
    while killed is None and th.is_alive() and time.time() - t0 < 120:
        for c in spec.cases:
            pid = _running_attempt(out / c.name, min_days=3)
            if pid is not None:
                assert pid in pids  # the task runs in a worker process, not here
                os.kill(pid, signal.SIGKILL)
                killed = c
                break
        time.sleep(0.05)
    th.join(timeout=240)
    assert killed is not None, "no case was caught running"
    assert not th.is_alive()
    res = box["res"]
    assert res.ok and res.counts["finished"] == 4

    rows = read_results(out / "results.csv")
    assert [r["case"] for r in rows] == [c.name for c in spec.cases]
    for row, c in zip(rows, spec.cases):
        s = json.loads((out / c.name / "summary.json").read_text())
        assert row["status"] == "finished" and s["status"] == "finished"
        assert float(row["geometry.gap"]) == c.values["geometry.gap"]
        assert float(row["loading.peak_force"]) == c.values["loading.peak_force"]
        assert float(row["ifs_initial"]) == pytest.approx(s["ifs_initial"], rel=1e-12)
        assert int(row["days_run"]) == max_days
        h = history(out / c.name / "history.csv")
        assert [int(r["day"]) for r in h] == list(range(max_days + 1))  # no day lost or doubled
        bone = float(h[5]["callus_immature_bone"]) + float(h[5]["callus_mature_bone"])
        assert float(row["callus_bone_day5"]) == pytest.approx(bone, rel=1e-9)
        assert float(row["seconds"]) > 0
    rec = read_record(out / killed.name)["attempts"]
    assert len(rec) >= 2 and rec[0]["status"] == "interrupted" and rec[-1]["action"] == "resumed"
    assert rows[spec.cases.index(killed)]["attempts"] == str(len(rec))
    # the resumed case has the history of an uninterrupted run
    ref = run_case(payload(killed, tmp_path / "ref"))
    assert ref["status"] == "finished"
    assert history(out / killed.name / "history.csv") == history(tmp_path / "ref" / "history.csv")
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["healing_time_geometry_gap.png", "healing_time_loading_peak_force.png",
                    "ifs_geometry_gap.png", "ifs_loading_peak_force.png"]
    assert (out / "cases.csv").exists() and (out / "sweep.json").exists()


def test_failed_case_is_recorded_and_retried_on_rerun(client, tmp_path):
    from tcallus.sweep import read_results, run_sweep

    spec = parse_sweep({"sweep": {"mode": "list"}, "base": dict(COARSE, **{"model.max_days": 2}),
                        # small strain: the failure is the strain limit on day 0, at
                        # once (large strain cuts the steps first, ~10 s of the test)
                        "cases": [{"geometry.gap": 6.0}, {"tissues.granulation.E": 1e-4,
                                                          "mechanics.kinematics": "small"}]})
    out = tmp_path / "s"
    res = run_sweep(spec, out, client=client, quiet=True, figures=False)
    assert [r["status"] for r in res.rows] == ["finished", "failed"]
    rows = read_results(out / "results.csv")
    assert rows[1]["status"] == "failed" and "day 0" in rows[1]["error"]
    assert rows[1]["ifs_initial"] == ""
    res = run_sweep(spec, out, client=client, quiet=True, figures=False)
    assert res.counts["skipped"] == 1 and not res.ok
    assert [len(read_record(out / c.name)["attempts"]) for c in spec.cases] == [1, 2]


def test_sweep_study_example(client, tmp_path):
    import importlib.util

    mod_spec = importlib.util.spec_from_file_location("sweep_study", EX / "sweep_study.py")
    mod = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(mod)
    sets = ["model.element_size=1.0", "model.max_days=1", "output.figures=false",
            "mechanics.kinematics=small"]
    res = mod.main(tmp_path / "gl", sets=sets, client=client, figures=False)
    assert len(res.rows) == 9 and res.counts.get("finished", 0) >= 6
    # 1000 N on the wider gaps may exceed the small-strain limit: recorded, not fatal
    for r in res.rows:
        assert r["status"] == "finished" or (r["loading.peak_force"] == 1000.0
                                             and "strain explosion" in r["error"]), r
    table = mod.gap_load_table(res)
    assert "gap   10 mm" in table and "1000 N" in table
    # load doubles -> initial IFS doubles (linear poroelastic model, same materials on day 0)
    ifs = {(r["geometry.gap"], r["loading.peak_force"]): r["ifs_initial"] for r in res.rows}
    assert ifs[(6.0, 500.0)] == pytest.approx(2 * ifs[(6.0, 250.0)], rel=1e-8)


# ---------------------------------------------------------------------------
# the local process pool (no Dask) and Dask give the same results
# ---------------------------------------------------------------------------
LOCAL_DOC = {"sweep": {"mode": "grid", "name": "pool"},
             "base": dict(COARSE, **{"model.max_days": 3, "equilibrium.enabled": False}),
             "vary": {"loading.peak_force": [300.0, 600.0]}, "results": {"days": [1, 3]}}


def _results_without_timing(path):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(open(path))]


@pytest.mark.slow
def test_local_pool_without_dask_gives_the_dask_results(client, tmp_path):
    """A 2-case sweep with ``distributed`` unimportable runs on the local spawn pool
    (``sweep.json`` says so) with the results.csv values of the Dask backend."""
    from tcallus.sweep import run_sweep

    code = ("import json, sys; sys.modules['distributed'] = None\n"
            "from tcallus.sweep import parse_sweep, run_sweep\n"
            f"res = run_sweep(parse_sweep(json.loads({json.dumps(json.dumps(LOCAL_DOC))})), "
            f"{str(tmp_path / 'local')!r}, workers=2, quiet=True, figures=False)\n"
            "sys.exit(0 if res.ok else 1)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    session = json.loads((tmp_path / "local" / "sweep.json").read_text())["sessions"][-1]
    assert session["engine"] == "local process pool" and session["workers"] == 2
    assert session["dask_version"] is None
    res = run_sweep(parse_sweep(LOCAL_DOC), tmp_path / "dask", client=client, quiet=True,
                    figures=False)
    assert res.ok
    local = _results_without_timing(tmp_path / "local" / "results.csv")
    dask = _results_without_timing(tmp_path / "dask" / "results.csv")
    assert [r["status"] for r in local] == ["finished", "finished"]
    assert local == dask
    for c in parse_sweep(LOCAL_DOC).cases:  # attempts recorded by a pool worker, not this process
        att = read_record(tmp_path / "local" / c.name)["attempts"]
        assert len(att) == 1 and att[0]["status"] == "finished" and att[0]["pid"] != os.getpid()
        assert history(tmp_path / "local" / c.name / "history.csv") == \
            history(tmp_path / "dask" / c.name / "history.csv")


@pytest.mark.slow
def test_local_pool_runs_a_case_again_after_its_worker_died(tmp_path):
    """SIGKILL of a pool worker mid-case: the pool is started again and the case
    resumes from its checkpoint, with the history of an uninterrupted run."""
    from tcallus.studies.runner import StudyCase, run_cases

    doc = dict(LOCAL_DOC, base=dict(LOCAL_DOC["base"], **{"model.max_days": 25}))
    spec = parse_sweep(doc)
    c = spec.cases[0]
    folder = tmp_path / c.name
    got = {}
    th = threading.Thread(target=lambda: run_cases([StudyCase(c.name, c.config, folder)],
                                                   got.__setitem__, backend="local", workers=1))
    th.start()
    killed, t0 = False, time.time()
    while not killed and th.is_alive() and time.time() - t0 < 180:
        pid = _running_attempt(folder, min_days=3)
        if pid is not None:
            assert pid != os.getpid()
            os.kill(pid, signal.SIGKILL)
            killed = True
        time.sleep(0.05)
    th.join(timeout=240)
    assert killed and not th.is_alive()
    assert got[c.name]["status"] == "finished" and got[c.name]["action"] == "resumed"
    att = read_record(folder)["attempts"]
    assert [a["status"] for a in att] == ["interrupted", "finished"]
    ref = run_case(payload(c, tmp_path / "ref"))
    assert ref["status"] == "finished"
    assert history(folder / "history.csv") == history(tmp_path / "ref" / "history.csv")
