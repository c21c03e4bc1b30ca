"""Checkpoints of the daily loop: the state after each finished day.

``state/checkpoint.npz`` holds the day, the cell density, the tissue-history
ring buffer, the IFS and fraction logs and the bridging day, plus the hash of
the resolved config. It is written atomically (temporary file + rename) after
the day's history row and fields, so after a crash at any moment the folder
holds a consistent last finished day; rows or fields of a later, unfinished
day are dropped on resume.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import InputError
from .output import atomic_write_bytes
from .simulation import HealingState

CHECKPOINT = Path("state") / "checkpoint.npz"
FORMAT_VERSION = 1


class CheckpointError(InputError):
    """A checkpoint is missing, corrupt or belongs to another configuration."""


def checkpoint_arrays(state: HealingState, config_hash: str) -> dict:
    """The arrays of a checkpoint of ``state``: copies, so that they can be
    written while the next day changes the state."""
    arrays = {f"history_{k}": v for k, v in state.history.state_dict().items()}
    arrays.update(
        format_version=np.array(FORMAT_VERSION), day=np.array(state.day),
        cells=np.array(state.cells, dtype=float),
        ifs_log=np.asarray(state.ifs_log, dtype=float).copy(),
        fraction_log=np.asarray(state.fraction_log, dtype=float).reshape(len(state.fraction_log), -1).copy(),
        bridged_day=np.array(-1 if state.bridged_day is None else state.bridged_day),
        config_hash=np.array(config_hash),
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


def save_checkpoint(folder: Path, state: HealingState, config_hash: str) -> Path:
    return write_checkpoint(folder, checkpoint_arrays(state, config_hash))


def checkpoint_config_hash(folder: Path) -> str:
    path = Path(folder) / CHECKPOINT
    with _open(path) as z:
        return str(z["config_hash"])


def _open(path: Path):
    if not path.exists():
        raise CheckpointError(f"{path}: no checkpoint (the run finished no day, or this is not "
                              "a tcallus run folder)")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:  # zip/npy corruption
        raise CheckpointError(f"{path}: corrupt checkpoint ({exc})") from None


def load_checkpoint(folder: Path, sim) -> HealingState:
    """State of the last finished day, on ``sim``'s grid."""
    path = Path(folder) / CHECKPOINT
    with _open(path) as z:
        try:
            if int(z["format_version"]) != FORMAT_VERSION:
                raise CheckpointError(f"{path}: checkpoint format {int(z['format_version'])} "
                                      f"is not supported (expected {FORMAT_VERSION})")
            state = sim.initial_state()
            cells = np.array(z["cells"])
            if cells.shape != state.cells.shape:
                raise CheckpointError(f"{path}: cell field of shape {cells.shape} does not match "
                                      f"the grid {state.cells.shape}")
            state.cells = cells
            state.day = int(z["day"])
            state.history.load_state_dict({k[len("history_"):]: z[k] for k in z.files
                                           if k.startswith("history_")})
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
