"""The command-line interface, run as a user would (subprocesses)."""
import json
import os
import subprocess
import sys
try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # Python 3.9-3.10 (pyproject allows >= 3.9)
    import tomli as tomllib

import pytest


def tcallus(*args, cwd=None):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "tcallus.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


def test_verify_json_passes_and_lists_rows():
    r = tcallus("verify", "--json", "--case", "undrained_step", "--case", "unconfined_ramp")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert {row["case"] for row in rows} == {"undrained_step", "unconfined_ramp"}
    assert all(set(row) >= {"case", "quantity", "rel_error", "tolerance", "passed"} for row in rows)
    assert all(row["passed"] for row in rows)


def test_verify_fails_with_nonzero_exit_when_a_case_fails():
    # no stabilisation: the undrained checkerboard test must fail
    r = tcallus("verify", "--case", "undrained_step", "--set", "stab_factor=0")
    assert r.returncode == 1
    assert "FAIL" in r.stdout


def test_config_show_parses_back():
    r = tcallus("config", "--show", "--set", "model.origin=marrow")
    assert r.returncode == 0, r.stderr
    d = tomllib.loads(r.stdout)
    assert d["model"]["origin"] == "marrow"
    assert d["regulation"]["prendergast"]["a"] == 0.0375


@pytest.mark.parametrize("args, words", [
    (["run", "--set", "model.origrin=all"], ["model.origrin", "did you mean"]),
    (["run", "--origin", "marow"], ["model.origin", "marrow"]),
    (["run", "--set", "geometry.gap=100"], ["geometry.gap"]),
    (["run", "--set", "regulation.prendergast.a=-1"], ["regulation.prendergast.a", "> 0"]),
    (["run", "--config", "/nonexistent/x.toml"], ["x.toml"]),
    (["verify", "--set", "nosuch=1"], ["nosuch"]),
    (["plot", "/nonexistent/run"], ["history.csv"]),
])
def test_bad_input_gives_one_clear_line(args, words, tmp_path):
    r = tcallus(*args, "--out", str(tmp_path / "o")) if args[0] == "run" else tcallus(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in r.stderr, r.stderr
    assert not (tmp_path / "o" / "history.csv").exists()  # stopped before any computation


@pytest.mark.slow
def test_run_and_plot(tmp_path):
    out = tmp_path / "run"
    r = tcallus("run", "--origin", "instant", "--days", "2", "--set", "model.element_size=1.0",
                "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    assert "run folder" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "finished" and s["days_run"] == 2
    assert (out / "tcallus.log").exists()
    (out / "figures" / "ifs.png").unlink()
    r = tcallus("plot", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "figures" / "ifs.png").exists()


def test_absent_gpu_is_one_warning_and_the_arch_used_is_recorded(tmp_path):
    out = tmp_path / "g"
    r = tcallus("run", "--arch", "gpu", "--days", "1", "--out", str(out), "--origin", "soft_tissue",
                "--set", "model.element_size=1.0", "--set", "output.vtk=false",
                "--set", "output.figures=false", "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["arch_requested"] == "gpu"
    log = (out / "tcallus.log").read_text()
    assert f"taichi initialised: arch={s['arch']} (asked for gpu)" in log
    if s["arch"] == "cpu":  # no GPU on this machine: one line says so, nothing else
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "--arch gpu" in lines[0] and "CPU" in lines[0], r.stderr


def test_a_named_backend_that_is_absent_or_unknown_is_refused_in_one_line(tmp_path):
    for arch, words in (("tpu", "not a Taichi backend"), ("cuda", "no cuda device")):
        out = tmp_path / arch
        r = tcallus("run", "--arch", arch, "--days", "1", "--out", str(out), "--quiet")
        if arch == "cuda" and r.returncode == 0:  # pragma: no cover - a machine with CUDA
            continue
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2 and len(lines) == 1 and words in lines[0], r.stderr
        assert "allowed" in lines[0] and not (out / "history.csv").exists()


def test_run_full_output_sets_output_full(monkeypatch, tmp_path):
    """``tcallus run --full-output`` = ``--set output.full=true`` (every day, float64)."""
    import tcallus.cli as tcli
    import tcallus.io.run_folder as rf

    seen = {}

    def fake_run(cfg, out, **kw):
        seen["full"] = cfg.output.full
        raise SystemExit(0)

    monkeypatch.setattr(tcli.run, "setup_logging", lambda args, folder=None: None)
    monkeypatch.setattr(tcli.run, "init_runtime", lambda args, config=None: None)
    monkeypatch.setattr(rf, "run_to_folder", fake_run)
    for flags, full in ((["--full-output"], True), ([], False)):
        args = tcli.build_parser().parse_args(["run", *flags, "--out", str(tmp_path / str(full))])
        with pytest.raises(SystemExit):
            args.fn(args)
        assert seen["full"] is full


def test_compute_flags_have_one_meaning_each(monkeypatch, tmp_path):
    """--threads sets Taichi's threads only; --processes the direct solver's
    processes; --no-background-writer the writer; none is recorded in the config."""
    import tcallus.cli as tcli
    from tcallus import runtime
    from tcallus.cli.common import init_runtime
    from tcallus.config import Config

    seen = {}
    monkeypatch.setattr(runtime, "init", lambda arch, threads: seen.update(arch=arch, threads=threads))
    monkeypatch.setattr(runtime, "_overrides", {"processes": None, "background": None,
                                                "share": None})
    monkeypatch.setattr(runtime, "available_cores", lambda: 4)
    parse = tcli.build_parser().parse_args

    init_runtime(parse(["run", "--threads", "1"]), Config())
    assert seen == {"arch": "cpu", "threads": 1}
    assert runtime.solver_processes(0) is None and runtime.background_writer(True)

    init_runtime(parse(["run", "--processes", "3", "--no-background-writer"]), Config())
    assert seen["threads"] is None  # all cores
    assert runtime.solver_processes(0) == 3 and not runtime.background_writer(True)

    init_runtime(parse(["run"]), Config().replace(**{"solver.processes": 2, "output.background": False,
                                                      "runtime.threads": 2}))
    assert seen["threads"] == 2
    assert runtime.solver_processes(2) == 2 and not runtime.background_writer(False)
    monkeypatch.setattr(runtime, "available_cores", lambda: 1)
    assert not runtime.background_writer(True)  # nothing to overlap on one core

    # a study worker's share of the cores: below the flag and the key, above automatic
    runtime.set_overrides(share=1)
    assert runtime.solver_processes(0) == 1 and runtime.solver_processes(3) == 3
    runtime.set_overrides(processes=2, share=1)
    assert runtime.solver_processes(3) == 2
    runtime.set_overrides()
    assert runtime.solver_processes(0) is None

    with pytest.raises(Exception, match=r"--processes -1: must be >= 0"):
        init_runtime(parse(["run", "--processes", "-1"]), Config())
    text = tcli.build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "--processes" in text and "--no-background-writer" in text


def test_run_terminal_lines_are_one_fact_each(tmp_path):
    """The end of ``tcallus run``: the IFS, the healing days, the folder and the wall time,
    each on its own short line (no raw summary dict)."""
    from tcallus.cli.run import summary_lines

    s = {"status": "finished", "days_run": 40, "ifs_initial": 0.18, "ifs_final": 0.004,
         "day_ifs_below_0.01": 35, "bridging_day": 40}
    assert summary_lines(s, tmp_path, 63.2) == [
        "IFS 0.1800 on day 0, 0.0040 on day 40", "healed: IFS < 0.01 on day 35, bridged on day 40",
        f"run folder: {tmp_path}", "wall time 63 s"]
    s.update(ifs_final=0.1, **{"day_ifs_below_0.01": None, "bridging_day": None})
    assert summary_lines(s, tmp_path, 1)[1] == ("healed: not within 40 days (IFS never < 0.01, "
                                                "not bridged)")


def test_cells_study_is_a_subcommand(tmp_path, capsys):
    """``tcallus cells-study OUT --table-only``: the table of run folders already in OUT."""
    import tcallus.cli as tcli
    from tcallus.healing.cells import ORIGINS

    for origin in ORIGINS:
        d = tmp_path / "diffusion" / origin
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(
            {"ifs_initial": 0.2, "day_ifs_below_0.01": 30, "bridging_day": 35, "days_run": 40}))
    assert tcli.main(["cells-study", str(tmp_path), "--table-only", "--models", "diffusion"]) == 0
    rows = json.loads((tmp_path / "cells_study.json").read_text())
    assert [r["origin"] for r in rows] == list(ORIGINS)
    assert "| diffusion | soft_tissue | 0.200 | 30 | 35 |" in capsys.readouterr().out
