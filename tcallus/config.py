"""Run configuration: frozen, documented, validated dataclasses loaded from TOML.

Every parameter of a run is a field of one section dataclass below, declared
with :func:`param`: default, doc string, unit and allowed range or values live
in the field's ``metadata`` and nowhere else. A :class:`Config` holds one
instance of each section (``config.model.max_days``, ``config.tissues.cartilage.E``).

Sources, later ones winning::

    defaults  ->  preset (PRESETS)  ->  TOML file  ->  --set section.key=value

:func:`load_config` reads a TOML file that may set any subset of the keys (an
unknown section or key is an error that names the full key and suggests the
nearest known one) and applies ``--set`` strings. Each value is type-checked
(ints are accepted for floats, bools never for numbers) and range-checked on
construction, so an invalid :class:`Config` cannot exist. Errors are
:class:`ConfigError` (a ``ValueError``) naming the key, the given value, the
allowed range or values and the unit, e.g.::

    regulation.prendergast.a = -1: must be > 0 (octahedral shear strain, dimensionless)

Keys that moved are errors that name the new key (:data:`MOVED_KEYS`), e.g.
``regulation.a`` (before the regulation-rule sections) is now
``regulation.prendergast.a``.

Cross-field checks run in each section's ``__post_init__``: the Prendergast
thresholds must decrease, the geometry must build a
:class:`~tcallus.healing.geometry.CallusDimensions`.

Output: :meth:`Config.to_toml` (plain TOML, written into each run folder),
:func:`config_to_commented_toml` (every key with its doc, unit, range and
default, for ``tcallus config --show``; it parses back to the same Config) and
:meth:`Config.hash` (sha256 of the canonical dict, for resume checks).

Units follow the physics modules: mm, N, MPa, s for the mechanics, days for
healing time, mm^2/day for cell diffusion, m^4/(N s) (SI, as in the paper's
Table 1) for permeability and um/s for the fluid-velocity normaliser.
"""
from __future__ import annotations

import dataclasses
import datetime
import difflib
import hashlib
import inspect
import json
import math
import numbers
import os
import textwrap
from dataclasses import dataclass, field, fields
from typing import Any, Iterable, Iterator, Mapping, NamedTuple

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib

import tomli_w

from tcallus.errors import InputError
from tcallus.healing import cells as _cells
from tcallus.healing import geometry as _geometry
from tcallus.healing import regulation as _regulation
from tcallus.healing import tissues as _tissues
from tcallus.healing.theories import base as _theory_base
from tcallus.healing.theories import carter as _carter
from tcallus.healing.theories import claes_heigele as _ch
from tcallus.healing.theories import deviatoric as _deviatoric
from tcallus.healing.theories import user as _user_rule
from tcallus.healing.cells import ORIGINS, PAPER_DIFFUSION_ALL, PAPER_DIFFUSION_SINGLE

__all__ = [
    "ConfigError", "param", "Config", "ModelConfig", "GeometryConfig", "LoadingConfig",
    "CellsConfig", "RegulationConfig", "PrendergastConfig", "TissueParams", "TissuesConfig", "SolverConfig",
    "EquilibriumConfig", "OutputConfig", "RuntimeConfig", "ParamInfo", "ORIGINS",
    "PAPER_DIFFUSION_SINGLE", "PAPER_DIFFUSION_ALL", "PRESETS", "PRESET_HELP",
    "MOVED_KEYS", "load_config", "parse_override", "parse_overrides", "apply_preset",
    "config_to_commented_toml", "iter_params",
]


class ConfigError(InputError):
    """Invalid configuration: message names the key, the value and what is allowed."""


# ---------------------------------------------------------------------------
# parameter declaration
# ---------------------------------------------------------------------------
_KINDS = ("bool", "int", "float", "str", "list[int]", "list[float]", "list[str]")


def _infer_kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    raise TypeError(f"param: cannot infer the kind of {value!r}; pass kind=")


def param(default: Any, doc: str, unit: str | None = None, *, min: float | None = None,
          max: float | None = None, min_exclusive: bool = False, max_exclusive: bool = False,
          choices: Iterable[str] | None = None, kind: str | None = None,
          unique: bool = True, examples: Iterable[str] | None = None):
    """Declare one configuration parameter as a dataclass field.

    ``default`` : the default value (a list/tuple for list kinds; stored as a tuple).
    ``doc`` : what the parameter means (one or two sentences).
    ``unit`` : free text shown in messages and comments, e.g. ``"mm"`` or
    ``"stimulus S, dimensionless"``; None for bools and choice strings.
    ``min``, ``max`` (+ ``*_exclusive``) : numeric range (of each item for lists).
    ``choices`` : allowed strings (of each item for ``list[str]``).
    ``kind`` : one of ``bool, int, float, str, list[int], list[float], list[str]``;
    inferred from ``default`` if omitted (for lists from the first item).
    ``unique`` : list items must not repeat.
    ``examples`` : for an open-ended string (no ``choices``), valid values a test
    or a document may draw from (e.g. the built-in theories; a user's
    ``python:`` rule is valid too).
    """
    if isinstance(default, (list, tuple)):
        default = tuple(default)
        if kind is None:
            if not default:
                raise TypeError("param: empty list default needs kind=")
            kind = f"list[{_infer_kind(default[0])}]"
    elif kind is None:
        kind = _infer_kind(default)
    if kind not in _KINDS:
        raise TypeError(f"param: unknown kind {kind!r}")
    meta = {
        "doc": doc, "unit": unit, "kind": kind, "min": min, "max": max,
        "min_exclusive": min_exclusive, "max_exclusive": max_exclusive,
        "choices": tuple(choices) if choices is not None else None, "unique": unique,
        "examples": tuple(examples) if examples is not None else None,
    }
    return field(default=default, metadata=meta)


def _subsection(cls: type, doc: str, factory=None):
    """A field holding a nested section dataclass (``Config.model``, ``tissues.cartilage``)."""
    return field(default_factory=cls if factory is None else factory,
                 metadata={"section": cls, "doc": doc})


def _is_param(f: dataclasses.Field) -> bool:
    return "kind" in f.metadata


def _is_section(f: dataclasses.Field) -> bool:
    return bool(f.metadata.get("section"))


# ---------------------------------------------------------------------------
# formatting
# ---------------------------------------------------------------------------
def _num(x: float) -> str:
    return f"{x:.12g}"


def _show(v: Any) -> str:
    """A value as it appears in messages: strings quoted, TOML booleans."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return str(v)


def _toml_value(v: Any) -> str:
    """A value as TOML source text."""
    if isinstance(v, tuple):
        v = list(v)
    return tomli_w.dumps({"v": v})[len("v = "):].strip()


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta["min"], meta["max"]
    if lo is not None and hi is not None:
        a = "(" if meta["min_exclusive"] else "["
        b = ")" if meta["max_exclusive"] else "]"
        return f"in {a}{_num(lo)}, {_num(hi)}{b}"
    if lo is not None:
        return f"{'>' if meta['min_exclusive'] else '>='} {_num(lo)}"
    if hi is not None:
        return f"{'<' if meta['max_exclusive'] else '<='} {_num(hi)}"
    return ""


def _item_text(meta: Mapping[str, Any]) -> str:
    """Allowed values of a scalar (or of each list item), e.g. ``integer in [0, 5]``."""
    kind = meta["kind"]
    item = kind[5:-1] if kind.startswith("list[") else kind
    names = {"int": "integer", "float": "number", "bool": "true or false", "str": "string"}
    if meta["choices"] is not None:
        return "one of " + ", ".join(meta["choices"])
    if meta.get("examples"):
        return "string: " + ", ".join(meta["examples"]) + " or another form described above"
    rng = _range_text(meta)
    return names[item] + (" " + rng if rng else "")


def _allowed_text(meta: Mapping[str, Any]) -> str:
    """Human description of the allowed values, e.g. ``integer in [0, 5]``."""
    if meta["kind"].startswith("list["):
        return f"list of {'distinct ' if meta['unique'] else ''}items, each {_item_text(meta)}"
    return _item_text(meta)


def _suggest(word: str, candidates: Iterable[str], cutoff: float = 0.6) -> str:
    m = difflib.get_close_matches(word, list(candidates), n=1, cutoff=cutoff)
    return f" (did you mean {m[0]!r}?)" if m else ""


def _fail(key: str, given: Any, problem: str, meta: Mapping[str, Any],
          hint: str = "") -> ConfigError:
    unit = meta.get("unit")
    tail = f" ({unit})" if unit else ""
    return ConfigError(f"{key} = {_show(given)}: {problem}{tail}{hint}")


# ---------------------------------------------------------------------------
# value checking
# ---------------------------------------------------------------------------
def _check_scalar(key: str, given: Any, v: Any, kind: str, meta: Mapping[str, Any],
                  what: str = "") -> Any:
    """Type- and range-check one scalar; return it as a builtin of ``kind``.

    ``given`` is what the message shows (the whole list for list items);
    ``what`` prefixes the problem (``"item 'x': "``).
    """
    if kind in ("int", "float"):
        need = "an integer" if kind == "int" else "a number"
        if isinstance(v, bool):
            raise _fail(key, given, f"{what}must be {need}, not a boolean", meta)
        if not isinstance(v, numbers.Real):
            raise _fail(key, given, f"{what}must be {need}", meta)
        if kind == "int":
            if not isinstance(v, numbers.Integral):
                raise _fail(key, given, f"{what}must be an integer", meta)
            v = int(v)
        else:
            v = float(v)
            if not math.isfinite(v):
                raise _fail(key, given, f"{what}must be a finite number", meta)
        lo, hi = meta["min"], meta["max"]
        bad = (lo is not None and (v <= lo if meta["min_exclusive"] else v < lo)) or \
              (hi is not None and (v >= hi if meta["max_exclusive"] else v > hi))
        if bad:
            raise _fail(key, given, f"{what}must be {_range_text(meta)}", meta)
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise _fail(key, given, f"{what}must be true or false", meta)
        return v
    # str
    if not isinstance(v, str):
        raise _fail(key, given, f"{what}must be a string", meta)
    choices = meta["choices"]
    if choices is not None and v not in choices:
        raise _fail(key, given, f"{what}not one of {', '.join(choices)}", meta,
                    _suggest(v, choices))
    return v


def _coerce(key: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """Validate ``value`` for the parameter ``key``; return its canonical form.

    Canonical forms: builtin ``bool/int/float/str``; lists become tuples.
    """
    kind = meta["kind"]
    if not kind.startswith("list["):
        return _check_scalar(key, value, value, kind, meta)
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise _fail(key, value, f"must be a list, each item {_item_text(meta)}", meta)
    item_kind = kind[5:-1]
    out = []
    for x in value:
        out.append(_check_scalar(key, value, x, item_kind, meta, what=f"item {_show(x)}: "))
    if meta["unique"]:
        seen = set()
        for x in out:
            if x in seen:
                raise _fail(key, value, f"item {_show(x)} repeated", meta)
            seen.add(x)
    return tuple(out)


class _Section:
    """Mixin of every section dataclass: validates (and canonicalises) on construction.

    ``_prefix`` is the section's key prefix in messages. Subclasses may define
    ``_cross_check()`` for checks between their own fields.
    """

    _prefix = ""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if _is_param(f):
                object.__setattr__(self, f.name, _coerce(f"{self._prefix}.{f.name}", v, f.metadata))
            elif _is_section(f):
                expected = f.metadata["section"]
                if not isinstance(v, expected):
                    raise ConfigError(f"{self._prefix}.{f.name}: expected a {expected.__name__}, "
                                      f"got {type(v).__name__}")
        self._cross_check()

    def _cross_check(self) -> None:
        pass


def _section_doc(cls: type) -> str:
    return inspect.getdoc(cls) or ""


# ---------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------
_DIMS = _geometry.CallusDimensions()
_REG = _regulation.DEFAULT_PARAMS


@dataclass(frozen=True)
class ModelConfig(_Section):
    """Simulation scenario and discretisation."""

    _prefix = "model"

    origin: str = param(
        "all", "Origin of the progenitor cells (paper Fig. 5): the surrounding soft tissue, "
        "the cambial layer of the periosteum, the bone-marrow interface, all three, or "
        "'instant' (cells everywhere at day 0, n = n_max).", choices=ORIGINS)
    max_days: int = param(120, "Number of healing days to simulate; one iteration is one day.",
                          "days", min=1)
    level: int = param(0, "Refinement level: the near-field element size is "
                       "element_size / 2**level (each level ~4x the elements).",
                       "dimensionless", min=0, max=5)
    element_size: float = param(0.5, "Element size of the near-field grid at level 0.", "mm",
                                min=0.0, max=5.0, min_exclusive=True)
    far_field_factor: float = param(
        2.0, "Axial spacing beyond both callus ends, as a multiple of the near-field element "
        "size (1 = uniform grid).", "dimensionless", min=1.0)


@dataclass(frozen=True)
class GeometryConfig(_Section):
    """Quarter model of the fractured tibia (mm); see tcallus.healing.geometry.

    Defaults: the paper's human tibia (section 2.3); the callus and model
    lengths are read off Fig. 4.
    """

    _prefix = "geometry"

    cortex_outer_radius: float = param(
        _DIMS.cortex_outer_radius, "Periosteal radius r_co of the cortex (outer diameter 30 mm).",
        "mm", min=0.0, min_exclusive=True)
    cortex_inner_radius: float = param(
        _DIMS.cortex_inner_radius, "Endosteal radius r_ci of the cortex (inner diameter 18 mm).",
        "mm", min=0.0, min_exclusive=True)
    gap: float = param(_DIMS.gap, "Full fracture gap; the quarter model holds gap/2 above the "
                       "fracture plane z = 0.", "mm", min=0.0, min_exclusive=True)
    callus_outer_radius: float = param(_DIMS.callus_outer_radius,
                                       "External callus radius R_c at the fracture plane "
                                       "(48 mm diameter); must exceed cortex_outer_radius.",
                                       "mm", min=0.0, min_exclusive=True)
    external_callus_half_length: float = param(
        _DIMS.external_callus_half_length, "Axial extent L_ext of the external callus along the "
        "periosteum from z = 0; in (gap/2, model_half_length].", "mm", min=0.0, min_exclusive=True)
    internal_callus_half_length: float = param(
        _DIMS.internal_callus_half_length, "Axial extent L_int of the internal callus in the "
        "medullary canal from z = 0 (marrow beyond); in (gap/2, model_half_length).", "mm",
        min=0.0, min_exclusive=True)
    model_half_length: float = param(_DIMS.model_half_length,
                                     "Axial extent L of the model; the cortical shaft is loaded "
                                     "at z = L.", "mm", min=0.0, min_exclusive=True)
    callus_profile: str = param(_DIMS.callus_profile,
                                "Shape of the outer callus surface R(z): a quarter ellipse or a "
                                "straight taper.", choices=_geometry.CALLUS_PROFILES)
    drained_faces: tuple[str, ...] = param(
        _geometry.DEFAULT_DRAINED, "Boundary faces held at zero pore pressure (p = 0); all "
        "others are impermeable.", choices=_geometry.DRAINABLE_FACES, kind="list[str]")

    def dims_dict(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~tcallus.healing.geometry.CallusDimensions`."""
        return {f.name: getattr(self, f.name) for f in fields(_geometry.CallusDimensions)}

    def dimensions(self) -> _geometry.CallusDimensions:
        """The validated :class:`~tcallus.healing.geometry.CallusDimensions`."""
        try:
            return _geometry.CallusDimensions(**self.dims_dict())
        except ValueError as e:
            raise ConfigError(str(e)) from None

    def _cross_check(self) -> None:
        self.dimensions()


@dataclass(frozen=True)
class LoadingConfig(_Section):
    """Axial compressive load on the cortical shaft (paper: 500 N ramped over 0.5 s)."""

    _prefix = "loading"

    peak_force: float = param(500.0, "Total axial compressive force on the cortical shaft end "
                              "(full ring, not the quarter model).", "N", min=0.0,
                              min_exclusive=True)
    ramp_time: float = param(0.5, "Duration of the linear load ramp; stimuli are evaluated at "
                             "the peak load.", "s", min=0.0, min_exclusive=True)
    ramp_steps: int = param(10, "Number of backward-Euler time steps of the ramp.",
                            "dimensionless", min=1, max=1000)
    load_mode: str = param("traction", "How the load is applied to the cortex end: uniform "
                           "axial traction, or a rigid platen (uniform displacement).",
                           choices=("traction", "rigid"))


@dataclass(frozen=True)
class ProliferationConfig(_Section):
    """Mitosis and death of the cells (paper eq. 4, cells.model = "proliferation").

    dn/dt = D lap n + s(c) n (1 - n/n_max) - k n, s(c) = basal_rate + mitosis_rate
    c / (half_saturation + c): logistic mitosis (saturating at n_max) driven by
    the growth factor c of [cells.growth_factor]. The paper's eq. 4 (after
    Sherratt et al. 1992) leaves the form of s(c) open; the logistic saturation
    and the Michaelis-Menten dependence are this code's choice. Rates: Isaksson
    et al. 2008 (MSC proliferation 0.6/day; read in public code citing the
    paper, not in the paper itself). s = k = 0 is the diffusion model.
    """

    _prefix = "cells.proliferation"

    mitosis_rate: float = param(0.6, "Growth-factor-driven mitosis rate s_1 (per cell, at "
                                "c >> half_saturation); Isaksson et al. 2008 MSC proliferation "
                                "0.6/day (unconfirmed in the paper).", "1/day", min=0.0, max=10.0)
    basal_rate: float = param(0.0, "Mitosis rate s_0 without growth factor.", "1/day",
                              min=0.0, max=10.0)
    half_saturation: float = param(0.1, "Growth factor c at which the driven mitosis is half "
                                   "its maximum (Bailon-Plaza & van der Meulen 2001 use K = 0.1 "
                                   "in their dimensionless units; unconfirmed).",
                                   "growth factor, in units of its reference concentration",
                                   min=1e-6, max=1e3)
    death_rate: float = param(0.05, "Death or removal rate k of the cells (Isaksson et al. 2008: "
                              "fibroblast apoptosis 0.05/day; unconfirmed).", "1/day",
                              min=0.0, max=10.0)


@dataclass(frozen=True)
class GrowthFactorConfig(_Section):
    """Mitosis-inducing growth factor c (cells.model = "proliferation").

    dc/dt = D_c lap c - decay c + production n/n_max, no flux into cortex or void,
    c = initial in the callus (the fracture haematoma) on day 0, 0 elsewhere.
    c is in units of a reference concentration (the haematoma's, by default 1).
    Values: orders of magnitude only; Bailon-Plaza & van der Meulen 2001 give
    dimensionless ones (diffusion 0.005, decay 100, production 50-500) whose
    scales were not confirmed here.
    """

    _prefix = "cells.growth_factor"

    diffusion: float = param(0.5, "Diffusion coefficient D_c of the growth factor (a protein "
                             "of ~30 kDa in tissue: ~1e-7 cm^2/s ~ 1 mm^2/day; assumed).",
                             "mm^2/day", min=0.0, max=100.0)
    decay: float = param(0.5, "Decay rate of the growth factor (half-life ~1.4 days; assumed).",
                         "1/day", min=0.0, max=100.0)
    production: float = param(0.5, "Production by the cells, per n_max of cell density "
                              "(assumed: steady state c = production/decay = 1 with cells "
                              "everywhere).", "reference concentration/day", min=0.0, max=100.0)
    initial: float = param(1.0, "Growth factor released by the fracture haematoma: c in the "
                           "callus on day 0.", "reference concentration", min=0.0, max=1e3)


@dataclass(frozen=True)
class LineagesConfig(_Section):
    """Lineage-specific cells (cells.model = "lineages"; Isaksson et al. 2008, Checa &
    Prendergast 2009).

    MSCs diffuse from the origin (coefficient of cells.diffusion), proliferate,
    die, and differentiate at differentiation_rate into the lineage of the
    regulation rule's tissue of the previous day (fibrous -> fibroblasts,
    cartilage -> chondrocytes, immature or mature bone -> osteoblasts,
    resorption -> none); differentiated cells proliferate and die, and do not
    move; where the rule names another lineage they die faster (mismatch_apoptosis).
    Mitosis is logistic in the total density (all four share n_max).
    Rates: Isaksson et al. 2008 as read in public code citing the paper
    (unconfirmed in the paper); the MSC apoptosis rate is assumed.
    """

    _prefix = "cells.lineages"

    msc_proliferation: float = param(0.6, "MSC mitosis rate (Isaksson et al. 2008).", "1/day",
                                     min=0.0, max=10.0)
    msc_apoptosis: float = param(0.05, "MSC death rate (assumed as the fibroblasts').", "1/day",
                                 min=0.0, max=10.0)
    differentiation_rate: float = param(0.3, "Share of the MSCs differentiating per day where "
                                        "the rule names a lineage (Checa & Prendergast 2009 "
                                        "lattice model: 30 % a day; unconfirmed).", "1/day",
                                        min=0.0, max=10.0)
    fibroblast_proliferation: float = param(0.55, "Fibroblast mitosis rate (Isaksson et al. "
                                            "2008).", "1/day", min=0.0, max=10.0)
    fibroblast_apoptosis: float = param(0.05, "Fibroblast death rate (Isaksson et al. 2008).",
                                        "1/day", min=0.0, max=10.0)
    chondrocyte_proliferation: float = param(0.2, "Chondrocyte mitosis rate (Isaksson et al. "
                                             "2008).", "1/day", min=0.0, max=10.0)
    chondrocyte_apoptosis: float = param(0.1, "Chondrocyte death rate (Isaksson et al. 2008).",
                                         "1/day", min=0.0, max=10.0)
    osteoblast_proliferation: float = param(0.3, "Osteoblast mitosis rate (Isaksson et al. "
                                            "2008).", "1/day", min=0.0, max=10.0)
    osteoblast_apoptosis: float = param(0.16, "Osteoblast death rate (Isaksson et al. 2008).",
                                        "1/day", min=0.0, max=10.0)
    mismatch_apoptosis: float = param(
        0.3, "Extra death rate of a differentiated lineage where the rule's tissue of the "
        "previous day belongs to another lineage (cells outside their mechanical niche; "
        "Isaksson et al. 2008 regulate apoptosis by the stimulus, their functions were not "
        "read: the value is assumed, equal to differentiation_rate; 0 = the rates alone).",
        "1/day", min=0.0, max=10.0)


@dataclass(frozen=True)
class CellsConfig(_Section):
    """Progenitor cells: the cell model and its parameters (paper eq. 3; eq. 4 and the
    lineages in the sub-sections)."""

    _prefix = "cells"

    model: str = param("diffusion", "Cell model (tcallus.healing.cells): diffusion = the paper's "
                       "spreading by diffusion from the origin (eq. 3); proliferation = eq. 4 "
                       "(mitosis driven by a growth factor, death); lineages = MSCs, "
                       "fibroblasts, chondrocytes and osteoblasts (Isaksson et al. 2008).",
                       choices=tuple(_cells.CELL_MODELS))
    moving_origin: bool = param(False, "Let the soft-tissue cell origin follow the callus as it "
                                "resorbs: each day the source is the layer of non-resorbed "
                                "callus elements facing the surrounding soft tissue (void, or "
                                "resorbed callus connected to it); docs/model.md. Periosteal "
                                "and marrow origins stay fixed.")
    reaction_step: float = param(0.1, "Largest (per-cell rate x substep) of the reaction terms "
                                 "(proliferation, lineages): bounds the splitting error and keeps "
                                 "the lineage densities positive.", "dimensionless", min=0.001,
                                 max=0.5)
    diffusion: float = param(0.0, "Cell diffusion coefficient D; 0 selects the paper's value "
                             f"for the origin ({PAPER_DIFFUSION_SINGLE} for a single origin, "
                             f"{PAPER_DIFFUSION_ALL} for 'all'); unused for 'instant'.",
                             "mm^2/day", min=0.0)
    n_max: float = param(1.0, "Maximum cell density (the source value); densities are "
                         "normalised by it.", "cells, normalised", min=0.0, min_exclusive=True)
    proliferation: ProliferationConfig = _subsection(ProliferationConfig,
                                                     _section_doc(ProliferationConfig))
    growth_factor: GrowthFactorConfig = _subsection(GrowthFactorConfig,
                                                   _section_doc(GrowthFactorConfig))
    lineages: LineagesConfig = _subsection(LineagesConfig, _section_doc(LineagesConfig))


@dataclass(frozen=True)
class PrendergastConfig(_Section):
    """Prendergast et al. (1997) rule S = gamma/a + v/b, limits of Huiskes et al. (1997).

    Bands: S > fibrous_above fibrous tissue, > cartilage_above cartilage,
    > immature_bone_above immature bone, > mature_bone_above mature bone,
    otherwise resorption.
    """

    _prefix = "regulation.prendergast"

    a: float = param(_REG.a, "Normaliser of the maximum octahedral shear strain gamma.",
                     "octahedral shear strain, dimensionless", min=0.0, min_exclusive=True)
    b: float = param(_REG.b_um_per_s, "Normaliser of the interstitial fluid velocity v.", "um/s",
                     min=0.0, min_exclusive=True)
    fibrous_above: float = param(_REG.cartilage_max, "S above this: fibrous tissue.",
                                 "stimulus S, dimensionless", min=0.0, min_exclusive=True)
    cartilage_above: float = param(_REG.immature_bone_max,
                                   "S above this (up to fibrous_above): cartilage.",
                                   "stimulus S, dimensionless", min=0.0, min_exclusive=True)
    immature_bone_above: float = param(_REG.mature_bone_max,
                                       "S above this (up to cartilage_above): immature bone.",
                                       "stimulus S, dimensionless", min=0.0, min_exclusive=True)
    mature_bone_above: float = param(_REG.resorption_max,
                                     "S above this (up to immature_bone_above): mature bone; "
                                     "at or below: resorption.",
                                     "stimulus S, dimensionless", min=0.0, min_exclusive=True)

    _ORDER = ("fibrous_above", "cartilage_above", "immature_bone_above", "mature_bone_above")

    def _cross_check(self) -> None:
        order = self._ORDER
        for hi_name, lo_name in zip(order[:-1], order[1:]):
            hi, lo = getattr(self, hi_name), getattr(self, lo_name)
            if not lo < hi:
                raise ConfigError(
                    f"{self._prefix}.{lo_name} = {_show(lo)}: must be < {self._prefix}.{hi_name} "
                    f"= {_show(hi)} (thresholds must decrease: {' > '.join(order)}; "
                    "stimulus S, dimensionless)")

    def thresholds(self) -> tuple[float, float, float, float]:
        """(fibrous_above, cartilage_above, immature_bone_above, mature_bone_above)."""
        return tuple(getattr(self, k) for k in self._ORDER)

    def params(self) -> _regulation.RegulationParams:
        """The equivalent :class:`~tcallus.healing.regulation.RegulationParams`."""
        return _regulation.RegulationParams(
            a=self.a, b_um_per_s=self.b, resorption_max=self.mature_bone_above,
            mature_bone_max=self.immature_bone_above, immature_bone_max=self.cartilage_above,
            cartilage_max=self.fibrous_above)


_CH = _ch.DEFAULT_PARAMS
_CA = _carter.DEFAULT_PARAMS
_DV = _deviatoric.DEFAULT_PARAMS
_PRESSURE_DOC = ("Compressive pressure p_c (MPa, positive in compression): total = -sigma_h of "
                 "the total (solid + fluid) stress, pore = the pore pressure.")


@dataclass(frozen=True)
class ClaesHeigeleConfig(_Section):
    """Claes & Heigele (1999): principal strain of largest magnitude and hydrostatic pressure.

    Bone (intramembranous) where |eps| <= bone_strain_max and |p_c| <=
    pressure_limit; cartilage (endochondral) where |eps| <= cartilage_strain_max
    and p_c > pressure_limit (compression); otherwise fibrous (connective
    tissue or fibrocartilage). p_c is positive in compression.
    """

    _prefix = "regulation.claes_heigele"

    bone_strain_max: float = param(_CH.bone_strain_max, "Largest principal strain magnitude of "
                                   "the intramembranous-bone band.", "strain, dimensionless",
                                   min=0.0, max=1.0, min_exclusive=True)
    cartilage_strain_max: float = param(_CH.cartilage_strain_max, "Largest principal strain "
                                        "magnitude of the endochondral (cartilage) band.",
                                        "strain, dimensionless", min=0.0, max=1.0,
                                        min_exclusive=True)
    pressure_limit: float = param(_CH.pressure_limit, "Pressure limit: |p_c| at or below it "
                                  "allows bone, compressive p_c above it gives cartilage.", "MPa",
                                  min=0.0, max=100.0, min_exclusive=True)
    pressure: str = param(_CH.pressure, _PRESSURE_DOC, choices=_theory_base.PRESSURE_DEFINITIONS)
    bone_tissue: str = param(_CH.bone_tissue, "Tissue of the bone band (the rule has one).",
                             choices=tuple(_theory_base.BONE_TISSUES))
    strain: str = param(_CH.strain, "Which principal strain is the rule's 'local strain' "
                        "(its magnitude): max_abs_principal = max(|e1|, |e3|), min_principal "
                        "= e3 (as the Checa-lineage lattice models).", choices=tuple(_ch.STRAINS))

    def _cross_check(self) -> None:
        if not self.bone_strain_max < self.cartilage_strain_max:
            raise ConfigError(
                f"{self._prefix}.bone_strain_max = {_show(self.bone_strain_max)}: must be < "
                f"{self._prefix}.cartilage_strain_max = {_show(self.cartilage_strain_max)} "
                "(strain, dimensionless)")

    def params(self) -> "_ch.ClaesHeigeleParams":
        return _ch.ClaesHeigeleParams(**{f.name: getattr(self, f.name) for f in fields(self)})


@dataclass(frozen=True)
class CarterConfig(_Section):
    """Carter et al. (1998) as used by Isaksson et al. (2006): hydrostatic stress and
    maximum principal strain.

    Cartilage where p_c > pressure_limit (compression); otherwise fibrous where
    eps_1 > tensile_strain_limit, bone where not. p_c is positive in compression.
    """

    _prefix = "regulation.carter"

    pressure_limit: float = param(_CA.pressure_limit, "Compressive pressure above which "
                                  "cartilage forms.", "MPa", min=0.0, max=100.0,
                                  min_exclusive=True)
    tensile_strain_limit: float = param(_CA.tensile_strain_limit, "Maximum principal strain "
                                        "above which fibrous tissue forms (below the pressure "
                                        "limit).", "strain, dimensionless", min=0.0, max=1.0,
                                        min_exclusive=True)
    pressure: str = param(_CA.pressure, _PRESSURE_DOC, choices=_theory_base.PRESSURE_DEFINITIONS)
    bone_tissue: str = param(_CA.bone_tissue, "Tissue of the bone band (the rule has one).",
                             choices=tuple(_theory_base.BONE_TISSUES))

    def params(self) -> "_carter.CarterParams":
        return _carter.CarterParams(**{f.name: getattr(self, f.name) for f in fields(self)})


@dataclass(frozen=True)
class DeviatoricConfig(_Section):
    """Octahedral shear strain alone (Isaksson et al. 2006); defaults: Prendergast's
    bands times a = 0.0375 (the paper's own limits were not retrieved).

    Bands (upper limits inclusive): gamma > cartilage_max fibrous, >
    immature_bone_max cartilage, > mature_bone_max immature bone, >
    resorption_max mature bone, otherwise resorption.
    """

    _prefix = "regulation.deviatoric"

    resorption_max: float = param(_DV.resorption_max, "Octahedral shear strain at or below "
                                  "which bone resorbs (0.01 x 0.0375).",
                                  "octahedral shear strain, dimensionless", min=0.0, max=1.0,
                                  min_exclusive=True)
    mature_bone_max: float = param(_DV.mature_bone_max, "Upper limit of mature bone "
                                   "(0.267 x 0.0375).", "octahedral shear strain, dimensionless",
                                   min=0.0, max=1.0, min_exclusive=True)
    immature_bone_max: float = param(_DV.immature_bone_max, "Upper limit of immature bone "
                                     "(1 x 0.0375).", "octahedral shear strain, dimensionless",
                                     min=0.0, max=1.0, min_exclusive=True)
    cartilage_max: float = param(_DV.cartilage_max, "Upper limit of cartilage (3 x 0.0375); "
                                 "above: fibrous.", "octahedral shear strain, dimensionless",
                                 min=0.0, max=1.0, min_exclusive=True)

    _ORDER = ("resorption_max", "mature_bone_max", "immature_bone_max", "cartilage_max")

    def _cross_check(self) -> None:
        order = self._ORDER
        for lo_name, hi_name in zip(order[:-1], order[1:]):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            if not lo < hi:
                raise ConfigError(
                    f"{self._prefix}.{hi_name} = {_show(hi)}: must be > {self._prefix}.{lo_name} "
                    f"= {_show(lo)} (limits must increase: {' < '.join(order)}; octahedral "
                    "shear strain, dimensionless)")

    def params(self) -> "_deviatoric.DeviatoricParams":
        return _deviatoric.DeviatoricParams(**{k: getattr(self, k) for k in self._ORDER})


@dataclass(frozen=True)
class RegulationConfig(_Section):
    """Mechano-regulation: the rule (theory) and the tissue-property update.

    Each theory's parameters are in its own section [regulation.<theory>].
    """

    _prefix = "regulation"

    theory: str = param("prendergast", "Mechano-regulation rule (tcallus.healing.regulation): "
                        "prendergast = S = gamma/a + v/b of Prendergast et al. 1997, as in the "
                        "paper; claes-heigele = principal strain and hydrostatic pressure (Claes "
                        "& Heigele 1999); carter = hydrostatic stress and maximum principal "
                        "strain (Carter et al. 1998, as in Isaksson et al. 2006); deviatoric = "
                        "octahedral shear strain alone (Isaksson et al. 2006); or a user's "
                        "function, python:MODULE:FUNCTION or python:/path/file.py:FUNCTION, or "
                        "an installed entry point entry:NAME (group tcallus.regulation; "
                        "tcallus.healing.theories.user). Each built-in theory's parameters are "
                        "in [regulation.<theory>] (claes-heigele: [regulation.claes_heigele]).",
                        examples=tuple(_regulation.THEORIES))
    smoothing_days: int = param(10, "Temporal smoothing window: the differentiated-tissue "
                                "properties are averaged over this many past days.", "days",
                                min=1)
    permeability_mixing: str = param("linear", "Rule of mixtures for the permeability between "
                                     "granulation and differentiated tissue: linear (paper eq. 2)"
                                     " or log-linear.", choices=_regulation.PERM_MIXING)
    velocity: str = param("interstitial", "Fluid velocity in the stimulus: interstitial "
                          "(Darcy flux / porosity) or the Darcy flux itself.",
                          choices=("interstitial", "darcy"))
    resorbed_tissue: str = param("granulation", "Tissue whose properties a resorbed element "
                                 "takes for that day.", choices=("granulation", "marrow"))
    prendergast: PrendergastConfig = _subsection(PrendergastConfig,
                                                 _section_doc(PrendergastConfig))
    claes_heigele: ClaesHeigeleConfig = _subsection(ClaesHeigeleConfig,
                                                    _section_doc(ClaesHeigeleConfig))
    carter: CarterConfig = _subsection(CarterConfig, _section_doc(CarterConfig))
    deviatoric: DeviatoricConfig = _subsection(DeviatoricConfig, _section_doc(DeviatoricConfig))

    def _cross_check(self) -> None:
        t = self.theory
        if _user_rule.is_user_spec(t):
            try:  # resolve now: a missing file, module or function is bad input, before day 0
                _user_rule.load_function(t)
            except _user_rule.RuleSpecError as exc:
                raise ConfigError(f"{self._prefix}.theory = {_show(t)}: {exc}") from None
        elif t not in _regulation.THEORIES:
            raise ConfigError(f"{self._prefix}.theory = {_show(t)}: not one of "
                              f"{', '.join(_regulation.THEORIES)}, or {_user_rule.FORMS}"
                              f"{_suggest(t, _regulation.THEORIES)}")


#: keys that moved -> their new names (an old key is an error naming the new one)
MOVED_KEYS: dict[str, str] = {
    f"regulation.{k}": f"regulation.prendergast.{k}"
    for k in ("a", "b", "fibrous_above", "cartilage_above", "immature_bone_above",
              "mature_bone_above")}


_GR = _tissues.GRANULATION


@dataclass(frozen=True)
class TissueParams(_Section):
    """Biphasic properties of one tissue (paper Table 1; porosity assumed, not in the paper)."""

    _prefix = "tissues.<tissue>"

    E: float = param(_GR.E, "Young's modulus of the drained solid.", "MPa", min=0.0,
                     min_exclusive=True)
    nu: float = param(_GR.nu, "Poisson's ratio of the drained solid.", "dimensionless",
                      min=-1.0, max=0.5, min_exclusive=True, max_exclusive=True)
    permeability: float = param(_GR.permeability, "Permeability k, SI as printed in Table 1 "
                                "(the solver works in mm^4/(N s): 1e12 x this).", "m^4/(N s)",
                                min=0.0, min_exclusive=True)
    porosity: float = param(_GR.porosity, "Fluid volume fraction (assumed: 0.8 for soft and "
                            "trabecular tissues, 0.04 for cortical bone); at least 0.001, "
                            "since the interstitial velocity is the Darcy flux / porosity.",
                            "dimensionless", min=1e-3, max=1.0, max_exclusive=True)

    @classmethod
    def of(cls, name: str) -> "TissueParams":
        """Default (Table 1) properties of the tissue ``name``."""
        t = _tissues.TISSUES[name]
        return cls(E=t.E, nu=t.nu, permeability=t.permeability, porosity=t.porosity)


def _tissue(name: str):
    t = _tissues.TISSUES[name]
    label = name.replace("_", " ")
    return _subsection(TissueParams, f"{label.capitalize()}: {t.source}.",
                       lambda: TissueParams.of(name))


@dataclass(frozen=True)
class TissuesConfig(_Section):
    """Material properties of each tissue (Lacroix & Prendergast 2002, Table 1)."""

    _prefix = "tissues"

    granulation: TissueParams = _tissue("granulation")
    fibrous: TissueParams = _tissue("fibrous")
    cartilage: TissueParams = _tissue("cartilage")
    marrow: TissueParams = _tissue("marrow")
    immature_bone: TissueParams = _tissue("immature_bone")
    mature_bone: TissueParams = _tissue("mature_bone")
    cortical_bone: TissueParams = _tissue("cortical_bone")

    def table(self) -> dict[str, _tissues.Tissue]:
        """``name -> Tissue`` (:mod:`tcallus.healing.tissues`) with these properties."""
        out = {}
        for f in fields(self):
            p = getattr(self, f.name)
            out[f.name] = dataclasses.replace(_tissues.TISSUES[f.name], E=p.E, nu=p.nu,
                                              permeability=p.permeability, porosity=p.porosity)
        return out


@dataclass(frozen=True)
class SolverConfig(_Section):
    """Linear solver of the poroelastic u-p system."""

    _prefix = "solver"

    name: str = param("auto", "Solver: auto (the default: direct while its factor is "
                      "predicted to fit in 40 % of the memory, mg-gmres beyond; on every grid "
                      "measured, L0-L3, direct was the fastest), direct (multifrontal signed "
                      "Cholesky on the grid's nested-dissection tree, factorised once per day), "
                      "Jacobi-preconditioned CG on the Schur complement (Taichi kernels), "
                      "Taichi's sparse LDLT, or GMRES with geometric-multigrid block "
                      "preconditioning (Taichi kernels).",
                      choices=("auto", "direct", "jacobi-cg", "taichi-ldlt", "mg-gmres"))
    rtol: float = param(1e-10, "Outer relative residual tolerance of the iterative solvers.",
                        "dimensionless", min=0.0, max=1e-2, min_exclusive=True,
                        max_exclusive=True)
    inner_rtol: float = param(1e-12, "Relative tolerance of the inner (displacement-block) "
                              "solves of the iterative solvers.", "dimensionless", min=0.0,
                              max=1e-2, min_exclusive=True, max_exclusive=True)
    max_iterations: int = param(2000, "Maximum iterations of an iterative solve.",
                                "dimensionless", min=1)
    stabilisation: float = param(0.25, "Pressure stabilisation factor f of the equal-order "
                                 "elements, beta = f h^2 / H_A (Aguilar et al. 2008); 0 = none.",
                                 "dimensionless", min=0.0)
    strain_limit: float = param(10.0, "A day whose octahedral shear strain exceeds this in any "
                                "element stops the run as failed (strain explosion). Strains "
                                "near 1 already occur at the re-entrant corner of the cortex "
                                "end on refined grids (a stress singularity), so the default "
                                "only catches a broken model.", "dimensionless", min=0.0,
                                min_exclusive=True)


@dataclass(frozen=True)
class MechanicsConfig(_Section):
    """Kinematics and solid law of the poroelastic analysis (see docs/model.md, "Large
    strain (total Lagrange)")."""

    _prefix = "mechanics"

    kinematics: str = param("small", "small: the linear small-strain biphasic model (one "
                            "factorisation a day); large: the paper's total-Lagrangian "
                            "formulation (finite strain, Newton-Raphson per ramp step, the "
                            "500 N as a dead load on the reference area).",
                            choices=("small", "large"))
    solid: str = param("svk", "Drained solid law in large strain: svk (St Venant-Kirchhoff, "
                       "what a linear-elastic material is in a total-Lagrange code such as "
                       "the paper's DIANA) or neo-hookean (FEBio's compressible form); both "
                       "have Table 1's E and nu as their small-strain limit.",
                       choices=("svk", "neo-hookean"))
    stimulus_strain: str = param("green-lagrange", "Strain measure of the stimuli in large "
                                 "strain (octahedral shear strain, principal strains): "
                                 "green-lagrange or logarithmic (Hencky).",
                                 choices=("green-lagrange", "logarithmic"))
    newton: str = param("modified", "Newton method in large strain: modified (the default: "
                        "the factorisation of each ramp step's first iteration kept for its "
                        "later iterations; measured 1.3-2x faster than full) or full (the "
                        "symmetric part of the tangent refactorised every iteration); both "
                        "solve the exact tangent by GMRES preconditioned with that "
                        "factorisation, so both converge quadratically.",
                        choices=("full", "modified"))
    newton_rtol: float = param(1e-6, "Newton convergence in large strain: each block "
                               "residual (momentum, fluid mass) below this times the size of "
                               "its balancing terms (round-off floor ~1e-12).",
                               "dimensionless", min=1e-11, max=0.1)
    newton_max_iterations: int = param(25, "Newton iterations of a ramp step before the "
                                       "step is cut.", "dimensionless", min=1, max=100)
    krylov_rtol: float = param(1e-10, "GMRES tolerance on the exact (non-symmetric) Newton "
                               "tangent in large strain (relative, block-scaled residual; "
                               "round-off floor ~1e-14).", "dimensionless", min=1e-14,
                               max=1e-2)
    preconditioner_precision: str = param(
        "single", "Precision of the factorisation's solves that precondition GMRES in large "
        "strain (the factor is computed in double either way): single (the default: the "
        "factor rounded to float32, half the memory traffic of a solve, which is bound by "
        "it; relative error ~1e-7, so GMRES converges as with double; a GMRES solve that "
        "fails is repeated in double; on the CPU backend, a GPU backend solves in double) "
        "or double.", choices=("single", "double"))
    max_step_cuts: int = param(4, "In large strain, a ramp step whose Newton iterations "
                               "diverge or invert an element (J <= 0) is halved up to this "
                               "many times, then the day fails naming the element.",
                               "dimensionless", min=0, max=6)


@dataclass(frozen=True)
class EquilibriumConfig(_Section):
    """Early stop when the callus has settled."""

    _prefix = "equilibrium"

    enabled: bool = param(True, "Stop before model.max_days once the changes over the window "
                          "are below both tolerances.")
    window_days: int = param(5, "Length of the window over which changes are measured.", "days",
                             min=1)
    ifs_tol: float = param(1e-4, "Maximum change of the interfragmentary strain over the window.",
                           "strain, dimensionless", min=0.0)
    fraction_tol: float = param(1e-3, "Maximum change of any region-averaged tissue fraction over "
                                "the window.", "volume fraction, dimensionless", min=0.0)
    min_days: int = param(10, "Never stop before this day.", "days", min=0)


@dataclass(frozen=True)
class OutputConfig(_Section):
    """What each run writes into its folder."""

    _prefix = "output"

    fields_every: int = param(5, "Save the element and nodal fields (fields/day_NNNN.npz) every "
                              "this many days, besides day 0, the map days and the last day "
                              "(always saved); 0 = only those.", "days", min=0)
    vtk: bool = param(True, "Also write the fields as VTK (.vtu) files for ParaView.")
    vtk_every: int = param(10, "Write the VTK files (vtk/day_NNNN.vtu) every this many days, "
                           "besides day 0, the map days and the last day; 0 = only those.",
                           "days", min=0)
    precision: str = param("float32", "Storage precision of the saved fields (npz and vtu); "
                           "the resume checkpoint (state/) is always float64.",
                           choices=("float32", "float64"))
    full: bool = param(False, "Save every day's fields (npz and vtu) in float64, whatever "
                       "fields_every, vtk_every and precision say (about 0.7 MB a day at "
                       "level 0, 11 MB at level 2).")
    figures: bool = param(True, "Draw the figures (tissue maps, IFS and stimulus histories) at "
                          "the end of the run.")
    map_days: tuple[int, ...] = param((1, 2, 5, 11, 15, 20, 30, 60),
                                      "Days of the tissue maps (paper Fig. 6).", "days", min=0,
                                      kind="list[int]")


@dataclass(frozen=True)
class RuntimeConfig(_Section):
    """Taichi runtime."""

    _prefix = "runtime"

    arch: str = param("cpu", "Taichi backend ('gpu' = the best available GPU backend).",
                      choices=("cpu", "cuda", "vulkan", "metal", "opengl", "gpu"))
    threads: int = param(0, "CPU threads of the Taichi runtime; 0 = all cores.", "threads",
                         min=0)
    max_hours: float = param(72.0, "Refuse, before day 0, a run whose predicted compute time "
                             "(a lower bound from the solver, the unknowns, the ramp steps, the "
                             "days and the diffusion substeps; see tcallus.healing.preflight) "
                             "exceeds this; 0 = no limit.", "hours", min=0.0)


# ---------------------------------------------------------------------------
# the whole configuration
# ---------------------------------------------------------------------------
def _walk(obj: Any, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """Yield ``(full_key, field, value)`` of every parameter, depth first, in field order."""
    for f in fields(obj):
        key = f"{prefix}{f.name}"
        v = getattr(obj, f.name)
        if _is_section(f):
            yield from _walk(v, key + ".")
        elif _is_param(f):
            yield key, f, v


def _walk_sections(obj: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    for f in fields(obj):
        if _is_section(f):
            key = f"{prefix}{f.name}"
            v = getattr(obj, f.name)
            yield key, v
            yield from _walk_sections(v, key + ".")


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


@dataclass(frozen=True)
class Config(_Section):
    """All parameters of a run, one frozen section per attribute."""

    _prefix = "config"

    model: ModelConfig = _subsection(ModelConfig, _section_doc(ModelConfig))
    geometry: GeometryConfig = _subsection(GeometryConfig, _section_doc(GeometryConfig))
    loading: LoadingConfig = _subsection(LoadingConfig, _section_doc(LoadingConfig))
    cells: CellsConfig = _subsection(CellsConfig, _section_doc(CellsConfig))
    regulation: RegulationConfig = _subsection(RegulationConfig, _section_doc(RegulationConfig))
    tissues: TissuesConfig = _subsection(TissuesConfig, _section_doc(TissuesConfig))
    solver: SolverConfig = _subsection(SolverConfig, _section_doc(SolverConfig))
    mechanics: MechanicsConfig = _subsection(MechanicsConfig, _section_doc(MechanicsConfig))
    equilibrium: EquilibriumConfig = _subsection(EquilibriumConfig, _section_doc(EquilibriumConfig))
    output: OutputConfig = _subsection(OutputConfig, _section_doc(OutputConfig))
    runtime: RuntimeConfig = _subsection(RuntimeConfig, _section_doc(RuntimeConfig))

    def _cross_check(self) -> None:
        self.validate()

    # construction ----------------------------------------------------------
    @classmethod
    def default(cls) -> "Config":
        """All defaults (the paper's scenario with cells from all three origins)."""
        return cls()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, base: "Config | None" = None,
                  source: str | None = None) -> "Config":
        """Build from a nested mapping (a parsed TOML document) that may set any subset
        of the keys; the rest come from ``base`` (default: the defaults).

        Unknown sections and keys are errors; ``source`` (a file name) prefixes
        the messages about the document's structure.
        """
        base = cls.default() if base is None else base
        return _apply(base, _flatten(data, source))

    def validate(self) -> "Config":
        """Re-run every check (they also run on construction); return ``self``.

        Checks between fields of one section live in that section
        (regulation threshold order, geometry via ``CallusDimensions``);
        checks between sections belong here.
        """
        for f in fields(self):
            sec = getattr(self, f.name)
            if _is_section(f) and not isinstance(sec, f.metadata["section"]):
                raise ConfigError(f"{f.name}: expected a {f.metadata['section'].__name__}, "
                                  f"got {type(sec).__name__}")
        return self

    def replace(self, changes: Mapping[str, Any] | None = None, /, **kw: Any) -> "Config":
        """A new, validated Config with ``section.key`` values changed.

        ``config.replace(**{"model.origin": "marrow", "tissues.cartilage.E": 12.0})``;
        a section name with a mapping (``replace(model={"max_days": 30})``) sets
        several keys of it.
        """
        flat: dict[str, Any] = {}
        for key, value in {**(dict(changes) if changes else {}), **kw}.items():
            if key in _SECTION_KEYS and isinstance(value, Mapping):
                flat.update(_flatten(value, None, prefix=key + "."))
            elif key in _SECTION_KEYS and dataclasses.is_dataclass(value):
                flat.update({k: v for k, _, v in _walk(value, key + ".")})
            else:
                flat[key] = _coerce(key, value, _lookup(key).metadata)
        return _apply(self, flat)

    # access ----------------------------------------------------------------
    def get(self, key: str) -> Any:
        """Value of ``section.key`` (lists as tuples)."""
        _lookup(key)
        obj: Any = self
        for part in key.split("."):
            obj = getattr(obj, part)
        return obj

    def items(self) -> Iterator[tuple[str, Any]]:
        """``(section.key, value)`` of every parameter, in declaration order."""
        for key, _, v in _walk(self):
            yield key, v

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (lists, not tuples): the canonical form, TOML-ready."""
        def conv(obj):
            out = {}
            for f in fields(obj):
                v = getattr(obj, f.name)
                out[f.name] = conv(v) if _is_section(f) else _plain(v)
            return out
        return conv(self)

    def to_toml(self, header_lines: Iterable[str] = ()) -> str:
        """Plain TOML of every key (for ``config.toml`` in the run folder).

        ``header_lines`` (version, command line, date...) become ``#`` comments on top.
        """
        head = "".join(_comment(line) + "\n" for line in header_lines)
        return head + ("\n" if head else "") + tomli_w.dumps(self.to_dict())

    def hash(self) -> str:
        """sha256 (hex) of the canonical dict; equal configs give equal hashes."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def diff(self, other: "Config") -> dict[str, tuple[Any, Any]]:
        """``section.key -> (self value, other value)`` of the keys that differ."""
        mine = dict(self.items())
        return {k: (mine[k], v) for k, v in other.items() if mine[k] != v}

    # derived quantities ----------------------------------------------------
    def geometry_dims_dict(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~tcallus.healing.geometry.CallusDimensions`."""
        return self.geometry.dims_dict()

    def diffusion_coefficient(self) -> float:
        """Cell diffusion coefficient D (mm^2/day) actually used.

        :func:`tcallus.healing.cells.diffusion_coefficient` of ``model.origin`` and
        ``cells.diffusion``: the configured value if > 0, else the paper's for the
        origin; 0 for "instant" (nothing spreads).
        """
        return _cells.diffusion_coefficient(self.model.origin, self.cells.diffusion)

    def regulation_params(self) -> _regulation.RegulationParams:
        """The :class:`~tcallus.healing.regulation.RegulationParams` of
        ``[regulation.prendergast]``."""
        return self.regulation.prendergast.params()

    def tissue_table(self) -> dict[str, _tissues.Tissue]:
        """``name -> Tissue`` with the ``[tissues.*]`` properties."""
        return self.tissues.table()


# key registry (built once from the defaults) ---------------------------------
_DEFAULT = Config()
_FIELDS: dict[str, dataclasses.Field] = {k: f for k, f, _ in _walk(_DEFAULT)}
_DEFAULTS: dict[str, Any] = {k: v for k, _, v in _walk(_DEFAULT)}
_SECTION_KEYS: dict[str, Any] = dict(_walk_sections(_DEFAULT))


def _unknown_key(key: str, *, is_table: bool = False) -> ConfigError:
    """Error for an unknown full key, suggesting the nearest known key or section."""
    head, _, leaf = key.rpartition(".")
    if key in MOVED_KEYS:
        new = MOVED_KEYS[key]
        return ConfigError(f"{key} is now {new} (each regulation theory has its parameters in "
                           f"its own section, [{new.rpartition('.')[0]}])")
    if is_table:
        return ConfigError(f"unknown section [{key}]{_suggest(key, _SECTION_KEYS)}; "
                           f"sections: {_top_sections()}")
    if key in _SECTION_KEYS:
        sub = [k[len(key) + 1:] for k in _FIELDS if k.startswith(key + ".")]
        return ConfigError(f"{key} is a section, not a key; its keys: {', '.join(sub)}")
    if head in _SECTION_KEYS:
        local = [k for k in _FIELDS if k.rpartition(".")[0] == head]
        if not local:  # a section of sections ([tissues])
            subs = [k for k in _SECTION_KEYS if k.rpartition(".")[0] == head]
            examples = [k for k in _FIELDS if k.startswith(subs[0] + ".")]
            hint = next((f" (e.g. {k!r})" for k in examples if k.endswith("." + leaf)), "")
            return ConfigError(f"unknown key {key!r}{hint}: [{head}] holds only the sections "
                               f"{', '.join(subs)}")
        hint = _suggest(key, local)
        if not hint:
            same_leaf = [k for k in _FIELDS if k.rpartition(".")[2] == leaf]
            hint = f" (did you mean {same_leaf[0]!r}?)" if same_leaf else _suggest(key, _FIELDS)
        keys = ", ".join(k.rpartition(".")[2] for k in local)
        return ConfigError(f"unknown key {key!r}{hint}; keys of [{head}]: {keys}")
    hint = _suggest(key, _FIELDS)
    if not hint:
        same_leaf = [k for k in _FIELDS if k.rpartition(".")[2] == leaf]
        hint = f" (did you mean {same_leaf[0]!r}?)" if same_leaf else ""
    where = f"no section [{head}]" if head else "keys belong to a section"
    return ConfigError(f"unknown key {key!r}: {where}{hint}; sections: {_top_sections()}")


def _top_sections() -> str:
    return ", ".join(k for k in _SECTION_KEYS if "." not in k)


def _lookup(key: str) -> dataclasses.Field:
    try:
        return _FIELDS[key]
    except KeyError:
        raise _unknown_key(key) from None


def _flatten(data: Mapping[str, Any], source: str | None, prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> ``{full_key: canonical value}``, rejecting unknown keys."""
    where = f"{source}: " if source else ""
    out: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{prefix}{name}"
        if key in _SECTION_KEYS:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{where}{key} = {_show(value)}: {key} is a section; "
                                  f"expected a table [{key}]")
            out.update(_flatten(value, source, key + "."))
        elif key in _FIELDS:
            meta = _FIELDS[key].metadata
            if isinstance(value, Mapping):
                raise ConfigError(f"{where}{key}: expected a value "
                                  f"({_allowed_text(meta)}), got a table")
            try:
                out[key] = _coerce(key, value, meta)
            except ConfigError as e:
                raise ConfigError(f"{where}{e}") from None
        else:
            err = _unknown_key(key, is_table=isinstance(value, Mapping))
            raise ConfigError(f"{where}{err}") from None
    return out


def _apply(config: Any, flat: Mapping[str, Any]) -> Any:
    """Replace the (already coerced) ``flat`` values in a section tree; validates."""
    direct: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in flat.items():
        head, _, rest = key.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    for head, sub in nested.items():
        direct[head] = _apply(getattr(config, head), sub)
    if not direct:
        return config
    return dataclasses.replace(config, **direct)


# ---------------------------------------------------------------------------
# --set overrides, presets, loading
# ---------------------------------------------------------------------------
def _parse_toml_value(raw: str) -> Any:
    """``raw`` as a TOML value; a bare word (not valid TOML) stays a string."""
    try:
        v = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw
    if isinstance(v, (datetime.date, datetime.time)):  # includes datetime
        return raw
    return v


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``section.key=value`` string into ``(key, canonical value)``.

    The value is read as a TOML value where possible (``3``, ``0.5``, ``1e-14``,
    ``true``, ``"x"``, ``[1, 2]``); a bare word (``marrow``) is a string. For a
    string key the text is taken as is unless quoted; for a list key a
    comma-separated list without brackets is accepted (``map_days=1,2,5``,
    ``drained_faces=marrow_end,callus_surface``).
    """
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    meta = _lookup(key).metadata
    if not raw:
        raise ConfigError(f"{key}: missing value in --set {text!r} ({_allowed_text(meta)})")
    kind = meta["kind"]
    if kind == "str" and raw[0] not in "\"'":
        value: Any = raw
    elif kind.startswith("list[") and not raw.startswith("["):
        items = [s.strip() for s in raw.split(",")]
        if kind == "list[str]":
            value = [s if s[:1] not in "\"'" else _parse_toml_value(s) for s in items]
        else:
            value = [_parse_toml_value(s) for s in items]
    else:
        value = _parse_toml_value(raw)
    return key, _coerce(key, value, meta)


def parse_overrides(texts: Iterable[str]) -> dict[str, Any]:
    """Parse ``--set`` strings; later ones win. ``{full_key: value}``."""
    out: dict[str, Any] = {}
    for t in texts:
        k, v = parse_override(t)
        out[k] = v
    return out


#: Named scenarios: ``name -> {section.key: value}`` (paper Fig. 6a-d and the
#: "cells immediately everywhere" comparison of section 2.4).
PRESETS: dict[str, dict[str, object]] = {
    "paper-soft-tissue": {"model.origin": "soft_tissue"},
    "paper-periosteum": {"model.origin": "periosteum"},
    "paper-marrow": {"model.origin": "marrow"},
    "paper-all": {"model.origin": "all"},
    "paper-instant": {"model.origin": "instant"},
}

#: one-line description of each preset
PRESET_HELP: dict[str, str] = {
    "paper-soft-tissue": "cells from the surrounding soft tissue (Fig. 6a)",
    "paper-periosteum": "cells from the cambial layer of the periosteum (Fig. 6b)",
    "paper-marrow": "cells from the bone marrow (Fig. 6c)",
    "paper-all": "cells from all three origins (Fig. 6d)",
    "paper-instant": "cells everywhere from day 0, n = n_max (section 2.4)",
}


def apply_preset(config: Config, name: str) -> Config:
    """``config`` with the preset ``name`` (a key of :data:`PRESETS`) applied."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}{_suggest(name, PRESETS)}; "
                          f"known: {', '.join(PRESETS)}")
    return config.replace(PRESETS[name])


def load_config(path: str | os.PathLike | None = None, overrides: Iterable[str] = (), *,
                preset: str | None = None) -> Config:
    """Defaults, then ``preset``, then the TOML file ``path`` (any subset of the
    keys), then the ``--set`` strings ``overrides``; validated once at the end,
    so a file and an override may change related keys together.
    """
    base = Config.default()
    if preset is not None:
        base = apply_preset(base, preset)
    flat: dict[str, Any] = {}
    if path is not None:
        source = os.fspath(path)
        try:
            with open(source, "rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ConfigError(f"{source}: config file not found") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{source}: invalid TOML: {e}") from None
        except OSError as e:
            raise ConfigError(f"{source}: cannot read the config file ({e.strerror or e})") from None
        flat.update(_flatten(data, source))
    flat.update(parse_overrides(overrides))
    return _apply(base, flat)


# ---------------------------------------------------------------------------
# documentation
# ---------------------------------------------------------------------------
class ParamInfo(NamedTuple):
    """One parameter, for listings (``tcallus config --show``)."""

    key: str
    value: Any
    default: Any
    kind: str
    doc: str
    unit: str | None
    allowed: str


def iter_params(config: Config | None = None) -> Iterator[ParamInfo]:
    """Every parameter of ``config`` (default: the defaults) with its documentation."""
    config = _DEFAULT if config is None else config
    for key, f, v in _walk(config):
        m = f.metadata
        yield ParamInfo(key, v, _DEFAULTS[key], m["kind"], m["doc"], m["unit"], _allowed_text(m))


def _comment(text: str, width: int = 88) -> str:
    if text.startswith("#"):
        return text
    if not text:
        return "#"
    return "\n".join(textwrap.wrap(text, width - 2, initial_indent="# ",
                                   subsequent_indent="# ")) or "#"


def config_to_commented_toml(config: Config | None = None,
                             header_lines: Iterable[str] = ()) -> str:
    """TOML of every key of ``config`` with a comment above each key: doc, unit,
    allowed values and default. It parses back (tomllib) to the same Config.
    """
    config = _DEFAULT if config is None else config
    out = [_comment(line) for line in header_lines]
    if not out:
        out = ["# tcallus configuration: every key with its meaning, unit, allowed values and",
               "# default. A config file may set any subset; unknown keys are errors.",
               "# Override on the command line with --set section.key=value."]
    cfg_fields = {f.name: f for f in fields(Config)}

    def emit_section(path: str, obj: Any, doc: str) -> None:
        params = [f for f in fields(obj) if _is_param(f)]
        out.append("")
        out.append("# " + "=" * 78)
        out.append(_comment(doc.replace("\n\n", " ").replace("\n", " ")))
        if params:
            out.append(f"[{path}]")
        for f in params:
            key = f"{path}.{f.name}"
            m = f.metadata
            v = getattr(obj, f.name)
            d = _DEFAULTS[key]
            out.append("")
            out.append(_comment(m["doc"]))
            info = []
            if m["unit"]:
                info.append(f"unit: {m['unit']}")
            info.append(f"allowed: {_allowed_text(m)}")
            info.append(f"default: {_toml_value(d)}" + ("" if v == d else " (changed)"))
            out.append(_comment("; ".join(info)))
            out.append(f"{f.name} = {_toml_value(v)}")
        for f in fields(obj):
            if _is_section(f):
                emit_section(f"{path}.{f.name}", getattr(obj, f.name), f.metadata["doc"])

    for name, f in cfg_fields.items():
        emit_section(name, getattr(config, name), f.metadata["doc"])
    return "\n".join(out) + "\n"
