"""Run one healing scenario into a run folder (the ``tcallus run`` job).

Creates the folder layout of :mod:`tcallus.io.writers`, wires the
observers (history, fields, checkpoint, progress) to
:class:`HealingSimulation`, and writes the summary and figures at the end.
The summary's ``status`` is ``running`` while days are being computed,
``finished`` or ``failed`` afterwards, so a half-finished folder is never
mistaken for a result. ``resume=True`` continues a killed or failed run from
its last checkpoint (same history as an uninterrupted run); the folder's
config.toml is read with the current schema (:func:`tcallus.config.load_run_config`:
renamed keys migrated with one logged line each, keys added since at their
defaults), so a folder written by an older tcallus resumes.
"""
from __future__ import annotations

import errno
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..errors import InputError, signal_of
from .preflight import check_run
from ..healing.simulation import HealingSimulation
from ..config.hashing import HASH_FORMAT
from ..runtime import background_writer, current_arch, emulating_device, requested_arch
from .checkpoint import CHECKPOINT, checkpoint_arrays, load_checkpoint, write_checkpoint
from .lock import folder_lock
from .writers import (FieldWriter, HistoryWriter, atomic_write_text, read_history, summarise,
                      write_pvd, write_summary)

log = logging.getLogger(__name__)


class RunFolderError(InputError):
    """The run folder cannot be used as asked (exists, not resumable, config changed)."""


class RunIOError(RuntimeError):
    """Writing the run folder failed during the run (disk full, permissions)."""


@dataclass
class RunOutcome:
    folder: Path
    summary: dict
    rows: list
    simulation: HealingSimulation


class Progress:
    """tqdm bar on a terminal, plain log lines otherwise."""

    def __init__(self, total_days: int, label: str = "", quiet: bool = False, initial: int = 0):
        self.quiet = quiet
        self.label = label
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total_days + 1, initial=initial, desc=label or "healing",
                            unit="day", dynamic_ncols=True)

    def on_day(self, sim, result) -> None:
        r = result.row
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(ifs=f"{r['ifs']:.4f}", its=r["solver_iterations"],
                                 s_day=f"{r['seconds']:.2f}")
        elif not self.quiet:
            log.info("%sday %3d  IFS %.5f  callus bone %.3f  solver its %d  %.2f s",
                     f"[{self.label}] " if self.label else "", r["day"], r["ifs"],
                     r["callus_immature_bone"] + r["callus_mature_bone"],
                     r["solver_iterations"], r["seconds"])

    def close(self):
        if self.bar is not None:
            self.bar.close()


class DayWriter:
    """Writes each finished day's fields (npz, vtu) and then its checkpoint.

    ``background=True``: on one worker thread while the next day is computed
    (at most one day in flight; compression and file writing overlap the
    solver). The checkpoint of a day is still written after its fields, so
    the last checkpoint in the folder always names a day whose files are
    complete, and a killed run resumes from it as before. An error of the
    worker (a full disk) is raised in the main loop at the next day, or at
    :meth:`finish` / :meth:`close`. ``last_day``: the last day whose
    checkpoint is on disk.
    """

    def __init__(self, fields: FieldWriter, folder: Path, config_hash: str, background: bool):
        self.fields = fields
        self.folder = Path(folder)
        self.hash = config_hash
        self.last_day = None
        self._future = None
        self._pool = None
        if background:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="tcallus-writer")

    def on_day(self, sim, result) -> None:
        self._wait()
        write_fields = self.fields.wants(result.day)
        self.fields.remember(sim, result)
        arrays = checkpoint_arrays(result.state, self.hash)  # a snapshot, taken now

        def job():
            if write_fields:
                self.fields.write(sim, result)
            write_checkpoint(self.folder, arrays)
            self.last_day = result.day

        if self._pool is None:
            job()
        else:
            self._future = self._pool.submit(job)

    def _wait(self) -> None:
        fut, self._future = self._future, None
        if fut is not None:
            fut.result()

    def finish(self) -> None:
        """After the last day: wait for it, write its fields if ``every`` skipped them."""
        self._wait()
        self.fields.finish()

    def close(self, raise_errors: bool = True) -> None:
        """Wait for the day in flight (so that it is saved) and stop the worker;
        ``raise_errors=False`` (another error is on its way): only log the
        worker's error."""
        try:
            self._wait()
        except Exception as exc:
            if raise_errors:
                raise
            log.error("writing the last day's files failed: %s", exc)
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None


class StopCheck:
    """Observer that ends the run after a finished day when ``should_stop()``
    returns a signal number (a sweep worker asked to stop by its client: the
    worker's task thread cannot receive the signal itself)."""

    def __init__(self, should_stop):
        self.should_stop = should_stop

    def on_day(self, sim, result) -> None:
        signum = self.should_stop()
        if signum:
            from ..errors import RunInterrupted

            raise RunInterrupted(signum)


def write_figures(folder: Path, sim: HealingSimulation, label: str) -> None:
    """The run's figures from its saved files (:func:`tcallus.plot.replot.replot`:
    the map days and z range from config.toml), and the regions of the model."""
    from ..plot.regions import plot_regions
    from ..plot.replot import replot

    replot(folder, title=label)
    model = sim.geometry.figure_model()  # None: no regions figure (the 3D model)
    if model is not None:
        plot_regions(model, Path(folder) / "figures" / "regions.png",
                     origin=None if sim.origin == "instant" else sim.origin)


def _prepare_resume(config, out: Path, allow_config_change: bool):
    from ..config import load_run_config

    if not (out / "config.toml").exists() or not (out / CHECKPOINT).exists():
        raise RunFolderError(f"--resume {out}: not a resumable run folder (needs config.toml and "
                             f"{CHECKPOINT}); start it with tcallus run --out {out}")
    saved = load_run_config(out / "config.toml")
    if config is None:
        return saved, []
    changes = saved.diff(config)
    if changes and not allow_config_change:
        lines = ", ".join(f"{k}: {a!r} -> {b!r}" for k, (a, b) in list(changes.items())[:8])
        raise RunFolderError(f"--resume {out}: the configuration differs from the run's "
                             f"config.toml ({lines}); resume without --config/--set, or pass "
                             "--allow-config-change to continue with the new values (recorded)")
    return config, changes


def _io_cause(exc: OSError) -> str:
    """What to do about a failed write, from its errno (not always "free space")."""
    code = exc.errno
    if code in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
        return "free space"
    if code in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "make the folder writable"
    if code == errno.ENOENT:
        return ("a file of the folder vanished while it was written (removed by another "
                "process or a cleanup); make sure nothing else touches the folder")
    return "fix the cause"


def run_to_folder(config, out: Path, command_line: str = "", quiet: bool = False,
                  label: str | None = None, simulation: HealingSimulation | None = None,
                  resume: bool = False, allow_config_change: bool = False,
                  should_stop=None) -> RunOutcome:
    """Run ``config`` into folder ``out`` (or continue it with ``resume``).

    ``should_stop``: called after each finished day; a signal number it
    returns ends the run as that signal would (see below).

    Holds the folder's writer lock (:mod:`tcallus.io.lock`) throughout: a
    second writer raises :class:`~tcallus.io.lock.FolderLockedError` before
    touching any file. An interrupt (:class:`~tcallus.errors.RunInterrupted`,
    Ctrl-C, SIGTERM, SIGHUP) keeps the finished days, drops the day in
    flight, writes ``"status": "interrupted"`` with the resume command and is
    re-raised.
    """
    out = Path(out)
    with folder_lock(out, command=command_line):
        return _run_locked(config, out, command_line, quiet, label, simulation, resume,
                           allow_config_change, should_stop)


def _run_locked(config, out: Path, command_line, quiet, label, simulation, resume,
                allow_config_change, should_stop) -> RunOutcome:
    changes = {}
    if resume:
        config, changes = _prepare_resume(config, out, allow_config_change)
    elif (out / "history.csv").exists() or (out / CHECKPOINT).exists():
        raise RunFolderError(f"{out} already holds a run; continue it with --resume {out} "
                             "or choose another --out")
    if simulation is None:
        check_run(config, out)  # an absurd step count, memory or size stops here, before day 0
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise RunFolderError(f"run folder {out}: cannot write there ({exc.strerror or exc})") from None
    header = [f"tcallus {__version__}", f"command: {command_line}" if command_line else "command: (api)"]
    if changes:
        header.append("resumed with changed keys: " + ", ".join(
            f"{k} {a!r} -> {b!r}" for k, (a, b) in changes.items()))
        log.warning("resuming with a changed configuration: %s", changes)
    if not resume or changes:
        atomic_write_text(out / "config.toml", config.to_toml(header_lines=header))
    label = label or config.model.origin
    sim = simulation or HealingSimulation(config)
    state = None
    if resume:
        state = load_checkpoint(out, sim)
        _truncate_to(out, state.day)
        log.info("resuming %s after day %d", out, state.day)
    write_summary(out, {"status": "running", "origin": config.model.origin,
                        "last_finished_day": None if state is None else state.day})
    hist = HistoryWriter(out / "history.csv")
    fw = FieldWriter.from_config(out, config.output)

    # on a worker thread unless output.background = false or --no-background-writer
    writer = DayWriter(fw, out, config.hash(),
                       background=background_writer(config.output.background))
    prog = Progress(config.model.max_days, label=label, quiet=quiet,
                    initial=0 if state is None else state.day + 1)
    t0 = time.perf_counter()
    status, error, interrupt = "failed", None, {}
    try:
        if state is not None and (state.day >= config.model.max_days or sim.settled(state)):
            log.info("run already complete at day %d", state.day)
        else:
            try:
                try:
                    observers = [hist, writer, prog]
                    if should_stop is not None:
                        observers.append(StopCheck(should_stop))
                    state = sim.run(observers, state=state)
                    writer.finish()
                except BaseException:
                    writer.close(raise_errors=False)  # save the day in flight, keep this error
                    raise
                writer.close()
            except OSError as exc:
                last = (writer.last_day if writer.last_day is not None
                        else (None if state is None else state.day))
                raise RunIOError(
                    f"writing the run folder {out} failed ({exc.strerror or exc}"
                    f"{': ' + str(exc.filename) if exc.filename else ''}); "
                    + (f"the last finished day on disk is day {last}" if last is not None
                       else "no day was finished")
                    + f"; {_io_cause(exc)} and continue with: tcallus run --resume {out}") from exc
        status = "finished"
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (tcallus.io.signals)
        import signal

        status = "interrupted"
        interrupt = {"interrupted_by": signal.Signals(signal_of(exc)).name,
                     "resume_command": f"tcallus run --resume {out}"}
        last = writer.last_day if writer.last_day is not None else (
            None if state is None else state.day)
        if last is not None:  # the day in flight: no checkpoint, so no row and no files
            _truncate_to(out, last)
        raise
    except BaseException as exc:
        error = f"{type(exc).__name__}: {exc}" if not str(exc).startswith("day") else str(exc)
        raise
    finally:
        prog.close()
        rows = read_history(out / "history.csv") if (out / "history.csv").exists() else []
        extra = {**sim.parameters_used(),
                 "elements_active": int(sim.grid.n_active), "dofs": int(sim.poro.n_unknowns),
                 "wall_seconds_this_session": time.perf_counter() - t0,
                 "tcallus_version": __version__, "config_hash": config.hash(),
                 "config_hash_format": HASH_FORMAT,
                 "arch": current_arch(), "arch_requested": requested_arch()}
        if emulating_device():
            extra["arch_emulated_device"] = True  # the GPU code paths on the CPU
        if error:
            extra["error"] = error
        extra.update(interrupt)
        if changes:
            extra["resumed_with_changes"] = {k: [a, b] for k, (a, b) in changes.items()}
        bridged = state.bridged_day if state is not None else None
        summary = summarise(rows, bridged, status, extra)
        try:
            write_summary(out, summary)
        except OSError as exc:  # e.g. still no space: the folder keeps status "running"
            log.error("could not write %s/summary.json: %s", out, exc)
    if config.output.figures and rows:
        write_figures(out, sim, label)  # not reached after an interrupt (re-raised above)
    log.info("run %s after day %s", status, summary["days_run"])
    log.debug("summary: %s", {k: v for k, v in summary.items() if k != "error"})
    return RunOutcome(folder=out, summary=summary, rows=rows, simulation=sim)


def _truncate_to(out: Path, day: int) -> None:
    """Drop history rows and field files of days after ``day`` (an unfinished day)."""
    hist = out / "history.csv"
    if hist.exists():
        lines = hist.read_text().splitlines(keepends=True)
        commas = lines[0].count(",")  # a complete row has the header's fields and its newline

        def complete(ln: str) -> bool:
            return ln.endswith("\n") and ln.count(",") == commas and ln.split(",", 1)[0].isdigit()

        keep = [lines[0]] + [ln for ln in lines[1:] if complete(ln) and int(ln.split(",", 1)[0]) <= day]
        atomic_write_text(hist, "".join(keep))
    for sub, ext in (("fields", "npz"), ("vtk", "vtu")):
        for f in set((out / sub).glob("*.tmp*")) | set((out / sub).glob(".*.tmp")):
            f.unlink(missing_ok=True)  # half-written files of the killed day
        for f in (out / sub).glob(f"day_*.{ext}"):
            if f.stem[4:].isdigit() and int(f.stem[4:]) > day:
                f.unlink()
    if (out / "vtk").exists():
        write_pvd(out / "vtk")
