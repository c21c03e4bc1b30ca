"""The day-to-day predictor of the large-strain Newton start, and its memory.

The ramp of a day repeats the ramp steps of the day before (the same forces and
time steps): each step's Newton start is the ramp driver's extrapolation
corrected by the same step's extrapolation error of the day before, when that
has the smaller relative residual. :class:`DayPredictor` keeps, per ramp step
(force, dt), the accepted x, its start and the extrapolation's relative residual,
and stores them in fixed-shape arrays for the checkpoints.
"""
from __future__ import annotations

import logging
from typing import Callable

import numpy as np

from ..formulation import Residual

log = logging.getLogger(__name__)

#: at most this many remembered ramp steps (x and its start, 2 vectors each) for the
#: day-to-day predictor, the least recently solved dropped first
MEMORY_STEPS = 32


def relative_residual(res: Residual, n_u: int) -> float:
    """max(|R_u| / s_u, |R_p| / s_p) (the Newton driver's relative residual)."""
    ru, rp = np.linalg.norm(res.r[:n_u]), np.linalg.norm(res.r[n_u:])
    return float(max(ru / res.scale_u if res.scale_u > 0 else ru,
                     rp / res.scale_p if res.scale_p > 0 else rp))


def step_key(force: float, dt: float) -> tuple:
    """The memory's key of a ramp step to ``force`` (N) over ``dt`` (s)."""
    return (round(float(force), 9), round(float(dt), 12))


class DayPredictor:
    """The memory of the ramp steps and the choice of each step's start.

    ``choice``: [starts from the extrapolation, starts from the corrected one]
    (the formulation's ``stats["predictor_choice"]``)."""

    def __init__(self, choice: list[int]):
        self._memory: dict = {}
        self.choice = choice
        self._guess = None
        self._r_plain = None

    def start(self, guess: np.ndarray, key: tuple, use_memory: bool,
              residual: Callable[[np.ndarray], Residual], n_u: int,
              fails: type[Exception]) -> tuple[np.ndarray, Residual]:
        """(start, its residual): ``guess`` (the ramp driver's extrapolation) or, when
        the step ``key`` was solved before (the same ramp step of the day before) and
        ``use_memory``, ``guess`` plus that step's extrapolation error, whichever has the
        smaller relative residual. The extrapolation's residual is taken as that of the
        day before unless the corrected start is worse than it (then both are evaluated
        today): one residual a step. ``fails``: the error of a start that cannot be
        evaluated (an inverted element): the corrected start is then dropped."""
        plain = np.asarray(guess, dtype=float).copy()
        self._guess = plain
        past = self._memory.get(key) if use_memory else None
        cands = []
        if past is not None:
            x_old, g_old, r_plain_old = past
            cands.append(plain + (x_old - g_old))
            try:
                res = residual(cands[0])
                rel = relative_residual(res, n_u)
            except fails:
                res, rel = None, float("inf")
            log.debug("large strain: start from the day before's error, relative residual "
                      "%.3e (extrapolation the day before %.3e)", rel, r_plain_old)
            if rel <= r_plain_old:
                self._r_plain = r_plain_old
                self.choice[1] += 1
                return cands[0], res
        res_p = residual(plain)  # fails here: as without a memory
        self._r_plain = rel_p = relative_residual(res_p, n_u)
        if cands and rel < rel_p:
            self.choice[1] += 1
            return cands[0], res
        self.choice[0] += 1
        return plain, res_p

    def remember(self, key: tuple, x: np.ndarray) -> None:
        """The step ``key`` accepted at ``x`` (its start: the last :meth:`start`)."""
        self._memory.pop(key, None)
        self._memory[key] = (np.array(x, dtype=float), self._guess, self._r_plain)
        while len(self._memory) > MEMORY_STEPS:  # step cuts add substeps: bounded
            self._memory.pop(next(iter(self._memory)))

    # the memory as named arrays (checkpointed by the daily loop)
    @staticmethod
    def memory_arrays(keys, n: int) -> dict[str, np.ndarray]:
        """Zeroed fixed-shape arrays for the memory of the ramp steps ``keys``
        ((force N, dt s) per step) of n unknowns: ``x`` and ``start`` (steps, n),
        ``residual`` (steps,) and ``valid`` (steps,)."""
        n_steps = len(keys)
        return {"x": np.zeros((n_steps, n)), "start": np.zeros((n_steps, n)),
                "residual": np.zeros(n_steps), "valid": np.zeros(n_steps, dtype=np.int8)}

    def save(self, keys, arrays) -> None:
        """Copy the memory of the ramp steps ``keys`` into ``arrays`` (in place)."""
        for i, (force, dt) in enumerate(keys):
            entry = self._memory.get(step_key(force, dt))
            arrays["valid"][i] = entry is not None
            if entry is not None:
                arrays["x"][i], arrays["start"][i] = entry[0], entry[1]
                arrays["residual"][i] = entry[2]

    def load(self, keys, arrays) -> None:
        """Make the memory exactly that of ``arrays`` (cut substeps are not kept)."""
        self._memory.clear()
        for i, (force, dt) in enumerate(keys):
            if arrays["valid"][i]:
                self._memory[step_key(force, dt)] = (
                    np.array(arrays["x"][i], dtype=float), np.array(arrays["start"][i], dtype=float),
                    float(arrays["residual"][i]))
