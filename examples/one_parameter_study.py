"""Run the healing model once per value of one config key (shared by the study examples).

``study(key, values, out, label, overrides)`` returns {value: summary dict};
each case is a full run folder ``out/<label><value>``.
"""
from __future__ import annotations

from pathlib import Path

from tcallus import runtime
from tcallus.config import Config
from tcallus.io.run_folder import run_to_folder


def study(key: str, values, out, label: str, unit: str, overrides: dict | None = None) -> dict:
    runtime.init("cpu")
    results = {}
    for v in values:
        cfg = Config.default().replace(**{"model.origin": "soft_tissue", key: v, **(overrides or {})})
        oc = run_to_folder(cfg, Path(out) / f"{label}_{v:g}{unit}", quiet=True, label=f"{label} {v:g} {unit}")
        results[v] = oc.summary
    return results


def report(results: dict, name: str, unit: str) -> None:
    for v, s in results.items():
        print(f"{name} {v:g} {unit}: initial IFS {s['ifs_initial']:.3f}, IFS < 0.01 on day "
              f"{s['day_ifs_below_0.01']}, bridged on day {s['bridging_day']}")
