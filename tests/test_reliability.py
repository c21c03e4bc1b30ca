"""Failure handling and determinism of runs."""
import csv
import json
import subprocess
import sys

import pytest

BASE = ["--origin", "soft_tissue", "--set", "model.element_size=1.0", "--set", "output.vtk=false",
        "--set", "output.figures=false", "--quiet"]
TIMING = {"seconds", "seconds_fe"}


def run(*args):
    return subprocess.run([sys.executable, "-m", "tcallus.cli", "run", *args], capture_output=True,
                          text=True, timeout=600)


def history(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


@pytest.mark.parametrize("sets, words", [
    (["tissues.granulation.E=0.02", "mechanics.kinematics=small"],
     ["day 0", "octahedral shear strain", "strain_limit"]),
    # large strain (the default): the soft callus inverts an element, the step is cut
    # to its limit and the day fails naming the element and its region
    (["tissues.granulation.E=0.02"], ["day 0", "non-positive Jacobian", "step cuts", "callus"]),
    (["solver.name=jacobi-cg", "solver.max_iterations=1", "mechanics.kinematics=small"],
     ["day 0", "jacobi-cg: no convergence"]),
])
def test_failure_stops_with_day_cause_and_failed_status(tmp_path, sets, words):
    out = tmp_path / "run"
    args = list(BASE) + ["--days", "3", "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    r = run(*args)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in r.stderr, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed"
    assert words[0] in s["error"]


def test_strain_explosion_names_the_region(tmp_path):
    # the strain-limit path (small strain); the large-strain failure names its region in
    # test_failure_stops_with_day_cause_and_failed_status
    r = run(*BASE, "--days", "1", "--out", str(tmp_path / "r"), "--set", "tissues.granulation.E=0.02",
            "--set", "mechanics.kinematics=small")
    assert any(name in r.stderr for name in ("gap", "external callus", "internal callus")), r.stderr


@pytest.mark.slow
def test_same_config_same_history_on_1_and_2_threads(tmp_path):
    """Bitwise: the direct solver, the element kernels (one slot per element)
    and the serial diffusion kernel do not depend on the thread count."""
    outs = []
    for i, threads in enumerate(("1", "2", "2")):
        out = tmp_path / f"run{i}"
        r = run(*BASE, "--days", "4", "--threads", threads, "--out", str(out))
        assert r.returncode == 0, r.stderr
        outs.append(history(out / "history.csv"))
    assert outs[1] == outs[2]  # same config twice in a row
    assert outs[0] == outs[1]  # 1 vs 2 threads
