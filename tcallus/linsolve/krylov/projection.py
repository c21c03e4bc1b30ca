"""The projection warm start of a sequence of solves with one matrix (Fischer 1998).

The history holds earlier solutions Y and their products W = A Y, W orthonormal; a new
start x is corrected by the minimal-residual combination, x + Y (W^T (b - A x)). Used
by ``mg-gmres`` and ``mf-mg`` over the ramp steps of a day (the step matrix is fixed).
"""
from __future__ import annotations

import numpy as np


def remember(W: np.ndarray, Y: np.ndarray, x: np.ndarray, w: np.ndarray, history: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """(W, Y) with the solution ``x`` (``w`` = A x, overwritten) added, orthogonalised
    twice against W; unchanged when A x is 0 or already in the span; the oldest entry
    dropped beyond ``history`` entries."""
    y = x.copy()
    nw0 = np.linalg.norm(w)
    if nw0 == 0:
        return W, Y
    for _ in range(2):
        if W.shape[0]:
            h = W @ w
            w -= h @ W
            y -= h @ Y
    nw = np.linalg.norm(w)
    if nw <= 1e-10 * nw0:
        return W, Y
    if W.shape[0] >= history:  # drop the oldest
        W, Y = W[1:], Y[1:]
    return np.vstack([W, w / nw]), np.vstack([Y, y / nw])
