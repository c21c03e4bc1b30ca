"""Run folders written before the config package (tcallus 7558555) still resume
and are still recognised as finished; renamed keys are migrated, keys added
since take their defaults (tcallus.config.hashing, load_run_config)."""
import csv
import json
import logging
import shutil
from pathlib import Path

import pytest

from tcallus.config import HASH_FORMAT, Config, load_run_config
from tcallus.io.checkpoint import checkpoint_config_hash
from tcallus.io.run_folder import run_to_folder
from tcallus.studies.case import folder_state, run_case

OLD = Path(__file__).parent / "fixtures" / "old_run_7558555"
#: the fixture's configuration: defaults but these
#: the fixture's run keys, and the defaults of 7558555 that have changed since (its
#: config.toml stores every key, so it keeps them when read now)
OLD_KEYS = {"model.origin": "soft_tissue", "model.max_days": 2,
            "mechanics.kinematics": "small", "mechanics.solid": "svk",
            "solver.max_iterations": 2000}
#: IFS of days 3 and 4 of `tcallus run --origin soft_tissue --days 12` on 7558555
IFS_DAY_3_4 = (0.1120137184, 0.1003244103)


def rows(folder):
    with open(folder / "history.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def old(tmp_path):
    folder = tmp_path / "old"
    shutil.copytree(OLD, folder)
    return folder


def test_the_fixture_is_an_old_folder():
    summary = json.loads((OLD / "summary.json").read_text())
    assert summary["status"] == "finished" and "config_hash_format" not in summary
    stored, fmt = checkpoint_config_hash(OLD)
    assert fmt is None
    new = Config().replace(OLD_KEYS).hash()
    assert stored == summary["config_hash"] != new  # the old full-dict hash
    assert "processes" not in (OLD / "config.toml").read_text()  # a key added since


def test_an_old_folder_reads_with_the_current_schema():
    cfg = load_run_config(OLD / "config.toml")
    assert cfg == Config().replace(OLD_KEYS)
    assert cfg.changed() == OLD_KEYS
    assert cfg.solver.processes == 0 and cfg.output.background is True  # the defaults


def test_an_old_folder_resumes(old):
    before = rows(old)
    cfg = load_run_config(old / "config.toml").replace(**{"model.max_days": 4})
    assert folder_state(old, load_run_config(old / "config.toml").hash()) == "finished"
    out = run_to_folder(cfg, old, resume=True, allow_config_change=True, quiet=True)
    after = rows(old)
    assert [int(r["day"]) for r in after] == [0, 1, 2, 3, 4]
    assert after[:3] == before  # the finished days are not recomputed
    assert tuple(float(r["ifs"]) for r in after[3:]) == IFS_DAY_3_4
    assert out.summary["status"] == "finished"
    assert out.summary["config_hash"] == cfg.hash()
    assert out.summary["config_hash_format"] == HASH_FORMAT
    assert checkpoint_config_hash(old) == (cfg.hash(), HASH_FORMAT)
    assert folder_state(old, cfg.hash()) == "finished"


def test_a_moved_key_is_migrated_with_one_logged_line(old, caplog):
    text = (old / "config.toml").read_text()
    # as written before the regulation-rule sections: [regulation] a = ...
    text = text.replace("[regulation]\n", "[regulation]\na = 0.04\n", 1)
    text = text.replace("[regulation.prendergast]\na = 0.0375\n", "[regulation.prendergast]\n")
    (old / "config.toml").write_text(text)
    with caplog.at_level(logging.WARNING, logger="tcallus.config"):
        cfg = load_run_config(old / "config.toml")
        load_run_config(old / "config.toml")  # read again: not logged again
    assert cfg.regulation.prendergast.a == 0.04
    lines = [r.getMessage() for r in caplog.records if "regulation.a" in r.getMessage()]
    assert len(lines) == 1 and lines[0].endswith("regulation.a -> regulation.prendergast.a (migrated)")
    # a config file given by the user still names the new key instead
    from tcallus.config import ConfigError, load_config

    with pytest.raises(ConfigError, match=r"regulation\.a is now regulation\.prendergast\.a"):
        load_config(old / "config.toml")


def test_a_renamed_key_is_migrated(old, monkeypatch, caplog):
    from tcallus.config import tree

    monkeypatch.setitem(tree.RENAMED_KEYS, "runtime.cpu_threads", "runtime.threads")
    text = (old / "config.toml").read_text().replace("threads = 0", "cpu_threads = 3")
    (old / "config.toml").write_text(text)
    with caplog.at_level(logging.WARNING, logger="tcallus.config"):
        assert load_run_config(old / "config.toml").runtime.threads == 3
    assert sum("runtime.cpu_threads -> runtime.threads" in r.getMessage()
               for r in caplog.records) == 1


def test_an_old_finished_folder_is_skipped_by_the_study_runner(old):
    cfg = Config().replace(OLD_KEYS)
    r = run_case({"case": "old", "folder": str(old), "config": cfg.to_dict(), "arch": "cpu",
                  "threads": None})
    assert (r["status"], r["action"]) == ("finished", "skipped")
    assert rows(old) == rows(OLD)
    # killed after day 2: resumed, not restarted
    s = json.loads((old / "summary.json").read_text())
    (old / "summary.json").write_text(json.dumps(dict(s, status="running")))
    assert folder_state(old, cfg.hash()) == "resumable"


def test_a_config_toml_lacking_a_newer_key_is_still_recognised(tmp_path):
    cfg = Config().replace(OLD_KEYS)
    folder = tmp_path / "run"
    run_to_folder(cfg.replace(**{"output.figures": False}), folder, quiet=True)
    done = load_run_config(folder / "config.toml")
    text = (folder / "config.toml").read_text()
    assert "\nbackground = true\n" in text
    (folder / "config.toml").write_text(text.replace("\nbackground = true\n", "\n"))
    assert load_run_config(folder / "config.toml") == done
    assert folder_state(folder, done.hash()) == "finished"
    # a key that differs from its default is part of the hash
    assert done.replace(**{"output.background": False}).hash() != done.hash()
