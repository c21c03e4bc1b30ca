"""The regulation-rule seam's types and the check of a rule's output.

A rule returns a :class:`RuleResult`: per element the tissue it
differentiates into that day (an integer :class:`~tcallus.healing.tissues.TissueCode`,
one of :data:`~tcallus.healing.tissues.DIFFERENTIATED_CODES`), plus optional
diagnostic fields written with the day's output.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol

import numpy as np

from tcallus.healing.tissues import CODE_DTYPE, DIFFERENTIATED_CODES, TissueCode

#: what a rule may return per element, as text for messages
ALLOWED_CODES_TEXT = ", ".join(f"{c.name} = {int(c)}" for c in DIFFERENTIATED_CODES)

#: the bone code a rule with one bone band assigns, by its ``bone_tissue`` parameter
BONE_TISSUES = {"immature_bone": TissueCode.IMMATURE_BONE, "mature_bone": TissueCode.MATURE_BONE}

#: how a rule's compressive pressure p_c (MPa, positive in compression) is read
PRESSURE_DEFINITIONS = ("total", "pore")
#: the doc of a theory section's ``pressure`` key
PRESSURE_DOC = ("Compressive pressure p_c (MPa, positive in compression): total = -sigma_h of "
               "the total (solid + fluid) stress, pore = the pore pressure.")


@dataclass(frozen=True)
class RuleResult:
    """One day's output of a :class:`RegulationRule`."""

    #: per element: the differentiated tissue code (FIBROUS ... RESORPTION), an integer
    #: array of the stimuli's shape
    codes: np.ndarray
    #: per-element diagnostics written with the day's fields (e.g. ``"stimulus"``)
    fields: Mapping[str, np.ndarray] = field(default_factory=dict)


class RegulationRule(Protocol):
    """A mechano-regulation rule (see :mod:`tcallus.healing.regulation`)."""

    name: str
    #: names of the element stimuli the rule reads (:data:`tcallus.healing.stimuli.UNITS`)
    stimuli: tuple[str, ...]

    def regulate(self, stimuli: Mapping[str, np.ndarray]) -> RuleResult: ...

    def parameters_used(self) -> dict: ...


class RuleOutputError(ValueError):
    """A rule returned something that is not one tissue code per element."""


def validate_codes(codes, shape: tuple[int, ...], who: str) -> np.ndarray:
    """``codes`` as a :data:`CODE_DTYPE` array of ``shape``, every entry a differentiated
    tissue code; otherwise :class:`RuleOutputError` naming ``who`` and the problem."""
    a = np.asarray(codes)
    if a.shape != tuple(shape):
        raise RuleOutputError(f"{who} returned codes of shape {a.shape}; expected {tuple(shape)} "
                              "(one code per element of the grid)")
    if a.dtype == bool or not np.issubdtype(a.dtype, np.integer):
        raise RuleOutputError(f"{who} returned codes of dtype {a.dtype}; expected integers "
                              f"(tissue codes {ALLOWED_CODES_TEXT})")
    allowed = np.array([int(c) for c in DIFFERENTIATED_CODES])
    bad = ~np.isin(a, allowed)
    if bad.any():
        values = sorted({int(v) for v in np.unique(a[bad])})
        raise RuleOutputError(f"{who} returned unknown tissue code"
                              f"{'s' if len(values) > 1 else ''} {', '.join(map(str, values[:8]))} "
                              f"({int(bad.sum())} elements); allowed: {ALLOWED_CODES_TEXT}")
    return a.astype(CODE_DTYPE)


def compressive_pressure(stimuli: Mapping[str, np.ndarray], pressure: str) -> np.ndarray:
    """The compressive pressure p_c (MPa, positive in compression) of ``pressure``:
    ``"total"``: -sigma_h of the total stress (``hydrostatic_pressure_mpa``);
    ``"pore"``: the pore pressure (``pore_pressure_mpa``)."""
    if pressure == "total":
        return np.asarray(stimuli["hydrostatic_pressure_mpa"], dtype=float)
    if pressure == "pore":
        return np.asarray(stimuli["pore_pressure_mpa"], dtype=float)
    raise ValueError(f"pressure={pressure!r}; allowed: {', '.join(PRESSURE_DEFINITIONS)}")


def pressure_stimulus(pressure: str) -> str:
    """The stimulus name :func:`compressive_pressure` reads for ``pressure``."""
    return {"total": "hydrostatic_pressure_mpa", "pore": "pore_pressure_mpa"}[pressure]


def check_positive(owner: str, **values) -> None:
    """Raise ``ValueError`` naming ``owner.key`` for any value not finite and > 0."""
    for k, v in values.items():
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                and v > 0):
            raise ValueError(f"{owner}.{k}={v!r} must be a finite number > 0")


def check_choice(owner: str, key: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{owner}.{key}={value!r}; allowed: {', '.join(choices)}")


#: five-band classification: band index (np.digitize, right=True) -> tissue code
FIVE_BAND_CODES = np.array([TissueCode.RESORPTION, TissueCode.MATURE_BONE,
                            TissueCode.IMMATURE_BONE, TissueCode.CARTILAGE, TissueCode.FIBROUS],
                           dtype=CODE_DTYPE)


def five_bands(values, thresholds, what: str) -> np.ndarray:
    """Tissue code of each value in the bands resorption <= t0 < mature bone <= t1 <
    immature bone <= t2 < cartilage <= t3 < fibrous (upper limits inclusive), the
    banding of Prendergast's S and of the deviatoric rule's strain; ``what`` names
    the values in the NaN error."""
    v = np.asarray(values, dtype=float)
    if np.isnan(v).any():
        raise ValueError(f"{what} contains NaN")
    return FIVE_BAND_CODES[np.digitize(v, np.asarray(thresholds), right=True)]
