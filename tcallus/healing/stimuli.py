"""The day's element stimuli, by name and with units: what regulation rules read.

:func:`mechanical_stimuli` is the one place where the mechanics' solution at
peak load becomes named per-element arrays; a regulation rule declares the
names it needs (``rule.stimuli``) and :func:`check_provided` refuses, before
day 0, a rule that asks for one the mechanics does not provide. A new stimulus
(for another theory) is a new entry of :data:`UNITS` and of the mechanics'
output, not a change of the daily loop.

Every array has the element grid's shape (any dimension); void elements hold 0.
Strains are tensor strains (tension positive), stresses MPa (tension
positive), the pore pressure MPa (positive when pressurised), the derived
``hydrostatic_pressure_mpa = -hydrostatic_stress_mpa`` MPa (compression
positive), velocities um/s. Definitions: :mod:`tcallus.poro.stimuli`.

The fluid velocity a rule reads: the mechanics provide the Darcy flux and the
interstitial velocity (:data:`~tcallus.poro.stimuli.VELOCITY_DEFINITIONS`); a rule
declares which one its ``fluid_velocity_um_s`` is with a ``velocity`` attribute
(default ``"interstitial"``, :func:`rule_velocity`; ``regulation.velocity`` sets it for
the configured rule), and :func:`mechanical_stimuli` makes ``fluid_velocity_um_s`` that
array. The option is not passed through the mechanics.
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Callable, Iterator, Mapping

import numpy as np

from ..poro.stimuli import velocity_stimulus

#: the fluid velocity of a rule that declares none
DEFAULT_VELOCITY = "interstitial"

#: every stimulus the mechanics provides -> its unit
UNITS: Mapping[str, str] = MappingProxyType({
    "eps_rr": "-", "eps_zz": "-", "eps_tt": "-", "eps_rz": "-",
    # the 3D model's Cartesian components (tensor shear)
    "eps_xx": "-", "eps_yy": "-", "eps_xy": "-", "eps_yz": "-", "eps_xz": "-",
    "eps_1": "-", "eps_2": "-", "eps_3": "-",  # principal strains, e1 >= e2 >= e3
    "eps_vol": "-",  # volumetric strain tr(eps)
    "octahedral_shear_strain": "-",
    "darcy_flux_um_s": "um/s",
    "interstitial_velocity_um_s": "um/s",
    "fluid_velocity_um_s": "um/s",  # the one the rule reads (rule_velocity)
    "pore_pressure_mpa": "MPa",
    "hydrostatic_stress_mpa": "MPa",
    # derived here from the above (:data:`DERIVED`), whatever the formulation
    "hydrostatic_pressure_mpa": "MPa",  # -hydrostatic_stress_mpa: compression positive
    "max_abs_principal_strain": "-",  # max(|eps_1|, |eps_3|): the largest principal strain magnitude
})


#: the strain components of one model only: the axisymmetric (r, z, theta) and the 3D
#: Cartesian ones; every other name of :data:`UNITS` both models provide
AXISYMMETRIC_ONLY = ("eps_rr", "eps_tt", "eps_rz")
CARTESIAN_ONLY = ("eps_xx", "eps_yy", "eps_xy", "eps_yz", "eps_xz")

#: stimuli :func:`mechanical_stimuli` derives from the formulation's base arrays:
#: name -> (the base names it needs, the function of those arrays)
DERIVED: Mapping[str, tuple[tuple[str, ...], Callable[..., np.ndarray]]] = MappingProxyType({
    "hydrostatic_pressure_mpa": (("hydrostatic_stress_mpa",), lambda s: -s),
    "max_abs_principal_strain": (("eps_1", "eps_3"),
                                 lambda e1, e3: np.maximum(np.abs(e1), np.abs(e3))),
})


def _derive(raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {name: fn(*(np.asarray(raw[b], dtype=float) for b in bases))
            for name, (bases, fn) in DERIVED.items() if all(b in raw for b in bases)}


class Stimuli(Mapping):
    """Read-only ``name -> per-element array`` with ``units[name]``."""

    def __init__(self, arrays: Mapping[str, np.ndarray], units: Mapping[str, str]):
        missing = [k for k in arrays if k not in units]
        if missing:
            raise ValueError(f"stimuli without a unit: {', '.join(missing)}")
        self._arrays = dict(arrays)
        self.units = MappingProxyType({k: units[k] for k in self._arrays})

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self._arrays[name]
        except KeyError:
            raise KeyError(f"no stimulus {name!r}; provided: {', '.join(self._arrays)}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)


def rule_velocity(rule) -> str:
    """The fluid velocity ``rule`` reads: its ``velocity`` attribute (a key of
    :data:`~tcallus.poro.stimuli.VELOCITY_DEFINITIONS`), default :data:`DEFAULT_VELOCITY`."""
    velocity = getattr(rule, "velocity", DEFAULT_VELOCITY)
    velocity_stimulus(velocity)  # ValueError naming the allowed ones
    return velocity


def mechanical_stimuli(raw: Mapping[str, np.ndarray], shape: tuple[int, ...],
                       velocity: str = DEFAULT_VELOCITY) -> Stimuli:
    """The formulation's element stimuli ``raw`` (flat arrays, e.g.
    :meth:`tcallus.poro.ramp.PoroelasticModel.stimuli` of the solution at peak
    load) as named arrays of the element grid ``shape``, with their units, plus the
    :data:`DERIVED` stimuli (hydrostatic pressure ``-sigma_h``, compression positive;
    the largest principal strain magnitude; the maximum and minimum principal strains
    are ``eps_1`` and ``eps_3``). A derived name the
    formulation already provides is kept as given, except ``fluid_velocity_um_s``: the
    fluid velocity ``velocity`` (the rule's, :func:`rule_velocity`) where ``raw`` has it."""
    arrays = {k: np.asarray(v).reshape(shape) for k, v in raw.items()}
    fluid = velocity_stimulus(velocity)
    if fluid in arrays:
        arrays["fluid_velocity_um_s"] = arrays[fluid]
    for k, v in _derive(arrays).items():
        arrays.setdefault(k, v)
    return Stimuli(arrays, UNITS)


def check_provided(rule, provided: Mapping[str, str] = UNITS) -> None:
    """Raise ``ValueError`` naming every stimulus ``rule.stimuli`` asks for that is not
    ``provided``."""
    missing = [n for n in rule.stimuli if n not in provided]
    if missing:
        raise ValueError(f"regulation rule {rule.name!r} needs the stimul"
                         f"{'us' if len(missing) == 1 else 'i'} {', '.join(map(repr, missing))}, "
                         f"which the mechanics does not provide; provided: {', '.join(provided)}")
