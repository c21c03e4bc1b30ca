"""One writer per run folder, clean ends on every signal, predicted cost before day 0,
exit codes (issue: one writer, clean ends, no silent hangs)."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tcallus.errors import InputError, RunInterrupted
from tcallus.io.lock import FolderLockedError, folder_lock, read_holder

BASE = ["--origin", "soft_tissue", "--set", "model.element_size=1.0", "--set", "output.vtk=false",
        "--set", "output.figures=false", "--quiet"]
TIMING = ("seconds",)


def cli(*args):
    return [sys.executable, "-m", "tcallus.cli", *args]


def history(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if not any(t in k for t in TIMING)}
                for r in csv.DictReader(f)]


def days_of(path):
    with open(path, newline="") as f:
        return [int(r["day"]) for r in csv.DictReader(f)]


def wait_for_day(out: Path, day: int, proc, timeout=300):
    """Until the checkpoint of ``day`` (or later) is on disk."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, "the run ended before it could be stopped"
        if (out / "state" / "checkpoint.npz").exists() and (out / "history.csv").exists():
            d = days_of(out / "history.csv")
            if d and d[-1] >= day:
                return
        time.sleep(0.1)
    raise AssertionError(f"day {day} not reached in {timeout} s")


# -- the lock itself ---------------------------------------------------------------------
def test_lock_is_reentrant_and_names_its_holder(tmp_path):
    with folder_lock(tmp_path, command="first"):
        with folder_lock(tmp_path):  # the CLI, then run_to_folder: same thread
            pass
        rec = read_holder(tmp_path)
        assert rec["pid"] == os.getpid() and rec["command"] == "first" and rec["host"]
    with folder_lock(tmp_path):  # released
        pass


def test_lock_held_by_another_process_refuses_then_dies_with_it(tmp_path):
    code = ("import sys, time; from tcallus.io.lock import folder_lock\n"
            f"with folder_lock({str(tmp_path)!r}, command='holder'):\n"
            "    print('locked', flush=True); time.sleep(600)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(FolderLockedError) as e:
            with folder_lock(tmp_path):
                pass
        msg = str(e.value)
        assert str(p.pid) in msg and "holder" in msg and str(tmp_path) in msg
        assert isinstance(e.value, InputError)
    finally:
        p.kill()  # SIGKILL: no cleanup code runs
        p.wait()
    with folder_lock(tmp_path):  # no stale lock
        pass


def test_lock_refuses_another_thread(tmp_path):
    import threading

    errors = []
    with folder_lock(tmp_path):
        def other():
            try:
                with folder_lock(tmp_path):
                    pass
            except FolderLockedError as exc:
                errors.append(exc)
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert len(errors) == 1


# -- two writers, after a SIGKILL ----------------------------------------------------------
@pytest.mark.slow
def test_two_concurrent_resumes_one_refuses_history_each_day_once(tmp_path):
    out = tmp_path / "cc"
    p = subprocess.Popen(cli("run", *BASE, "--days", "60", "--out", str(out)),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for_day(out, 3, p)
    finally:
        p.kill()
        p.wait()
    args = ("run", "--resume", str(out), "--quiet", "--days", "12")
    a = subprocess.Popen(cli(*args, "--allow-config-change"), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(0.3)
    b = subprocess.Popen(cli(*args, "--allow-config-change"), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    ra, rb = a.communicate(timeout=600), b.communicate(timeout=600)
    codes = sorted([a.returncode, b.returncode])
    assert codes == [0, 2], (ra, rb)
    refused = ra if a.returncode == 2 else rb
    assert "being written by another tcallus process" in refused[1]
    holder = b.pid if a.returncode == 2 else a.pid
    assert f"pid {holder}" in refused[1] and "host" in refused[1] and "started" in refused[1]
    assert "Traceback" not in refused[1]
    d = days_of(out / "history.csv")
    assert d == list(range(d[-1] + 1)) and d[-1] >= 3
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"


# -- signals ---------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_signal_ends_run_interrupted_and_resume_matches_uninterrupted(tmp_path, sig, code):
    days = ["--days", "8"]
    ref = tmp_path / "ref"
    r = subprocess.run(cli("run", *BASE, *days, "--out", str(ref)), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "sig"
    p = subprocess.Popen(cli("run", *BASE, *days, "--out", str(out)), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    wait_for_day(out, 2, p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert "Traceback" not in err and f"tcallus run --resume {out}" in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted"
    assert s["interrupted_by"] == signal.Signals(sig).name
    assert s["resume_command"] == f"tcallus run --resume {out}"
    d = days_of(out / "history.csv")
    assert d == list(range(d[-1] + 1))  # finished days only, each once
    r = subprocess.run(cli("run", "--resume", str(out), "--quiet"), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert history(out / "history.csv") == history(ref / "history.csv")


def test_stop_check_drops_nothing_finished(tmp_path):
    """The sweep workers' path: should_stop after day 2 -> RunInterrupted, status interrupted."""
    from tcallus.config import load_config
    from tcallus.io.run_folder import run_to_folder

    cfg = load_config(None, ["model.origin=soft_tissue", "model.element_size=1.0",
                             "output.vtk=false", "output.figures=false", "model.max_days=6"])
    seen = []

    def should_stop():
        seen.append(1)
        return int(signal.SIGTERM) if len(seen) >= 3 else None

    with pytest.raises(RunInterrupted):
        run_to_folder(cfg, tmp_path / "r", quiet=True, should_stop=should_stop)
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["days_run"] == 2
    assert days_of(tmp_path / "r" / "history.csv") == [0, 1, 2]


# -- predicted cost before day 0 -------------------------------------------------------------
def test_absurd_diffusion_stops_within_seconds_naming_the_key(tmp_path):
    t0 = time.monotonic()
    r = subprocess.run(cli("run", *BASE, "--set", "cells.diffusion=1e9", "--days", "2",
                           "--out", str(tmp_path / "d")), capture_output=True, text=True, timeout=120)
    took = time.monotonic() - t0
    assert r.returncode == 2, r.stderr
    assert "cells.diffusion" in r.stderr and "substeps per day" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "d" / "history.csv").exists()
    assert took < 60, took  # a bound against a hang (4e9 substeps), not a timing


def test_predictions_follow_the_grid_and_refuse_memory_and_disk(monkeypatch, tmp_path):
    from tcallus.config import load_config
    from tcallus.io import preflight

    cfg = load_config(None, ["model.origin=soft_tissue"])
    p0 = preflight.predict(cfg)
    p1 = preflight.predict(cfg.replace({"model.level": 1}))
    # explicit diffusion: dt ~ h^2, so halving h gives ~4x the substeps
    assert 3.5 < p1.diffusion_substeps_per_day / p0.diffusion_substeps_per_day < 4.5
    assert 3.5 < p1.elements / p0.elements < 4.5
    assert preflight.predict(load_config(None, ["model.origin=instant"])).diffusion_substeps_per_day == 0
    monkeypatch.setattr(preflight, "available_memory_mb", lambda: 1.0)
    with pytest.raises(InputError, match=r"model.level = 0 .*MB available"):
        preflight.check_run(cfg.replace({"solver.name": "direct"}))
    monkeypatch.setattr(preflight, "available_memory_mb", lambda: 1e6)
    monkeypatch.setattr(preflight, "free_disk_mb", lambda folder: 0.5)
    with pytest.raises(InputError, match="model.max_days = 120: the run folder"):
        preflight.check_run(cfg, tmp_path)
    monkeypatch.setattr(preflight, "free_disk_mb", lambda folder: 1e6)
    assert preflight.check_run(cfg, tmp_path).unknowns == p0.unknowns


# -- exit codes ------------------------------------------------------------------------------
def test_internal_error_is_one_line_with_the_log_path(monkeypatch, capsys, tmp_path):
    import tcallus.cli as tcli

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def broken(args):
        raise ValueError("an internal ValueError is a bug, not bad input")

    monkeypatch.setattr(tcli.config, "cmd_config", broken)
    assert tcli.main(["config"]) == tcli.EXIT_INTERNAL
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error" in err and "Traceback" not in err
    path = err.rsplit("traceback in ", 1)[1].rstrip("]")
    text = Path(path).read_text()
    assert "Traceback" in text and "an internal ValueError is a bug" in text


def test_input_error_is_exit_2(capsys):
    import tcallus.cli as tcli

    assert tcli.main(["config", "--set", "model.level=-1"]) == tcli.EXIT_INPUT
    assert "model.level" in capsys.readouterr().err


# -- a sweep passes the signal to its cases --------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("backend", ["dask", "local pool"])
def test_sweep_sigterm_records_cases_interrupted_not_failed(tmp_path, backend):
    if backend == "dask":
        pytest.importorskip("distributed")
        cmd = [sys.executable, "-m", "tcallus.cli"]
    else:  # Dask unimportable: the local process pool
        cmd = [sys.executable, "-c", "import sys; sys.modules['distributed'] = None; "
               "from tcallus.cli import main; sys.exit(main(sys.argv[1:]))"]
    spec = tmp_path / "s.toml"
    spec.write_text('[sweep]\nmode = "grid"\nname = "sig"\n'
                    '[base]\n"model.origin" = "soft_tissue"\n"model.element_size" = 1.0\n'
                    '"output.vtk" = false\n"output.figures" = false\n"model.max_days" = 400\n'
                    '"equilibrium.enabled" = false\n'
                    '[vary]\n"loading.peak_force" = [400.0, 500.0]\n')
    out = tmp_path / "o"
    p = subprocess.Popen([*cmd, "sweep", str(spec), "--out", str(out),
                          "--workers", "2", "--quiet"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    folders = []
    while time.monotonic() - t0 < 240:  # until both cases have finished a few days
        assert p.poll() is None, p.communicate()
        folders = sorted(out.glob("case_*"))
        if len(folders) == 2 and all((f / "history.csv").exists() and len(days_of(f / "history.csv")) > 3
                                     for f in folders):
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=180)
    assert p.returncode == 143, err
    assert "Traceback" not in err
    for f in folders:
        s = json.loads((f / "summary.json").read_text())
        assert s["status"] == "interrupted", (f.name, s)
        rec = json.loads((f / "sweep_case.json").read_text())
        assert rec["attempts"][-1]["status"] == "interrupted"
        d = days_of(f / "history.csv")
        assert d == list(range(d[-1] + 1))
    with open(out / "results.csv", newline="") as fh:
        assert {r["status"] for r in csv.DictReader(fh)} == {"interrupted"}


def test_predicted_compute_time_is_checked_against_runtime_max_hours():
    from tcallus.config import load_config
    from tcallus.io import preflight

    cfg = load_config(None, ["model.origin=soft_tissue", "solver.name=schur-cg",
                             "loading.ramp_steps=1000"])
    p = preflight.predict(cfg)
    assert p.seconds > 3600 * 72  # 121 days x 1000 steps of the slowest solver
    with pytest.raises(InputError, match=r"runtime.max_hours = 72: .*loading.ramp_steps = 1000"):
        preflight.check_run(cfg)
    preflight.check_run(cfg.replace({"runtime.max_hours": 0.0}))  # no limit
    fast = preflight.predict(cfg.replace({"solver.name": "direct", "loading.ramp_steps": 10}))
    assert fast.seconds < p.seconds / 100


# -- defects the fuzz found ------------------------------------------------------------------
def test_a_non_finite_stimulus_stops_the_day_naming_it():
    """Fuzz: porosity 5e-324 gave v = q / porosity = inf and a 'finished' run with inf in
    history.csv. The range is now [0.001, 1), and any non-finite stimulus stops the day."""
    import numpy as np

    from tcallus.config import load_config
    from tcallus.healing.simulation import HealingSimulation, SimulationError

    with pytest.raises(InputError, match="porosity"):
        load_config(None, ["tissues.granulation.porosity=5e-324"])
    sim = HealingSimulation(load_config(None, ["model.origin=soft_tissue", "model.element_size=1.0"]))
    real = sim.poro.stimuli

    def poisoned(x):  # the rule's fluid velocity (interstitial) made infinite in one element
        st = dict(real(x))
        v = np.array(st["interstitial_velocity_um_s"], dtype=float)
        v[np.argmax(v)] = np.inf
        st["interstitial_velocity_um_s"] = v
        return st

    sim.poro.stimuli = poisoned
    with pytest.raises(SimulationError,
                       match=r"day 0: non-finite interstitial_velocity_um_s .* at r = "):
        sim.run(max_days=0)
