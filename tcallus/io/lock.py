"""One writer per run folder: an exclusive OS advisory lock (``flock``).

Every writer of a run folder (``tcallus run --out``, ``tcallus run --resume``,
a sweep case) holds ``DIR/.tcallus.lock`` while it writes. The lock belongs to
the open file: the kernel releases it when the process ends in any way (even
SIGKILL), so a killed run never leaves a stale lock; the file itself stays and
names the last holder (pid, host, start time, command). A second writer stops
at once with :class:`FolderLockedError` naming the holder (or, with
``wait=True``, as the sweep engine asks, waits for it).

Readers (``tcallus plot``, ``tcallus compare``, the sweep's result table) take
no lock: every file of a day is written to a temporary name and renamed.

Re-entrant within one thread: the CLI takes the lock before it opens the
folder's log file, and :func:`~tcallus.io.run_folder.run_to_folder` takes it
again for API callers. Another thread of the same process that asks for a
held folder is refused like another process.
"""
from __future__ import annotations

import contextlib
import datetime
import errno
import json
import logging
import os
import socket
import sys
import threading
import time
from pathlib import Path

from ..errors import InputError

log = logging.getLogger(__name__)

LOCK_NAME = ".tcallus.lock"

_held: dict[str, list] = {}   # resolved folder -> [thread id, depth, file object]
_held_guard = threading.Lock()


class FolderLockedError(InputError):
    """Another process (or thread) is writing this run folder."""

    def __init__(self, folder: Path, holder: dict):
        self.folder = Path(folder)
        self.holder = holder
        who = ", ".join(f"{k} {holder[k]}" for k in ("pid", "host", "started") if holder.get(k))
        cmd = holder.get("command")
        super().__init__(
            f"run folder {folder} is being written by another tcallus process "
            f"({who or 'holder unknown'}{'; ' + cmd if cmd else ''}); wait for it to end or "
            "stop it, or choose another --out")


def read_holder(folder: Path) -> dict:
    """The holder record in ``folder``'s lock file ({} if none or unreadable)."""
    try:
        text = (Path(folder) / LOCK_NAME).read_text()
        rec = json.loads(text) if text.strip() else {}
        return rec if isinstance(rec, dict) else {}
    except (OSError, ValueError):
        return {}


def _flock(fh, blocking: bool) -> bool:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no advisory locks, no protection
        return True
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        return True
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        raise


@contextlib.contextmanager
def folder_lock(folder: Path, *, command: str = "", wait: bool = False, on_wait=None):
    """Hold the exclusive writer lock of ``folder`` (created if missing).

    ``wait=False``: raise :class:`FolderLockedError` at once if another
    process holds it; ``wait=True``: call ``on_wait()`` once, then block.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"run folder {folder}: cannot create it ({exc.strerror or exc})") from None
    key = str(folder.resolve())
    me = threading.get_ident()
    with _held_guard:
        entry = _held.get(key)
        if entry is not None and entry[0] == me:
            entry[1] += 1
            reentrant = True
        else:
            reentrant = False
    if reentrant:
        try:
            yield
        finally:
            with _held_guard:
                _held[key][1] -= 1
        return
    if entry is not None:  # another thread of this process
        raise FolderLockedError(folder, {"pid": os.getpid(), "host": socket.gethostname(),
                                         "command": "another thread of this process"})
    try:
        fh = open(folder / LOCK_NAME, "a+")
    except OSError as exc:
        raise InputError(f"run folder {folder}: cannot create its lock file "
                         f"({exc.strerror or exc})") from None
    try:
        if not _flock(fh, blocking=False):
            if not wait:
                holder = {}
                for _ in range(20):  # the holder writes its record right after locking
                    holder = read_holder(folder)
                    if holder:
                        break
                    time.sleep(0.05)
                raise FolderLockedError(folder, holder)
            if on_wait is not None:
                on_wait()
            _flock(fh, blocking=True)
        record = {"pid": os.getpid(), "host": socket.gethostname(),
                  "started": datetime.datetime.now().isoformat(timespec="seconds"),
                  "command": command or " ".join(sys.argv)}
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps(record) + "\n")
        fh.flush()
        with _held_guard:
            _held[key] = [me, 1, fh]
        log.debug("locked %s", folder)
        try:
            yield
        finally:
            with _held_guard:
                _held.pop(key, None)
    finally:
        fh.close()  # releases the flock


