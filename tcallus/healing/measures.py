"""The healing measures of a day: interfragmentary strain, bony bridging, and the
equilibrium (settling) test that ends a run.

* IFS: the interfragmentary strain at peak load, compression positive
  (:meth:`~tcallus.healing.geometry.CallusModel.interfragmentary_strain` of the axial
  displacement, sign flipped);
* bridging: a connected path of bone elements (immature + mature bone fraction >= 0.5)
  joins the cortex to the fracture plane;
* equilibrium: IFS and the region tissue fractions changed less than the
  ``[equilibrium]`` tolerances over its window of days.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from . import geometry as geo


def interfragmentary_strain(geometry, uz: np.ndarray) -> float:
    """IFS (compression positive) of the nodal axial displacement ``uz`` (mm)."""
    return -geometry.interfragmentary_strain(uz)


def callus_fractions(fractions: dict, regulated: np.ndarray) -> dict[str, np.ndarray]:
    """The tissue ``fractions`` (name -> per-element array) on the element grid,
    zero outside the ``regulated`` (callus) elements."""
    return {k: np.where(regulated, v.reshape(regulated.shape), 0.0)
            for k, v in fractions.items()}


def bridged(fractions: dict, regulated: np.ndarray, region: np.ndarray) -> bool:
    """A connected path of bone elements joins the cortex to the fracture plane.

    Bone element: immature + mature bone fraction >= 0.5. Path: 4-connected
    through bone callus elements, starting next to the cortex and reaching
    the symmetry plane z = 0 (first row of elements).
    """
    bone = regulated & ((fractions["immature_bone"] + fractions["mature_bone"]) >= 0.5)
    lab, nlab = ndimage.label(bone | (region == geo.CORTEX))
    if nlab == 0:
        return False
    cortex_labels = set(np.unique(lab[region == geo.CORTEX])) - {0}
    bottom_labels = set(np.unique(lab[:, 0][bone[:, 0]])) - {0}
    return bool(cortex_labels & bottom_labels)


def settled(day: int, ifs_log, fraction_log, equilibrium) -> bool:
    """IFS (``ifs_log``, one value a day) and the region tissue fractions
    (``fraction_log``, one vector a day) changed less than the tolerances of
    ``equilibrium`` (the ``[equilibrium]`` section) over its last ``window_days``
    days (and ``day >= min_days``)."""
    eq = equilibrium
    w = eq.window_days
    if not eq.enabled or day < max(eq.min_days, w) or len(ifs_log) <= w:
        return False
    ifs = np.asarray(ifs_log[-(w + 1):])
    fr = np.asarray(fraction_log[-(w + 1):])
    return bool(np.ptp(ifs) <= eq.ifs_tol and np.max(np.ptp(fr, axis=0)) <= eq.fraction_tol)
