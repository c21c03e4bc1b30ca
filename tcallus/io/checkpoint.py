"""Checkpoints of the daily loop: the state after each finished day.

``state/checkpoint.npz`` holds every named array of the
:class:`~tcallus.healing.simulation.HealingState` under its own name (the cell
model's, e.g. ``cells``, and the tissue history's, ``history.*``), the scalar
bookkeeping (day, IFS and fraction logs, bridging day) and the hash of the
resolved config with its format (:mod:`tcallus.config.hashing`; checkpoints
written before the format was recorded hold a hash of every key, which is not
compared: the folder's config.toml decides). Arrays are saved and restored by
name, without per-field code; a checkpoint whose arrays do not match the model
(another cell model, grid or smoothing window) is refused with a message
naming them.

It is written atomically (temporary file + rename) after the day's history row
and fields, so after a crash at any moment the folder holds a consistent last
finished day; rows or fields of a later, unfinished day are dropped on resume.

Format 2 (named state arrays); checkpoints of format 1 (before the cell-model
seam) are refused: rerun those folders.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..config.hashing import HASH_FORMAT
from ..errors import InputError
from ..healing.simulation import RESERVED_NAMES, HealingState
from .writers import atomic_write_bytes

CHECKPOINT = Path("state") / "checkpoint.npz"
FORMAT_VERSION = 2
#: the checkpoint's entries that are not state arrays
META_NAMES = (*RESERVED_NAMES, "config_hash_format")


class CheckpointError(InputError):
    """A checkpoint is missing, corrupt or belongs to another configuration or model."""


def checkpoint_arrays(state: HealingState, config_hash: str) -> dict:
    """The arrays of a checkpoint of ``state``: copies, so that they can be
    written while the next day changes the state."""
    arrays = {name: np.array(a, copy=True) for name, a in state.arrays.items()}
    arrays.update(
        format_version=np.array(FORMAT_VERSION), day=np.array(state.day),
        ifs_log=np.asarray(state.ifs_log, dtype=float).copy(),
        fraction_log=np.asarray(state.fraction_log, dtype=float).reshape(len(state.fraction_log), -1).copy(),
        bridged_day=np.array(-1 if state.bridged_day is None else state.bridged_day),
        config_hash=np.array(config_hash), config_hash_format=np.array(HASH_FORMAT),
    )
    return arrays


def write_checkpoint(folder: Path, arrays: dict) -> Path:
    """Write :func:`checkpoint_arrays` output atomically."""
    path = Path(folder) / CHECKPOINT
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return path


def checkpoint_config_hash(folder: Path) -> tuple[str, int | None]:
    """The config hash stored in the folder's checkpoint and its format (None:
    written before the format was recorded, tcallus <= 7558555)."""
    path = Path(folder) / CHECKPOINT
    with _open(path) as z:
        fmt = int(z["config_hash_format"]) if "config_hash_format" in z.files else None
        return str(z["config_hash"]), fmt


def _open(path: Path):
    if not path.exists():
        raise CheckpointError(f"{path}: no checkpoint (the run finished no day, or this is not "
                              "a tcallus run folder)")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:  # zip/npy corruption
        raise CheckpointError(f"{path}: corrupt checkpoint ({exc})") from None


def restore_arrays(state: HealingState, saved, where: str) -> None:
    """Copy ``saved`` (name -> array, e.g. an open npz) into ``state.arrays`` in place.

    The names, shapes and dtypes must be those of ``state`` (the model's);
    otherwise :class:`CheckpointError` names what differs.
    """
    names = set(saved) - set(META_NAMES)
    want = set(state.arrays)
    if names != want:
        parts = []
        if want - names:
            parts.append(f"lacks {', '.join(sorted(want - names))}")
        if names - want:
            parts.append(f"has {', '.join(sorted(names - want))} that this model does not")
        raise CheckpointError(f"{where}: the checkpoint's state arrays do not match the model "
                              f"({'; '.join(parts)}): it was written by another cell model or "
                              "tcallus version")
    for name, own in state.arrays.items():
        a = np.asarray(saved[name])
        if a.shape != own.shape or a.dtype != own.dtype:
            raise CheckpointError(f"{where}: state array {name!r} is {a.dtype} {a.shape} in the "
                                  f"checkpoint, {own.dtype} {own.shape} in the model (another grid, "
                                  "smoothing window or cell model)")
        own[...] = a


def load_checkpoint(folder: Path, sim) -> HealingState:
    """State of the last finished day, on ``sim``'s grid and model."""
    path = Path(folder) / CHECKPOINT
    with _open(path) as z:
        try:
            version = int(z["format_version"])
            if version != FORMAT_VERSION:
                raise CheckpointError(f"{path}: checkpoint format {version} is not supported "
                                      f"(expected {FORMAT_VERSION}; it was written by an older "
                                      "tcallus: rerun the case)")
            state = sim.initial_state()
            restore_arrays(state, {k: z[k] for k in z.files}, str(path))
            state.day = int(z["day"])
            state.ifs_log = [float(x) for x in z["ifs_log"]]
            state.fraction_log = [np.array(r) for r in z["fraction_log"]]
            b = int(z["bridged_day"])
            state.bridged_day = None if b < 0 else b
        except CheckpointError:
            raise
        except Exception as exc:
            raise CheckpointError(f"{path}: corrupt checkpoint ({type(exc).__name__}: {exc})") from None
    if len(state.ifs_log) != state.day + 1:
        raise CheckpointError(f"{path}: inconsistent checkpoint (day {state.day}, "
                              f"{len(state.ifs_log)} logged days)")
    return state
