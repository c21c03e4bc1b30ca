"""What the subcommands share: the config and compute flags, logging set-up,
the exit codes and the handler that maps a subcommand's end to one.

Exit codes: 0 done; :data:`EXIT_FAILED` (1) the run failed (solver,
simulation, writing the run folder); :data:`EXIT_INPUT` (2) bad input
(:class:`~tcallus.errors.InputError`: a config key, a folder that cannot be
used or is locked, a predicted cost); 128 + N stopped by signal N (130
SIGINT, 143 SIGTERM, 129 SIGHUP); :data:`EXIT_INTERNAL` (70) an internal
error, i.e. a bug: one line on stderr that names the log file holding the
traceback (the run's ``tcallus.log``, or ``$TMPDIR/tcallus-crash-*.log``).
"""
from __future__ import annotations

import argparse
import logging
import os
import shlex
import sys
import time
from pathlib import Path

from .. import __version__
from ..errors import InputError

log = logging.getLogger("tcallus")

EXIT_FAILED, EXIT_INPUT, EXIT_INTERNAL = 1, 2, 70


def command_line() -> str:
    return "tcallus " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def add_config_flags(p: argparse.ArgumentParser) -> None:
    """``--preset``, ``--config``, ``--set``: the configuration of a subcommand."""
    from ..config import PRESETS

    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="a named scenario of the paper, applied before --config and --set")
    p.add_argument("--config", type=Path, help="TOML file with config overrides")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config key (repeatable)")


def add_compute_flags(p: argparse.ArgumentParser) -> None:
    """``--arch``, ``--threads``, ``--processes``, ``--no-background-writer``,
    ``-q``, ``-v``: a subcommand that computes. Each compute flag has one
    meaning and overrides its config key for this invocation (not recorded in
    the run's config.toml; :mod:`tcallus.runtime`)."""
    p.add_argument("--arch", default=None, help="Taichi backend: cpu, cuda, vulkan, metal, opengl, gpu")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="CPU threads of the Taichi kernels (runtime.threads; default: all "
                        "cores). Only those: the direct solver's processes are --processes, "
                        "the background writer --no-background-writer")
    p.add_argument("--processes", type=int, default=None, metavar="N",
                   help="processes of the direct solver's elimination tree (solver.processes; "
                        "default 0 = all cores from 20,000 unknowns, i.e. level >= 1, one below)")
    p.add_argument("--no-background-writer", dest="background_writer", action="store_false",
                   default=None,
                   help="write each day's files in the main loop, not on a background thread "
                        "(output.background = false)")
    add_log_flags(p)


def add_log_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def load(args, extra_sets=()):
    """The resolved config of ``--preset``, ``--config``, ``--set`` and ``extra_sets``."""
    from ..config import load_config

    return load_config(args.config, list(args.sets) + list(extra_sets),
                       preset=getattr(args, "preset", None))


def init_runtime(args, config=None) -> None:
    """Taichi on ``--arch`` / ``--threads``, else the config's ``runtime``
    section; ``--processes`` and ``--no-background-writer`` for the run
    (:func:`tcallus.runtime.set_overrides`)."""
    from .. import runtime

    arch = args.arch or (config.runtime.arch if config is not None else "cpu")
    processes = getattr(args, "processes", None)
    for flag, value in (("--threads", args.threads), ("--processes", processes)):
        if value is not None and value < 0:
            raise InputError(f"{flag} {value}: must be >= 0 (0 = all cores)")
    threads = args.threads if args.threads is not None else (
        config.runtime.threads if config is not None else 0)
    threads = threads or None  # 0 = all cores
    runtime.init(arch=arch, threads=threads)
    runtime.set_overrides(processes=processes,
                          background=getattr(args, "background_writer", None))


def setup_logging(args, folder: Path | None = None) -> None:
    """Log lines on stderr (``-q``: warnings only, ``-v``: debug), and into
    ``folder/tcallus.log`` when a run folder is given."""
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
            raise InputError(f"run folder {folder}: cannot create or write it "
                             f"({exc.strerror or exc})") from None
        fh.tcallus_run_log = True  # where an internal error's traceback goes
        fh.setLevel(logging.DEBUG if getattr(args, "verbose", False) else logging.INFO)
        fh.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
        root.addHandler(fh)
    for noisy in ("matplotlib", "PIL"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def _run_logs() -> list:
    return [h for h in logging.getLogger().handlers if getattr(h, "tcallus_run_log", False)]


def report_internal_error(exc: BaseException) -> str:
    """Write the traceback to the run's tcallus.log (or a crash log); return its path."""
    import tempfile
    import traceback

    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    handlers = _run_logs()
    for h in handlers:
        h.flush()
    paths = [h.baseFilename for h in handlers] or [str(
        Path(tempfile.gettempdir()) / f"tcallus-crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log")]
    for path in paths:
        try:
            with open(path, "a") as fh:
                fh.write(f"internal error in tcallus {__version__} ({command_line()}):\n{text}")
            return path
        except OSError:
            continue
    return "(no writable log file)"


def run_handler(args) -> int:
    """Run the parsed subcommand ``args.fn(args)`` with SIGINT/SIGTERM/SIGHUP
    routed to :class:`~tcallus.errors.RunInterrupted` and map its end to an
    exit code (module docstring): one line on stderr instead of a traceback."""
    from ..io import signals

    installed = signals.install()
    try:
        return args.fn(args)
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (tcallus.io.signals)
        import signal

        from ..errors import signal_of

        num = signal_of(exc)
        folder = getattr(args, "_folder", None)
        hint = ""
        if folder is not None and (Path(folder) / "state").exists():
            hint = f"; finished days are kept, continue with: tcallus run --resume {folder}"
        print(f"tcallus: interrupted by {signal.Signals(num).name}{hint}", file=sys.stderr)
        return 128 + num
    except Exception as exc:  # noqa: BLE001 - one clear line instead of a traceback
        from ..healing.simulation import SimulationError
        from ..io.run_folder import RunIOError
        from ..linsolve.base import SolverError

        if isinstance(exc, (SolverError, SimulationError, RunIOError)):
            print(f"tcallus: run failed: {exc}", file=sys.stderr)
            log.debug("details", exc_info=True)
            return EXIT_FAILED
        if isinstance(exc, InputError):
            print(f"tcallus: error: {exc}", file=sys.stderr)
            log.debug("details", exc_info=True)
            return EXIT_INPUT
        path = report_internal_error(exc)
        first = str(exc).splitlines()[0] if str(exc) else ""
        print(f"tcallus: internal error (a bug, please report it): {type(exc).__name__}: "
              f"{first} [traceback in {path}]", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        if installed:
            signals.restore()
