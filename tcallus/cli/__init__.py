"""Command-line interface: ``tcallus run | reproduce | verify | config | plot | sweep | compare | cells-study``.

One module per subcommand group, each registering its parsers:
:mod:`~tcallus.cli.run` (run, reproduce), :mod:`~tcallus.cli.verify`,
:mod:`~tcallus.cli.config` (config, plot), :mod:`~tcallus.cli.sweep`,
:mod:`~tcallus.cli.compare`, :mod:`~tcallus.cli.studies` (cells-study); the
shared flags, logging and exit codes are in :mod:`~tcallus.cli.common`.
Every subcommand that computes takes ``--arch`` and ``--threads`` (Taichi
backend and threads; ``run``, ``reproduce`` and ``cells-study`` also ``--processes`` and
``--no-background-writer``); only this package calls :func:`tcallus.runtime.init`.
"""
from __future__ import annotations

import argparse

from .. import __version__
from . import compare, config, run, studies, sweep, verify
from .common import EXIT_FAILED, EXIT_INPUT, EXIT_INTERNAL, run_handler

__all__ = ["EXIT_FAILED", "EXIT_INPUT", "EXIT_INTERNAL", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tcallus", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"tcallus {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    run.add_parsers(sub)
    verify.add_parsers(sub)
    config.add_parsers(sub)
    sweep.add_parsers(sub)
    compare.add_parsers(sub)
    studies.add_parsers(sub)
    return ap


def main(argv=None) -> int:
    """Entry point; returns the exit code (see :mod:`tcallus.cli.common`)."""
    return run_handler(build_parser().parse_args(argv))
