"""A researcher's own rule (regulation.theory = "python:..."): loading, the errors of a
bad spec (configuration time, exit 2, before any computation), the checks of what the
function returns (day 0, naming the function), and a rule from a file outside the
package run through the command line."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing import regulation as rg
from tcallus.healing.simulation import HealingSimulation, SimulationError
from tcallus.healing.theories.base import RuleResult
from tcallus.healing.theories.user import UserRule, parse_spec
from tcallus.healing.tissues import TissueCode as T

ROOT = Path(__file__).resolve().parents[1]
COARSE = {"model.element_size": 2.0, "model.origin": "all"}

RULES = '''
import numpy as np

def bone_below(stimuli):
    g = stimuli["octahedral_shear_strain"]
    assert stimuli.units["octahedral_shear_strain"] == "-"
    return np.where(g < 0.05, 3, 1).astype(np.int16)

def with_fields(stimuli):
    from tcallus.healing.theories.base import RuleResult
    g = stimuli["octahedral_shear_strain"]
    return RuleResult(codes=np.full(g.shape, 2), fields={"my_field": 2 * g})

def wrong_shape(stimuli):
    return np.ones(3, dtype=int)

def unknown_code(stimuli):
    g = stimuli["octahedral_shear_strain"]
    return np.full(g.shape, 9)

def floats(stimuli):
    return np.ones(stimuli["octahedral_shear_strain"].shape)

def crashes(stimuli):
    raise KeyError("no_such_stimulus")

def needs_missing(stimuli):
    return None
needs_missing.stimuli = ("temperature_K",)

not_a_function = 3
'''


@pytest.fixture(scope="module")
def rule_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("rules") / "lab_rules.py"
    p.write_text(RULES)
    return p


def spec(path, fn):
    return f"python:{path}:{fn}"


def coarse(theory):
    return Config.default().replace(**{**COARSE, "regulation.theory": theory})


def test_parse_spec():
    assert parse_spec("python:pkg.mod:fn") == ("pkg.mod", "fn", False)
    assert parse_spec("python:/a/b/x.py:fn") == ("/a/b/x.py", "fn", True)
    assert parse_spec("python:rel/x.py:f2") == ("rel/x.py", "f2", True)


def test_file_rule_runs_and_its_codes_are_used(rule_file):
    sim = HealingSimulation(coarse(spec(rule_file, "bone_below")))
    r = sim.advance(sim.initial_state())
    g = r.fields["octahedral_shear_strain"]
    want = np.where(g < 0.05, T.IMMATURE_BONE, T.FIBROUS)
    np.testing.assert_array_equal(r.fields["tissue_code"][sim.regulated], want[sim.regulated])
    p = sim.parameters_used()["regulation"]
    assert p["theory"] == spec(rule_file, "bone_below") and len(p["source_sha256"]) == 64


def test_rule_result_with_fields(rule_file):
    sim = HealingSimulation(coarse(spec(rule_file, "with_fields")))
    r = sim.advance(sim.initial_state())
    np.testing.assert_allclose(r.fields["my_field"], 2 * r.fields["octahedral_shear_strain"])
    assert np.all(r.fields["tissue_code"][sim.regulated] == T.CARTILAGE)


def test_module_rule(rule_file, monkeypatch):
    monkeypatch.syspath_prepend(str(rule_file.parent))
    rule = rg.make_rule("python:lab_rules:bone_below")
    assert isinstance(rule, UserRule)
    st = {"octahedral_shear_strain": np.array([[0.01, 0.2]])}

    class S(dict):
        units = {"octahedral_shear_strain": "-"}
    out = rule.regulate(S(st))
    assert isinstance(out, RuleResult) and out.codes.tolist() == [[3, 1]]


@pytest.mark.parametrize("theory, message", [
    ("python:/no/such/dir/rule.py:f", r"no such file '/no/such/dir/rule\.py'"),
    ("python:no_such_pkg_xyz.rules:f", r"no module named 'no_such_pkg_xyz\.rules'"),
    ("python:{file}:missing", r"has no function 'missing'; it defines bone_below"),
    ("python:{file}:not_a_function", r"'not_a_function' .* is not callable"),
    ("python:{file}", r"expected python:MODULE:FUNCTION, python:/path/to/file\.py:FUNCTION or entry:NAME"),
    ("python:{file}:1x", r"'1x' is not a Python function name"),
])
def test_bad_spec_is_a_config_error(rule_file, theory, message):
    theory = theory.format(file=rule_file)
    with pytest.raises(ConfigError, match=r"regulation\.theory = '[^']*': .*" + message):
        load_config(overrides=[f"regulation.theory={theory}"])


def test_a_file_that_fails_to_import_is_a_config_error(tmp_path):
    p = tmp_path / "broken.py"
    p.write_text("def f(stimuli):\n    return (\n")
    with pytest.raises(ConfigError, match=r"loading '.*broken\.py' raised SyntaxError"):
        load_config(overrides=[f"regulation.theory=python:{p}:f"])


@pytest.mark.parametrize("fn, message", [
    ("wrong_shape", r"returned codes of shape \(3,\); expected \(\d+, \d+\)"),
    ("unknown_code", r"returned unknown tissue code 9 \(\d+ elements\); allowed: FIBROUS = 1"),
    ("floats", r"returned codes of dtype float64; expected integers"),
    ("crashes", r"raised KeyError: 'no_such_stimulus'"),
])
def test_bad_output_stops_day_0_naming_the_rule(rule_file, fn, message):
    sim = HealingSimulation(coarse(spec(rule_file, fn)))
    with pytest.raises(SimulationError, match=r"day 0: regulation rule 'python:.*lab_rules\.py:"
                                              + fn + r"': function '" + fn + r"' of file '[^']*' "
                                              + message):
        sim.advance(sim.initial_state())


def test_declared_stimuli_are_checked_before_day_0(rule_file):
    with pytest.raises(SimulationError, match=r"'python:.*needs_missing' needs the stimulus "
                                              r"'temperature_K'"):
        HealingSimulation(coarse(spec(rule_file, "needs_missing")))


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "tcallus.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300,
                          env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})


@pytest.mark.slow
def test_a_rule_from_a_file_outside_the_package_runs_through_the_cli(tmp_path):
    """The example rule of examples/, copied outside the checkout; bad specs exit 2 before
    any computation (no run folder), a bad output exits 1 on day 0 naming the rule."""
    rule = tmp_path / "elsewhere" / "my_rule.py"
    rule.parent.mkdir()
    rule.write_text((ROOT / "examples" / "my_rule.py").read_text()
                    + textwrap.dedent('''
                    def bad(stimuli):
                        return np.zeros(stimuli["eps_1"].shape, dtype=int)  # granulation: no
                    '''))
    base = ["run", "--quiet", "--set", "model.element_size=2.0", "--set", "model.max_days=1",
            "--set", "output.figures=false", "--set", "output.vtk=false"]
    out = tmp_path / "run"
    r = _cli(*base, "--out", str(out), "--set",
             f"regulation.theory=python:{rule}:shear_and_pressure", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "finished"
    r = _cli(*base, "--out", str(tmp_path / "bad1"), "--set",
             f"regulation.theory=python:{rule}:nofn", cwd=tmp_path)
    assert r.returncode == 2 and "has no function 'nofn'" in r.stderr
    assert not (tmp_path / "bad1").exists()
    r = _cli(*base, "--out", str(tmp_path / "bad2"), "--set",
             f"regulation.theory=python:{rule}:bad", cwd=tmp_path)
    assert r.returncode == 1, r.stderr[-2000:]
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("tcallus:")][-1]
    assert "day 0: regulation rule" in line and "function 'bad'" in line
    assert "unknown tissue code 0" in line


def test_entry_point_rule(monkeypatch, rule_file):
    """entry:NAME loads an installed package's entry point of the group tcallus.regulation."""
    import importlib.metadata as md

    from tcallus.healing.theories import user

    monkeypatch.syspath_prepend(str(rule_file.parent))
    eps = md.EntryPoints([md.EntryPoint("lab", "lab_rules:bone_below", user.ENTRY_GROUP)])
    monkeypatch.setattr(md, "entry_points", lambda group=None: eps if group == user.ENTRY_GROUP
                        else md.EntryPoints([]))
    c = load_config(overrides=["regulation.theory=entry:lab"])
    rule = rg.rule_from_config(c.regulation)
    assert isinstance(rule, UserRule) and rule.fn.__name__ == "bone_below"
    with pytest.raises(ConfigError, match=r"regulation\.theory = 'entry:nope': no entry point "
                                          r"'nope' in the group 'tcallus\.regulation'; installed: lab"):
        load_config(overrides=["regulation.theory=entry:nope"])


def test_the_rule_cannot_change_the_stimuli(tmp_path):
    p = tmp_path / "mutating.py"
    p.write_text("def f(stimuli):\n    stimuli['eps_1'][...] = 0\n    return None\n")
    sim = HealingSimulation(coarse(f"python:{p}:f"))
    with pytest.raises(SimulationError, match=r"raised ValueError: assignment destination is "
                                              r"read-only"):
        sim.advance(sim.initial_state())
