"""model.mechanics_every: the analysis on every N-th day, the stimuli held between, and an
exact resume from a day between analyses."""
import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing.simulation import HealingSimulation
from tcallus.io.checkpoint import checkpoint_arrays, load_checkpoint, write_checkpoint

CFG = {"model.element_size": 2.0, "model.origin": "soft_tissue"}


def _rows(sim, state, days):
    return [sim.advance(state) for _ in range(days)]


@pytest.mark.parametrize("kinematics", ["small", "large"])
def test_the_days_between_analyses_read_the_last_one(kinematics):
    cfg = Config.default().replace(**CFG, **{"mechanics.kinematics": kinematics,
                                             "model.mechanics_every": 3})
    sim = HealingSimulation(cfg)
    rs = _rows(sim, sim.initial_state(), 7)
    ifs = [r.ifs for r in rs]
    assert ifs[0] == ifs[1] == ifs[2] and ifs[3] == ifs[4] == ifs[5]
    assert ifs[3] != ifs[0] and ifs[6] != ifs[3]
    for d in (1, 2):  # the regulation reads day 0's stimuli, the cells spread daily
        np.testing.assert_array_equal(rs[d].fields["octahedral_shear_strain"],
                                      rs[0].fields["octahedral_shear_strain"])
        assert rs[d].row["newton_iterations"] == 0
    assert rs[2].row["cells_mean"] > rs[1].row["cells_mean"] > rs[0].row["cells_mean"]
    # day 0 and 3 are the every-day run's days 0 and the N = 1 run differs from day 1
    every = HealingSimulation(cfg.replace(**{"model.mechanics_every": 1}))
    r1 = _rows(every, every.initial_state(), 2)
    assert r1[0].ifs == ifs[0] and r1[1].ifs != ifs[1]


def test_a_resume_on_a_day_between_analyses_is_the_uninterrupted_run(tmp_path):
    cfg = Config.default().replace(**CFG, **{"mechanics.kinematics": "large",
                                             "model.mechanics_every": 3})
    sim = HealingSimulation(cfg)
    state = sim.initial_state()
    ref = _rows(sim, state, 8)
    sim2 = HealingSimulation(cfg)
    s2 = sim2.initial_state()
    _rows(sim2, s2, 5)  # days 0-4: day 4 lies between the analyses of days 3 and 6
    write_checkpoint(tmp_path, checkpoint_arrays(s2, cfg.hash()))
    sim3 = HealingSimulation(cfg)
    s3 = load_checkpoint(tmp_path, sim3)
    rest = _rows(sim3, s3, 3)
    assert [r.ifs for r in rest] == [r.ifs for r in ref[5:]]
    for a, b in zip(rest, ref[5:]):
        for k, v in a.row.items():
            if not k.startswith("seconds"):
                assert v == b.row[k], k


def test_mechanics_every_is_checked():
    with pytest.raises(ConfigError, match=r"model.mechanics_every = 0: must be in \[1, 60\]"):
        load_config(overrides=["model.mechanics_every=0"])
