"""The seams of the daily loop: a cell model and a regulation rule defined here
plug into HealingSimulation without touching the loop; the registries refuse
unknown names and rules that ask for stimuli the mechanics does not provide;
summary.json records the parameters actually used."""
import json

import numpy as np
import pytest

from tcallus.config import Config, ConfigError, load_config
from tcallus.healing import cells as cm
from tcallus.healing import regulation as rg
from tcallus.healing.regulation import RuleResult
from tcallus.io.run_folder import run_to_folder
from tcallus.healing.simulation import HealingSimulation, SimulationError
from tcallus.healing.stimuli import CARTESIAN_ONLY, UNITS
from tcallus.healing.tissues import CODE_DTYPE, TissueCode

COARSE = {"model.element_size": 1.0, "model.origin": "soft_tissue"}


def coarse(**kw):
    return Config.default().replace(**{**COARSE, **kw})


class GrowingCells:
    """Two named arrays: cells fill their domain at a constant rate, and a growth
    factor decays; knows nothing of the grid's dimension."""

    name = "growing"
    state_names = ("cells", "growth_factor")

    def __init__(self, config, geometry):
        self.domain = geometry.cell_domain
        self.rate = 0.25  # n_max per day

    def initial_arrays(self):
        return {"cells": np.where(self.domain, 0.25, 0.0),
                "growth_factor": np.where(self.domain, 1.0, 0.0)}

    def step(self, arrays, dt):
        assert "history.codes" in arrays  # the whole state is readable
        return {"cells": np.where(self.domain, np.minimum(arrays["cells"] + self.rate * dt, 1.0), 0.0),
                "growth_factor": arrays["growth_factor"] * np.exp(-0.5 * dt)}

    def cell_fraction(self, arrays):
        return np.clip(arrays["cells"], 0.0, 1.0)

    def parameters_used(self):
        return {"model": self.name, "rate_per_day": self.rate}


class ShearOnly:
    """Octahedral shear strain alone: fibrous above the limit, mature bone below."""

    name = "shear-only"
    stimuli = ("octahedral_shear_strain",)

    def __init__(self, limit=0.05):
        self.limit = limit
        self.seen = []

    def regulate(self, stimuli):
        g = stimuli["octahedral_shear_strain"]
        self.seen.append(dict(stimuli.units))
        codes = np.where(g > self.limit, TissueCode.FIBROUS, TissueCode.MATURE_BONE)
        return RuleResult(codes=codes.astype(CODE_DTYPE), fields={"shear_ratio": g / self.limit})

    def parameters_used(self):
        return {"theory": self.name, "limit": self.limit}


def test_custom_cell_model_and_rule_plug_in():
    rule = ShearOnly()
    sim = HealingSimulation(coarse(), cell_model=GrowingCells, rule=rule)
    assert set(sim.initial_state().arrays) >= {"cells", "growth_factor", "history.codes"}
    st = sim.initial_state()
    rows = []
    for day in range(3):
        r = sim.advance(st)
        rows.append(r.row)
        assert r.day == day
        # the model's arrays are the day's fields, the rule's diagnostics too
        np.testing.assert_array_equal(r.fields["growth_factor"], st.arrays["growth_factor"])
        assert "shear_ratio" in r.fields and "stimulus" not in r.fields
        # every declared stimulus is computed (but the 3D model's Cartesian strains)
        assert set(UNITS) - set(CARTESIAN_ONLY) <= set(r.fields)
        g = r.fields["octahedral_shear_strain"]
        want = np.where(g > 0.05, TissueCode.FIBROUS, TissueCode.MATURE_BONE)
        np.testing.assert_array_equal(r.fields["tissue_code"][sim.regulated], want[sim.regulated])
    # the cell model ran between the days (not before day 0) and drives the mixtures
    assert [round(r["cells_mean"], 12) for r in rows] == [0.25, 0.5, 0.75]
    assert st.arrays["growth_factor"].max() == pytest.approx(np.exp(-1.0))
    assert r.fields["fraction_granulation"][sim.regulated] == pytest.approx(0.25)
    assert rule.seen[0]["octahedral_shear_strain"] == "-"
    assert not any(k.endswith("_stimulus") for k in rows[0])  # the rule gives no S
    assert sim.parameters_used()["cells"] == {"model": "growing", "rate_per_day": 0.25}
    assert sim.parameters_used()["regulation"]["theory"] == "shear-only"


def test_rule_object_equal_to_the_default_gives_the_same_day():
    """The Prendergast rule passed as an object is the configured one."""
    a = HealingSimulation(coarse())
    b = HealingSimulation(coarse(), rule=rg.PrendergastRule(rg.DEFAULT_PARAMS))
    ra, rb = a.advance(a.initial_state()), b.advance(b.initial_state())
    assert ra.row == {**rb.row, "seconds": ra.row["seconds"], "seconds_fe": ra.row["seconds_fe"]}


def test_rule_asking_for_an_unprovided_stimulus_is_refused():
    class NeedsOxygen(ShearOnly):
        name = "oxygen"
        stimuli = ("octahedral_shear_strain", "oxygen_tension")

    with pytest.raises(SimulationError, match=r"rule 'oxygen' needs the stimulus "
                                              r"'oxygen_tension', which the mechanics does not "
                                              r"provide; provided: .*hydrostatic_stress_mpa"):
        HealingSimulation(coarse(), rule=NeedsOxygen())


def test_rule_returning_wrong_shape_or_codes_stops_day_0():
    class Flat(ShearOnly):
        name = "flat"

        def regulate(self, stimuli):
            return RuleResult(codes=np.zeros(7, dtype=CODE_DTYPE))

    sim = HealingSimulation(coarse(), rule=Flat())
    with pytest.raises(SimulationError, match=r"day 0: regulation rule 'flat' returned codes of "
                                              r"shape \(7,\)"):
        sim.advance(sim.initial_state())

    class Granulating(ShearOnly):
        name = "granulating"

        def regulate(self, stimuli):
            g = stimuli["octahedral_shear_strain"]
            return RuleResult(codes=np.zeros(g.shape, dtype=CODE_DTYPE))  # not differentiated

    sim = HealingSimulation(coarse(), rule=Granulating())
    with pytest.raises(SimulationError, match=r"day 0: regulation rule 'granulating': .*"
                                              r"differentiated tissue codes"):
        sim.advance(sim.initial_state())


def test_registries_name_the_allowed_values():
    assert tuple(rg.THEORIES) == ("prendergast", "claes-heigele", "carter", "deviatoric")
    assert tuple(cm.CELL_MODELS) == ("diffusion", "proliferation", "lineages")
    with pytest.raises(ValueError, match=r"unknown regulation theory 'wolff'; allowed: prendergast, "
                                         r"claes-heigele, carter, deviatoric or python:"):
        rg.make_rule("wolff")
    with pytest.raises(ConfigError, match=r"regulation\.theory = 'wolff': not one of prendergast, "
                                          r"claes-heigele, carter, deviatoric, or python:"):
        load_config(overrides=["regulation.theory=wolff"])
    with pytest.raises(ConfigError, match=r"cells\.model = 'agents': not one of diffusion"):
        load_config(overrides=["cells.model=agents"])
    # every theory has its parameter section, and the rule reads it
    D = Config.default()
    for theory in rg.THEORIES:
        assert hasattr(D.regulation, rg.theory_section(theory))
    c = load_config(overrides=["regulation.prendergast.a=0.05", "regulation.prendergast.b=2"])
    rule = rg.rule_from_config(c.regulation)
    assert isinstance(rule, rg.PrendergastRule)
    assert (rule.params.a, rule.params.b_um_per_s) == (0.05, 2.0)
    assert rg.make_rule("prendergast").params == rg.DEFAULT_PARAMS
    assert set(rule.stimuli) <= set(UNITS)


def test_prendergast_rule_is_the_band_function():
    rng = np.random.default_rng(3)
    gamma, v = rng.random((4, 5)) * 0.2, rng.random((4, 5)) * 10
    out = rg.PrendergastRule().regulate({"octahedral_shear_strain": gamma, "fluid_velocity_um_s": v})
    np.testing.assert_array_equal(out.codes, rg.regulate(gamma, v))
    np.testing.assert_array_equal(out.fields["stimulus"], rg.stimulus(gamma, v))


def test_diffusion_coefficient_single_source():
    D = Config.default()
    for origin in cm.ORIGINS:
        c = D.replace(**{"model.origin": origin})
        assert c.diffusion_coefficient() == cm.diffusion_coefficient(origin)
    assert cm.diffusion_coefficient("instant", 1.5) == 0.0  # nothing spreads
    with pytest.raises(ValueError, match="origin='bone'"):
        cm.diffusion_coefficient("bone")


@pytest.mark.parametrize("origin, diffusion, expect", [
    ("instant", 0.0, None), ("soft_tissue", 0.0, 2.37), ("all", 0.0, 0.34), ("marrow", 1.5, 1.5)])
def test_parameters_used(origin, diffusion, expect):
    sim = HealingSimulation(coarse(**{"model.origin": origin, "cells.diffusion": diffusion}))
    p = sim.parameters_used()
    assert p["origin"] == origin and p["cells"]["model"] == "diffusion"
    assert p["cells"].get("diffusion_mm2_per_day") == expect
    assert p["regulation"] == {"theory": "prendergast", "a": 0.0375, "b_um_per_s": 3.0,
                               "resorption_max": 0.01, "mature_bone_max": 0.267,
                               "immature_bone_max": 1.0, "cartilage_max": 3.0}


@pytest.mark.parametrize("origin, expect", [("instant", None), ("periosteum", 2.37)])
def test_summary_records_the_diffusion_coefficient_used(tmp_path, origin, expect):
    cfg = coarse(**{"model.origin": origin, "model.max_days": 1, "output.figures": False,
                    "output.vtk": False})
    run_to_folder(cfg, tmp_path / "run", quiet=True)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["origin"] == origin and s["regulation"]["theory"] == "prendergast"
    assert s["cells"].get("diffusion_mm2_per_day") == expect
    assert ("diffusion_mm2_per_day" in json.dumps(s)) == (expect is not None)
