"""The study origin "internal": cells held at n_max in the internal callus and the gap
from day 0, nothing spreads (the test of the medullary route, docs/model.md "The marrow
origin"); not one of the paper's scenarios."""
import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing import cells as cm
from tcallus.healing import geometry as geo
from tcallus.healing.simulation import HealingSimulation
from tcallus.studies.reproduce import SCENARIOS


def coarse(**kw):
    return Config.default().replace({"model.element_size": 1.0, "model.origin": "internal",
                                     **kw})


def test_internal_is_a_study_origin_not_a_reproduced_scenario():
    assert "internal" in cm.ALLOWED_ORIGINS and "internal" not in cm.ORIGINS
    assert tuple(SCENARIOS) == ("soft_tissue", "periosteum", "marrow", "all", "instant")
    assert load_config(overrides=["model.origin=internal"]).model.origin == "internal"
    with pytest.raises(ConfigError, match=r"model\.origin.*internal"):
        load_config(overrides=["model.origin=inside"])  # the allowed values name it
    # nothing spreads, whatever cells.diffusion says
    assert cm.diffusion_coefficient("internal", 1.5) == 0.0
    assert coarse(**{"cells.diffusion": 1.5}).diffusion_coefficient() == 0.0


def test_internal_mask_is_the_internal_callus_and_the_gap():
    gm = geo.build_callus_model(h=1.0)
    m = gm.origin_masks["internal"]
    assert np.array_equal(m, np.isin(gm.region, (geo.GAP, geo.INTERNAL_CALLUS)))
    assert m.any() and not (m & ~gm.cell_domain).any()


@pytest.mark.parametrize("model", ["diffusion", "proliferation"])
def test_cells_stay_at_n_max_in_the_internal_callus_and_gap_only(model):
    sim = HealingSimulation(coarse(**{"cells.model": model, "cells.n_max": 2.0}))
    held = sim.geometry.origin_masks["internal"]
    st = sim.initial_state()
    for _ in range(3):
        sim.advance(st)
        n = st.arrays["cells"]
        assert np.all(n[held] == 2.0) and np.all(n[~held] == 0.0)
    assert sim.parameters_used()["origin"] == "internal"
