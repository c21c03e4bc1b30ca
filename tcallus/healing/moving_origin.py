"""The moving cell origin (``cells.moving_origin = true``): the source follows the callus.

Lacroix & Prendergast (2002, section 4) note "that the cell origin moves as the
callus resorbs". The rule here, re-evaluated at the start of each day from the
regulation rule's tissue of the previous day (the last row pushed to the tissue
history, ``history.codes`` at ``history.head - 1``):

1. *resorbed*: callus elements (gap, internal, external callus) whose last code
   is RESORPTION;
2. *surrounding soft tissue*: the void next to the model (the muscle; the
   grid's outer radial edge and inactive elements) together with every
   resorbed element connected to it by faces through resorbed elements;
3. the soft-tissue origin of the day: the non-resorbed callus elements with a
   face on the surrounding soft tissue.

Without resorption (and on day 0) this is the fixed soft-tissue layer of paper
Fig. 5 (tested). The periosteal and marrow layers are attached to the cortex and
the marrow, which do not move: they stay as they are. So the rule changes the
"soft_tissue" and "all" origins only. If the whole callus next to the
surrounding tissue resorbs, the layer moves inward to the next non-resorbed
elements; with no callus left, no soft-tissue source remains.
"""
from __future__ import annotations

import numpy as np

from . import geometry as geo
from .tissues import TissueCode

CALLUS = (geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS)
#: 4-connectivity (face neighbours): scipy.ndimage.generate_binary_structure(2, 1)
_FACES = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def last_codes(arrays) -> np.ndarray | None:
    """The tissue codes of the last day pushed to the tissue history (flat), or None."""
    count = int(arrays["history.count"])
    if count == 0:
        return None
    codes = arrays["history.codes"]
    return codes[(int(arrays["history.head"]) - 1) % codes.shape[0]]


def soft_tissue_layer(region: np.ndarray, active: np.ndarray,
                      codes: np.ndarray | None) -> np.ndarray:
    """Non-resorbed callus elements facing the surrounding soft tissue (rule above).

    ``region``: region codes (nr, nz); ``active``: the grid's active elements;
    ``codes``: the last tissue codes (flat or (nr, nz)) or None (no day yet).
    """
    from scipy import ndimage  # here, not at import: the config loads this module

    callus = np.isin(region, CALLUS)
    resorbed = np.zeros_like(callus)
    if codes is not None:
        resorbed = callus & (np.asarray(codes).reshape(region.shape) == int(TissueCode.RESORPTION))
    # pad one column of "outside" beyond the outer radius (r = r_max edge)
    outside = np.zeros((region.shape[0] + 1, region.shape[1]), dtype=bool)
    outside[:-1] = ~active
    outside[-1] = True
    soft = outside.copy()
    soft[:-1] |= resorbed
    lab, _ = ndimage.label(soft, structure=_FACES)
    keep = np.unique(lab[outside & (lab > 0)])
    surround = np.isin(lab, keep[keep > 0])
    near = ndimage.binary_dilation(surround, structure=_FACES)[:-1]
    return callus & ~resorbed & active & near


def origin_source(geometry, origin: str, codes: np.ndarray | None) -> np.ndarray:
    """The day's source mask for ``origin`` with the moving soft-tissue layer."""
    masks = geometry.origin_masks
    if origin not in ("soft_tissue", "all"):
        return masks[origin]
    layer = soft_tissue_layer(geometry.region, geometry.grid.active, codes)
    if origin == "soft_tissue":
        return layer
    return layer | masks["periosteum"] | masks["marrow"]
