"""Error classes shared by the command line, the run folder and the model.

The command line maps them to exit codes (``tcallus.cli``):

* :class:`InputError` (bad configuration, a run folder that cannot be used as
  asked, a folder locked by another writer, a predicted cost beyond what the
  run can do): exit 2, one line naming the key or folder and what is allowed;
* a failed run (solver, simulation, run-folder I/O): exit 1;
* :class:`RunInterrupted` (SIGINT, SIGTERM, SIGHUP): exit 128 + signal number;
* anything else is an internal error (a bug): exit 70, one line naming the
  log file that holds the traceback.
"""
from __future__ import annotations

import signal


class InputError(ValueError):
    """What the user asked for cannot be done as given (exit 2)."""


class RunInterrupted(KeyboardInterrupt):
    """The run was asked to stop by a signal (SIGINT, SIGTERM or SIGHUP).

    A ``KeyboardInterrupt`` so that every ``except Exception`` lets it pass
    and cleanup code written for Ctrl-C runs unchanged.
    """

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}")


def signal_of(exc: BaseException) -> int:
    """The signal number of an interrupt (SIGINT for a plain KeyboardInterrupt)."""
    return getattr(exc, "signum", int(signal.SIGINT))
