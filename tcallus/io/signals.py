"""Signals of the command line: SIGINT, SIGTERM and SIGHUP all end a run the same way.

:func:`install` (called by entry points only, never at import) makes each of
them raise :class:`~tcallus.errors.RunInterrupted` in the main thread, so the
run loop drops the day in flight, keeps every finished day, writes
``"status": "interrupted"`` and the CLI exits with 128 + the signal number
(130, 143, 129). The first signal is handled; the handlers are then reset to
the system defaults, so a second one ends the process at once (a cleanup that
hangs can still be stopped).
"""
from __future__ import annotations

import logging
import signal
import threading

from ..errors import RunInterrupted

log = logging.getLogger(__name__)

HANDLED = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
                if s is not None)


def _defaults() -> None:
    for s in HANDLED:
        signal.signal(s, signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL)


def _handler(signum, frame):  # noqa: ARG001 - signal API
    _defaults()
    log.warning("received %s: stopping after the finished days", signal.Signals(signum).name)
    raise RunInterrupted(signum)


def install() -> bool:
    """Route SIGINT/SIGTERM/SIGHUP to :class:`RunInterrupted` (main thread only;
    returns False elsewhere, where Python cannot set handlers)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    for s in HANDLED:
        signal.signal(s, _handler)
    return True


def restore() -> None:
    """Back to the system defaults (tests, embedding callers)."""
    if threading.current_thread() is threading.main_thread():
        _defaults()
