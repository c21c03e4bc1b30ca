"""What the command-line entry points share: logging set-up and the exit codes.

Used by :mod:`tcallus.cli` (``tcallus ...``) and :mod:`tcallus.sweep.cli`
(``python -m tcallus.sweep.cli``), so neither imports the other's private
names (no import cycle).
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path

log = logging.getLogger("tcallus")


def setup_logging(args, folder: Path | None = None) -> None:
    level = logging.WARNING if getattr(args, "quiet", False) else (
        logging.DEBUG if getattr(args, "verbose", False) else logging.INFO)
    root = logging.getLogger()
    root.setLevel(logging.DEBUG)
    for h in list(root.handlers):
        root.removeHandler(h)
    sh = logging.StreamHandler(sys.stderr)
    sh.setLevel(level)
    sh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%H:%M:%S"))
    root.addHandler(sh)
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fh = logging.FileHandler(folder / "tcallus.log")
        except OSError as exc:
            raise ValueError(f"run folder {folder}: cannot create or write it "
                             f"({exc.strerror or exc})") from None
        fh.setLevel(logging.DEBUG if getattr(args, "verbose", False) else logging.INFO)
        fh.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
        root.addHandler(fh)
    for noisy in ("matplotlib", "PIL"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def run_handler(args) -> int:
    """Run the parsed subcommand ``args.fn(args)`` and map its failures to exit
    codes: 1 for a failed run (solver, simulation, run-folder I/O), 2 for bad
    input, 130 on Ctrl-C; a one-line message instead of a traceback."""
    try:
        return args.fn(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - one clear line instead of a traceback
        from .healing.runner import RunIOError
        from .healing.simulation import SimulationError
        from .linsolve.base import SolverError

        if isinstance(exc, (SolverError, SimulationError, RunIOError)):
            print(f"tcallus: run failed: {exc}", file=sys.stderr)
            log.debug("details", exc_info=True)
            return 1
        if isinstance(exc, (ValueError, KeyError, OSError)):
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            print(f"tcallus: error: {msg}", file=sys.stderr)
            log.debug("details", exc_info=True)
            return 2
        raise
