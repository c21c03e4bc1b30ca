"""The history.csv row of a day: IFS, the tissue fractions and the stimuli of each
reported region (volume-weighted means, maxima), the probes, the mean cell fraction,
the solver iterations and the timings.

Columns (``R`` a region of :data:`REPORT_REGIONS`, ``T`` a tissue of
:data:`~tcallus.healing.materials.FRACTION_NAMES`, ``P`` a probe): ``day``, ``ifs``,
``R_T``, ``R_gamma_mean``, ``R_gamma_max``, ``R_velocity_mean_um_s``,
``R_velocity_max_um_s``, ``probe_P_gamma``, ``probe_P_velocity_um_s``
(``probe_P_stimulus`` when the rule gives a ``stimulus`` field), ``cells_mean``,
``solver_iterations``, ``newton_iterations``, ``seconds_fe``, ``seconds``; the loop
adds ``bridged`` (latched from the bridging day on) and ``bridged_external``,
``bridged_gap``, ``bridged_internal`` (that day's state of each route,
:func:`tcallus.healing.measures.bridging_routes`).
"""
from __future__ import annotations

import numpy as np

from . import geometry as geo
from .materials import FRACTION_NAMES, REGULATED_REGIONS

#: regions reported in the history (name -> region codes)
REPORT_REGIONS = {
    "gap": (geo.GAP,),
    "internal": (geo.INTERNAL_CALLUS,),
    "external": (geo.EXTERNAL_CALLUS,),
    "callus": REGULATED_REGIONS,
}


def history_row(geometry, volumes: np.ndarray, *, day: int, ifs: float, fractions: dict,
                stimuli, rule_fields: dict, f: np.ndarray, result, seconds: float,
                seconds_fe: float) -> dict:
    """The row of ``day`` (module docstring) on the callus model ``geometry`` with the
    element ``volumes``: tissue ``fractions`` and ``stimuli`` by name, the rule's
    diagnostic ``rule_fields``, the cell fraction ``f``, the mechanics' ``result``
    (its iteration counts) and the day's wall times (``seconds_fe``: up to the
    mechanics)."""
    row = {"day": day, "ifs": ifs}
    gamma, vel = stimuli["octahedral_shear_strain"], stimuli["fluid_velocity_um_s"]
    S = rule_fields.get("stimulus")
    V = volumes
    region = geometry.region
    for rname, codes in REPORT_REGIONS.items():
        m = np.isin(region, codes)
        w = V[m] / V[m].sum()
        for t in FRACTION_NAMES:
            row[f"{rname}_{t}"] = float(np.sum(fractions[t][m] * w))
        row[f"{rname}_gamma_mean"] = float(np.sum(gamma[m] * w))
        row[f"{rname}_gamma_max"] = float(gamma[m].max())
        row[f"{rname}_velocity_mean_um_s"] = float(np.sum(vel[m] * w))
        row[f"{rname}_velocity_max_um_s"] = float(vel[m].max())
    for pname, e in geometry.probes.items():
        row[f"probe_{pname}_gamma"] = float(gamma.ravel()[e])
        row[f"probe_{pname}_velocity_um_s"] = float(vel.ravel()[e])
        if S is not None:
            row[f"probe_{pname}_stimulus"] = float(S.ravel()[e])
    dom = geometry.cell_domain  # mean cell fraction n/n_max where cells live
    row["cells_mean"] = float(np.sum(f[dom] * V[dom]) / V[dom].sum())
    row["solver_iterations"] = int(np.sum(result.iterations))
    row["newton_iterations"] = int(np.sum(result.newton_iterations))
    row["seconds_fe"] = seconds_fe
    row["seconds"] = seconds
    return row


def region_fractions(row: dict) -> np.ndarray:
    """The region tissue fractions of a row, one vector (what the equilibrium test
    compares day to day)."""
    return np.array([row[f"{r}_{t}"] for r in REPORT_REGIONS for t in FRACTION_NAMES])
