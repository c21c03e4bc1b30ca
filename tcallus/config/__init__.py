"""Run configuration: frozen, documented, validated sections loaded from TOML.

Every parameter of a run is a field of one section dataclass, declared with
:func:`param` next to the physics it configures (the theory, the cell model,
the solver...): default, doc string, unit and allowed range or values live in
the field's ``metadata`` and nowhere else. A :class:`Config` holds one
instance of each section (``config.model.max_days``,
``config.tissues.cartilage.E``).

The package:

* :mod:`~tcallus.config.schema`: :func:`param`, the :class:`Section` base,
  value checking and the error texts (:class:`ConfigError`, naming the key,
  the value, the allowed range and the unit). Physics modules import this
  and :mod:`~tcallus.config.registry` only.
* :mod:`~tcallus.config.registry`: :func:`register_section`, the order of the
  sections (a new theory or cell model registers its section in its own
  module, without editing this package).
* :mod:`~tcallus.config.root`: :class:`Config`, assembled from the registered
  sections; :mod:`~tcallus.config.tree`: its keys and methods
  (``replace``, ``items``, ``to_toml``, ``hash``...).
* :mod:`~tcallus.config.loading`: :func:`load_config` (defaults -> preset ->
  TOML file -> ``--set``), :data:`PRESETS`, :func:`load_run_config` (a run
  folder's config.toml, renamed keys migrated).
* :mod:`~tcallus.config.hashing`: :meth:`Config.hash` (the keys that differ
  from the defaults plus a format version, so a key added later changes no
  hash).
* :mod:`~tcallus.config.toml_doc`: :func:`config_to_commented_toml`
  (``tcallus config --show``).

Units follow the physics modules: mm, N, MPa, s for the mechanics, days for
healing time, mm^2/day for cell diffusion, m^4/(N s) (SI, as in the paper's
Table 1) for permeability and um/s for the fluid-velocity normaliser.

The names below are loaded on first use (PEP 562), so that a physics module
may import :mod:`tcallus.config.schema` while :mod:`tcallus.config.root`
imports the physics modules.
"""
from __future__ import annotations

import importlib

#: public name -> the module of this package that defines it
_EXPORTS = {
    "ConfigError": "schema", "param": "schema", "Section": "schema", "ParamInfo": "toml_doc",
    "register_section": "registry",
    "Config": "root", "section_class": "root",
    "MOVED_KEYS": "tree", "RENAMED_KEYS": "tree",
    "HASH_FORMAT": "hashing",
    "PRESETS": "loading", "PRESET_HELP": "loading", "apply_preset": "loading",
    "load_config": "loading", "load_run_config": "loading", "parse_override": "loading",
    "parse_overrides": "loading", "tomllib": "loading",
    "config_to_commented_toml": "toml_doc", "iter_params": "toml_doc",
}

#: the section classes, by the names tcallus.config exported before it was a package
_SECTION_NAMES = {
    "ModelConfig": "model", "GeometryConfig": "geometry", "LoadingConfig": "loading",
    "CellsConfig": "cells", "ProliferationConfig": "cells.proliferation",
    "GrowthFactorConfig": "cells.growth_factor", "LineagesConfig": "cells.lineages",
    "RegulationConfig": "regulation", "PrendergastConfig": "regulation.prendergast",
    "ClaesHeigeleConfig": "regulation.claes_heigele", "CarterConfig": "regulation.carter",
    "DeviatoricConfig": "regulation.deviatoric", "TissueParams": "tissues.granulation",
    "TissuesConfig": "tissues", "SolverConfig": "solver", "MechanicsConfig": "mechanics",
    "EquilibriumConfig": "equilibrium", "OutputConfig": "output", "RuntimeConfig": "runtime",
}

__all__ = sorted([*_EXPORTS, *_SECTION_NAMES, "ORIGINS", "PAPER_DIFFUSION_SINGLE",
                  "PAPER_DIFFUSION_ALL"])


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    if name in _SECTION_NAMES:
        return importlib.import_module(f"{__name__}.root").section_class(_SECTION_NAMES[name])
    if name in ("ORIGINS", "PAPER_DIFFUSION_SINGLE", "PAPER_DIFFUSION_ALL"):
        return getattr(importlib.import_module("tcallus.healing.cells"), name)
    if name in ("_FIELDS", "_DEFAULTS", "_SECTION_KEYS"):  # the key tables (tests read them)
        root = importlib.import_module(f"{__name__}.root")
        table = importlib.import_module(f"{__name__}.tree").key_table(root.Config)
        return {"_FIELDS": table.fields, "_DEFAULTS": table.defaults,
                "_SECTION_KEYS": table.section_keys}[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return __all__
