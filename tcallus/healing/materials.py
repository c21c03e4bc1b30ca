"""Element materials of the healing model: the rule of mixtures (paper eq. 2), the
temporal smoothing of the differentiated-tissue properties and the tissue fractions.

Material update (paper eq. 2, rule of mixtures), with ``f = n / n_max`` the
local progenitor-cell fraction of the cell model (:mod:`tcallus.healing.cells`)::

    P = (1 - f) P_granulation + f P_tissue

applied to E, nu and the permeability k alike (the paper writes eq. 2 for E
and applies it to "the material properties"); ``perm_mixing="log"`` mixes k
log-linearly instead, ``k = k_gran^(1-f) k_tissue^f``, since k spans four
decades between granulation tissue and bone.

Temporal smoothing (Lacroix & Prendergast 2000a): ``P_tissue`` is the mean of
the differentiated-tissue properties of the element over the last 10 days
(:class:`TissueHistory`).

Resorption: on a day with ``S <= resorption_max`` the element's
differentiated-tissue property set for that day is that of the *resorbed*
tissue, by default granulation tissue (matrix removed, space refilled by
undifferentiated tissue, as in this model family); ``resorbed_as="marrow"``
(or any Table 1 tissue name) changes it. Resorbed days are counted as a tissue
fraction of their own.

Outside the callus (:data:`REGULATED_REGIONS`) the elements keep the properties of
their region's tissue (cortical bone, marrow; granulation tissue elsewhere):
:func:`element_materials` gives a day's element properties (the fields of
:class:`~tcallus.poro.assembly.ElementMaterials`).
A cell model with its own tissue fractions (``tissue_fractions``, e.g. the lineages)
mixes the tissues' properties over those fractions instead (:func:`mix_fractions`).

Units: E in MPa, k in mm^4/(N s) (solver units; Table 1 values x 1e12).
"""
from __future__ import annotations

import numpy as np

from . import geometry as geo
from .tissues import (
    CODE_DTYPE,
    DIFFERENTIATED_CODES,
    GRANULATION,
    TISSUES,
    Tissue,
    TissueCode,
    property_arrays,
)

PERM_MIXING = ("linear", "log")

#: the regions whose elements differentiate (gap, internal and external callus)
REGULATED_REGIONS = geo.CALLUS_REGIONS


# --------------------------------------------------------------------------
# rule of mixtures
# --------------------------------------------------------------------------
def _fraction(n_over_nmax) -> np.ndarray:
    f = np.asarray(n_over_nmax, dtype=float)
    if not np.all((f >= -1e-9) & (f <= 1.0 + 1e-9)):
        raise ValueError("n_over_nmax must lie in [0, 1] (cell density / maximum density)")
    return np.clip(f, 0.0, 1.0)


def mix(prop_granulation, prop_tissue, n_over_nmax, mode: str = "linear") -> np.ndarray:
    """Rule of mixtures (paper eq. 2): ``(1 - f) P_gran + f P_tissue``, f = n/n_max.

    ``mode="log"``: ``P_gran^(1-f) P_tissue^f`` (needs positive properties;
    meant for the permeability).
    """
    f = _fraction(n_over_nmax)
    pg = np.asarray(prop_granulation, dtype=float)
    pt = np.asarray(prop_tissue, dtype=float)
    if mode == "linear":
        return (1.0 - f) * pg + f * pt
    if mode == "log":
        if not (np.all(pg > 0) and np.all(pt > 0)):
            raise ValueError("mix(mode='log') needs properties > 0")
        return np.exp((1.0 - f) * np.log(pg) + f * np.log(pt))
    raise ValueError(f"mix: mode={mode!r}; allowed: {', '.join(PERM_MIXING)}")


def mixed_properties(E_tissue, nu_tissue, k_tissue_mm4, n_over_nmax, *,
                     perm_mixing: str = "linear", granulation: Tissue = GRANULATION):
    """Element properties from the (smoothed) differentiated-tissue ones.

    Returns ``(E [MPa], nu [-], k [mm^4/(N s)])``; E and nu mix linearly, k
    linearly or log-linearly (``perm_mixing``).
    """
    if perm_mixing not in PERM_MIXING:
        raise ValueError(f"perm_mixing={perm_mixing!r}; allowed: {', '.join(PERM_MIXING)}")
    return (mix(granulation.E, E_tissue, n_over_nmax),
            mix(granulation.nu, nu_tissue, n_over_nmax),
            mix(granulation.permeability_mm4, k_tissue_mm4, n_over_nmax, perm_mixing))


def property_table(resorbed_as: str = "granulation"):
    """Per-code lookup arrays ``(E [MPa], nu, k [mm^4/(N s)])`` of Table 1, indexed by
    :class:`TissueCode` (:func:`tcallus.healing.tissues.property_arrays` without porosity).

    The RESORPTION row holds the properties of ``TISSUES[resorbed_as]``.
    """
    E, nu, k, _ = property_arrays(TISSUES, resorbed_as)
    return E, nu, k


# --------------------------------------------------------------------------
# temporal smoothing and tissue fractions
# --------------------------------------------------------------------------
#: keys of :meth:`TissueHistory.tissue_fractions`, in this order
FRACTION_NAMES = ("granulation", "fibrous", "cartilage", "immature_bone", "mature_bone",
                  "resorbed")
_FRACTION_CODES = dict(zip(FRACTION_NAMES[1:], DIFFERENTIATED_CODES))


class TissueHistory:
    """Differentiated-tissue codes and properties of each element over the last days.

    A preallocated ring buffer of ``window_days`` rows; :meth:`push` stores one
    day (one row per call). :meth:`mean_properties` averages over the filled
    days only (fewer than the window at the start). With no day recorded yet
    everything reads as granulation tissue.

    ``table``: optional per-code lookup arrays ``(E [MPa], nu, k [mm^4/(N s)])``
    indexed by :class:`TissueCode` (e.g. from a config), replacing
    :func:`property_table` (``resorbed_as`` is then only recorded: the
    RESORPTION row of ``table`` is used as given).
    """

    def __init__(self, n_elements: int, window_days: int = 10, *,
                 resorbed_as: str = "granulation", table=None):
        if int(n_elements) < 1:
            raise ValueError(f"TissueHistory: n_elements={n_elements} must be >= 1")
        if int(window_days) < 1:
            raise ValueError(f"TissueHistory: window_days={window_days} must be >= 1")
        self.n_elements = int(n_elements)
        self.window_days = int(window_days)
        self.resorbed_as = resorbed_as
        if table is None:
            self._table = property_table(resorbed_as)
        else:
            self._table = tuple(np.array(a, dtype=float) for a in table)
            n_codes = max(int(c) for c in TissueCode) + 1
            if len(self._table) != 3 or any(a.shape != (n_codes,) for a in self._table):
                raise ValueError(f"TissueHistory: table must be (E, nu, k) arrays of shape "
                                 f"({n_codes},) indexed by TissueCode")
            ok = all(np.all(np.isfinite(a)) for a in self._table)
            if not (ok and np.all(self._table[2][[int(c) for c in DIFFERENTIATED_CODES]] > 0)):
                raise ValueError("TissueHistory: table values must be finite, k > 0")
        shape = (self.window_days, self.n_elements)
        #: the history's state, by name: updated in place, never replaced (a
        #: :class:`~tcallus.healing.simulation.HealingState` holds these objects)
        self.arrays = {"codes": np.zeros(shape, dtype=CODE_DTYPE), "E": np.zeros(shape),
                       "nu": np.zeros(shape), "k": np.zeros(shape),
                       "head": np.zeros((), dtype=np.int64), "count": np.zeros((), dtype=np.int64)}
        a = self.arrays
        self._codes, self._E, self._nu, self._k = a["codes"], a["E"], a["nu"], a["k"]
        self._head, self._count = a["head"], a["count"]  # 0-d: next row, filled rows
        self._allowed = np.zeros(len(self._table[0]), dtype=bool)
        self._allowed[[int(c) for c in DIFFERENTIATED_CODES]] = True

    @property
    def days_filled(self) -> int:
        """Number of days in the window (<= window_days)."""
        return int(self._count)

    def push(self, codes) -> None:
        """Record one day's differentiated tissue codes (FIBROUS ... RESORPTION)."""
        c = np.asarray(codes)
        if c.shape != (self.n_elements,):
            raise ValueError(f"TissueHistory.push: codes shape {c.shape} != ({self.n_elements},)")
        ci = c.astype(np.int64)
        if np.any((ci < 0) | (ci >= self._allowed.size)) or not self._allowed[ci].all():
            raise ValueError("TissueHistory.push: codes must be differentiated tissue codes "
                             f"{[int(x) for x in DIFFERENTIATED_CODES]}")
        h = int(self._head)
        self._codes[h] = ci
        E, nu, k = self._table
        np.take(E, ci, out=self._E[h])
        np.take(nu, ci, out=self._nu[h])
        np.take(k, ci, out=self._k[h])
        self._head[...] = (h + 1) % self.window_days
        self._count[...] = min(int(self._count) + 1, self.window_days)

    def mean_properties(self, perm_mixing: str = "linear"):
        """Mean ``(E [MPa], nu, k [mm^4/(N s)])`` over the filled days.

        ``perm_mixing="log"`` averages k geometrically (consistent with the
        log rule of mixtures).
        """
        if perm_mixing not in PERM_MIXING:
            raise ValueError(f"perm_mixing={perm_mixing!r}; allowed: {', '.join(PERM_MIXING)}")
        m = int(self._count)
        if m == 0:
            full = np.ones(self.n_elements)
            return tuple(a[int(TissueCode.GRANULATION)] * full for a in self._table)
        k = (np.exp(np.log(self._k[:m]).mean(axis=0)) if perm_mixing == "log"
             else self._k[:m].mean(axis=0))
        return self._E[:m].mean(axis=0), self._nu[:m].mean(axis=0), k

    def code_fractions(self) -> dict[str, np.ndarray]:
        """Fraction of the filled days spent in each differentiated tissue (sums to 1)."""
        m = int(self._count)
        out = {}
        for name, code in _FRACTION_CODES.items():
            out[name] = ((self._codes[:m] == code).mean(axis=0) if m
                         else np.zeros(self.n_elements))
        return out

    def tissue_fractions(self, n_over_nmax) -> dict[str, np.ndarray]:
        """Volume fraction of each tissue per element; they sum to 1.

        Differentiated tissue ``t``: (days in ``t`` / filled days) x n/n_max;
        granulation: 1 - n/n_max (all granulation before the first day).
        Keys: :data:`FRACTION_NAMES`.
        """
        f = _fraction(n_over_nmax) * np.ones(self.n_elements)
        if int(self._count) == 0:
            out = {name: np.zeros(self.n_elements) for name in FRACTION_NAMES}
            out["granulation"] = np.ones(self.n_elements)
            return out
        out = {"granulation": 1.0 - f}
        for name, frac in self.code_fractions().items():
            out[name] = frac * f
        return out


# --------------------------------------------------------------------------
# a day's element materials
# --------------------------------------------------------------------------
#: tissue fraction name -> the tissue code whose properties it mixes in
FRACTION_CODES = dict(zip(FRACTION_NAMES, (int(TissueCode.GRANULATION), int(TissueCode.FIBROUS),
                                           int(TissueCode.CARTILAGE),
                                           int(TissueCode.IMMATURE_BONE),
                                           int(TissueCode.MATURE_BONE),
                                           int(TissueCode.RESORPTION))))


def mix_fractions(table, fractions: dict, mode: str, shape: tuple[int, ...]):
    """Rule of mixtures over tissue volume fractions (:data:`FRACTION_NAMES` -> array):
    E and nu linear, k linear or log-linear (``mode``), with the per-code values of
    ``table`` (E, nu, k, ...); returns ``(E, nu, k)`` of ``shape``."""
    E, nu, k = table[:3]
    Em = np.zeros(shape)
    num = np.zeros(shape)
    km = np.zeros(shape)
    for name, code in FRACTION_CODES.items():
        w = fractions[name]
        Em += w * E[code]
        num += w * nu[code]
        km += w * (np.log(k[code]) if mode == "log" else k[code])
    return Em, num, (np.exp(km) if mode == "log" else km)


def element_materials(table, region: np.ndarray, regulated: np.ndarray, f: np.ndarray,
                      history: TissueHistory, mode: str,
                      fractions: dict | None = None) -> dict[str, np.ndarray]:
    """The day's element properties: fixed tissues by region (cortical bone, marrow,
    granulation tissue elsewhere); in the ``regulated`` elements the rule of mixtures
    between granulation tissue and the smoothed differentiated tissue of ``history``
    with the cell fraction ``f`` or, given the cell model's tissue ``fractions``, over
    those. ``table``: per-code (E MPa, nu, k mm^4/(N s), porosity); ``mode``: the
    permeability mixing (:data:`PERM_MIXING`). Returns ``E, nu, perm, porosity`` by name
    (the arguments of :class:`~tcallus.poro.assembly.ElementMaterials`)."""
    E, nu, k, phi = table
    base = np.full(region.shape, int(TissueCode.GRANULATION))
    base[region == geo.CORTEX] = int(TissueCode.CORTICAL_BONE)
    base[region == geo.MARROW] = int(TissueCode.MARROW)
    Ee, nue, ke, phie = E[base], nu[base], k[base], phi[base]
    R = regulated
    if fractions is not None:  # tissues follow the model's own cells
        Em, num, km = mix_fractions(table, fractions, mode, region.shape)
        return dict(E=np.where(R, Em, Ee), nu=np.where(R, num, nue),
                    perm=np.where(R, km, ke), porosity=phie)
    Et, nut, kt = (a.reshape(region.shape) for a in history.mean_properties(mode))
    g = int(TissueCode.GRANULATION)
    Ee = np.where(R, mix(E[g], Et, f), Ee)
    nue = np.where(R, mix(nu[g], nut, f), nue)
    ke = np.where(R, mix(k[g], kt, f, mode), ke)
    return dict(E=Ee, nu=nue, perm=ke, porosity=phie)
