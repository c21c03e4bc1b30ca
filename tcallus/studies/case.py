"""One case of a study: one case into its own run folder, in a worker process.

:func:`run_case` is the task the study runner (:mod:`tcallus.studies.runner`)
submits, for ``tcallus sweep`` and ``tcallus reproduce``. It runs in a worker
of the local process pool or of Dask (or directly, for a serial run), and

* initialises Taichi once per process (:func:`ensure_runtime`);
* takes the run folder's writer lock (:mod:`tcallus.io.lock`, the one
  ``tcallus run`` takes; ``flock``: the operating system drops it when a
  process dies), waiting for a holder, so a case is never written by two
  processes, e.g. a retry while an orphaned worker still runs;
* looks at the folder (:func:`folder_state`): a finished run of the same
  configuration is skipped, a killed or failed one with a checkpoint is
  resumed (:func:`~tcallus.io.run_folder.run_to_folder` with
  ``resume=True``: no day is duplicated), anything else is cleared and
  restarted;
* records each attempt (worker, pid, start, seconds, status, error) in
  ``sweep_case.json`` next to the run's own files;
* catches any error of the run and returns it as ``status = "failed"``, so
  one bad case never stops the sweep;
* stops after the day in progress when the client sets the sweep's stop
  event (the client got SIGINT/SIGTERM/SIGHUP): ``status = "interrupted"``,
  resumable like any interrupted run.

Start and end of each attempt are posted to the client (the progress bar's
"running" count): as Dask events on topic :data:`TOPIC`, or on the local
pool's queue (:func:`set_local_channel`).
"""
from __future__ import annotations

import contextlib
import datetime
import json
import logging
import os
import shutil
import socket
import time
import traceback
from pathlib import Path

from ..config.hashing import stored_hash_matches
from ..io.lock import LOCK_NAME, folder_lock

log = logging.getLogger(__name__)

TOPIC = "tcallus-sweep"
CASE_RECORD = "sweep_case.json"
LOCK = LOCK_NAME  # the run folder's writer lock, kept by clear_run


def ensure_runtime(arch: str = "cpu", threads: int | None = 1) -> None:
    """Initialise Taichi in this process unless already done with these settings.

    ``threads`` (a study worker's share of the cores; None: the caller's
    process, left as it is) is also the direct solver's processes unless the
    case's ``solver.processes`` sets them, and with 1 turns the background writer
    off, as ``--no-background-writer`` would for ``tcallus run``
    (:func:`tcallus.runtime.set_overrides`)."""
    from .. import runtime

    runtime.init(arch=arch, threads=threads)
    if threads is not None:
        runtime.set_overrides(background=threads > 1, share=threads)


def _folder_config_hash(folder: Path) -> str | None:
    """The hash of the folder's config.toml, read with the current schema
    (:func:`tcallus.config.load_run_config`: renamed keys migrated, keys added
    since at their defaults); None if it is unreadable."""
    from ..config import ConfigError, load_run_config

    try:
        return load_run_config(folder / "config.toml").hash()
    except (ConfigError, OSError):
        return None


def folder_state(folder: Path, config_hash: str) -> str:
    """What a case folder holds, for the configuration of hash ``config_hash``.

    ``new``: no run yet. ``finished``: a finished run of this configuration
    (skipped). ``resumable``: a killed (status running) or failed run of this
    configuration with a checkpoint. ``restart``: an unfinished run without
    a usable checkpoint (killed before day 0 ended). ``changed``: a run of
    another configuration (the sweep file changed).

    A folder's configuration is the hash recomputed from its config.toml
    (:mod:`tcallus.config.hashing`); the hashes stored in its summary.json and
    checkpoint must agree with it when they are of the current format, and
    are not compared when they are older (a folder written before the format
    was recorded), so a folder of an older tcallus is still recognised.
    """
    from ..io.checkpoint import CHECKPOINT, CheckpointError, checkpoint_config_hash

    folder = Path(folder)
    has_run = any((folder / n).exists() for n in ("config.toml", "history.csv", "summary.json",
                                                   str(CHECKPOINT)))
    if not has_run:
        return "new"
    h = _folder_config_hash(folder)
    if h is not None and h != config_hash:
        return "changed"
    summary = read_summary(folder)
    if h == config_hash and summary.get("status") == "finished" and stored_hash_matches(
            summary.get("config_hash"), summary.get("config_hash_format"), config_hash):
        return "finished"
    if h == config_hash and (folder / CHECKPOINT).exists():
        try:
            if stored_hash_matches(*checkpoint_config_hash(folder), config_hash):
                return "resumable"
        except (CheckpointError, KeyError, ValueError, OSError):
            pass
    return "restart"


def read_summary(folder: Path) -> dict:
    try:
        return json.loads((Path(folder) / "summary.json").read_text())
    except (OSError, ValueError):
        return {}


def read_record(folder: Path) -> dict:
    """``sweep_case.json``: ``{"case": name, "attempts": [...]}`` (empty if none)."""
    try:
        rec = json.loads((Path(folder) / CASE_RECORD).read_text())
        if isinstance(rec, dict) and isinstance(rec.get("attempts"), list):
            return rec
    except (OSError, ValueError):
        pass
    return {"attempts": []}


def write_record(folder: Path, record: dict) -> None:
    from ..io.writers import atomic_write_text

    atomic_write_text(Path(folder) / CASE_RECORD, json.dumps(record, indent=2) + "\n")


def _now() -> str:
    return datetime.datetime.now().isoformat(timespec="seconds")


def clear_run(folder: Path) -> None:
    """Remove a run's files from ``folder`` (keeps the lock and the attempt record)."""
    for p in Path(folder).iterdir():
        if p.name in (LOCK, CASE_RECORD):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


@contextlib.contextmanager
def case_lock(folder: Path, on_wait=None):
    """The run folder's writer lock (:func:`tcallus.io.lock.folder_lock`), waiting for a holder."""
    with folder_lock(folder, wait=True, on_wait=on_wait, command="tcallus sweep case"):
        yield


#: the local process pool's stop event and event queue (:func:`set_local_channel`)
_LOCAL: dict = {"stop": None, "events": None}


def set_local_channel(stop=None, events=None) -> None:
    """In a worker of the local process pool (:mod:`tcallus.studies.runner`): the
    ``multiprocessing`` Event that stops the cases and the Queue that takes the
    start/end events (in a Dask worker these are a Dask Event and Dask events)."""
    _LOCAL.update(stop=stop, events=events)


def stop_checker(event_name: str | None, every: float = 1.0):
    """``should_stop`` for :func:`~tcallus.io.run_folder.run_to_folder` in a worker:
    SIGTERM once the client has set the stop event: the local pool's
    ``multiprocessing`` Event, or the Dask ``Event`` ``event_name`` (checked at
    most every ``every`` seconds); None outside a worker."""
    import signal

    if _LOCAL["stop"] is not None:
        is_set = _LOCAL["stop"].is_set
    elif not event_name or _worker() is None:
        return None
    else:
        from distributed import Event

        is_set = Event(event_name).is_set
    last = [0.0, False]

    def should_stop():
        now = time.monotonic()
        if not last[1] and now - last[0] >= every:
            last[0] = now
            with contextlib.suppress(Exception):  # the client is gone: keep running
                last[1] = bool(is_set())
        return int(signal.SIGTERM) if last[1] else None

    return should_stop


@contextlib.contextmanager
def _case_log(folder: Path):
    """The tcallus log of the run into ``folder/tcallus.log``, as ``tcallus run`` writes it."""
    logger = logging.getLogger("tcallus")
    fh = logging.FileHandler(Path(folder) / "tcallus.log")
    fh.setLevel(logging.INFO)
    fh.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    old = logger.level
    logger.setLevel(logging.INFO)
    logger.addHandler(fh)
    try:
        yield
    finally:
        logger.removeHandler(fh)
        logger.setLevel(old)
        fh.close()


def _worker():
    if _LOCAL["stop"] is not None:  # a worker of the local pool, not of Dask
        return None
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def _post(msg: dict) -> None:
    if _LOCAL["events"] is not None:
        with contextlib.suppress(Exception):
            _LOCAL["events"].put(msg)
        return
    w = _worker()
    if w is not None:
        with contextlib.suppress(Exception):
            w.log_event(TOPIC, msg)


def run_case(payload: dict) -> dict:
    """Run one case (the Dask task).

    ``payload``: ``case`` (name), ``folder`` (absolute path), ``config`` (the
    case's :meth:`Config.to_dict`), ``arch``, ``threads`` (Taichi, this
    process), ``command_line`` and ``rerun_changed`` (clear a folder holding
    another configuration instead of failing); for a case run in the
    caller's process: ``init_runtime`` (False: use this process's Taichi
    runtime), ``quiet`` (False: the run's progress) and ``raise_interrupt``
    (re-raise a signal's ``KeyboardInterrupt`` once the attempt is recorded).

    Returns ``{"case", "status": finished|failed, "action":
    skipped|ran|resumed|restarted, "error", "seconds", "worker", "pid",
    "summary"}``; never raises for a failure of the run itself.
    """
    from ..config import Config

    t0 = time.perf_counter()
    name = payload["case"]
    folder = Path(payload["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    w = _worker()
    where = {"worker": getattr(w, "address", None), "host": socket.gethostname(), "pid": os.getpid()}
    out = {"case": name, "status": "failed", "action": None, "error": None, "seconds": 0.0,
           "summary": {}, **where}
    should_stop = stop_checker(payload.get("stop_event"), every=0.0)
    if should_stop is not None and should_stop():  # the sweep was stopped before this case began
        out.update(status="interrupted", action="not started")
        return out
    should_stop = stop_checker(payload.get("stop_event"))
    with case_lock(folder, on_wait=lambda: _post({"case": name, "event": "waiting", **where})):
        config = Config.from_dict(payload["config"])
        h = config.hash()
        state = folder_state(folder, h)
        if state == "finished":
            out.update(status="finished", action="skipped", summary=read_summary(folder))
            return out
        if state == "changed" and not payload.get("rerun_changed", False):
            out.update(action="skipped", error=f"{folder} holds a run of another configuration "
                       "(the sweep changed); rerun with --rerun-changed to replace it")
            return out
        if state in ("restart", "changed"):
            clear_run(folder)
        action = {"resumable": "resumed", "new": "ran"}.get(state, "restarted")
        record = read_record(folder)
        record["case"] = name
        for a in record["attempts"]:  # attempts whose process died without a word
            if a.get("status") == "running":
                a["status"] = "interrupted"
        attempt = {"started": _now(), **where, "action": action, "status": "running",
                   "seconds": None}
        record["attempts"].append(attempt)
        write_record(folder, record)
        _post({"case": name, "event": "start", "action": action, **where})
        status, error, summary, interrupt = "failed", None, {}, None
        try:
            if payload.get("init_runtime", True):
                ensure_runtime(payload.get("arch") or config.runtime.arch, payload.get("threads", 1))
            with _case_log(folder):
                summary = _run(config, folder, payload, resume=state == "resumable",
                               should_stop=should_stop)
            status = summary.get("status", "failed")
            error = summary.get("error")
        except KeyboardInterrupt as exc:  # the sweep was stopped (SIGTERM/SIGINT at the client)
            status, summary, interrupt = "interrupted", read_summary(folder), exc
            log.info("case %s interrupted after day %s", name, summary.get("days_run"))
        except Exception as exc:  # noqa: BLE001 - recorded and returned: the sweep goes on
            error = f"{type(exc).__name__}: {exc}"
            summary = read_summary(folder)
            log.info("case %s failed: %s", name, error)
            with contextlib.suppress(OSError):
                with open(folder / "tcallus.log", "a") as fh:
                    fh.write(traceback.format_exc())
        seconds = time.perf_counter() - t0
        attempt.update(finished=_now(), seconds=round(seconds, 3), status=status, error=error)
        write_record(folder, record)
        _post({"case": name, "event": "end", "status": status, **where})
        if interrupt is not None and payload.get("raise_interrupt"):
            raise interrupt  # in the caller's process: the caller stops too
        out.update(status=status, action=action, error=error, seconds=seconds, summary=summary)
        return out


def _run(config, folder: Path, payload: dict, resume: bool, should_stop=None) -> dict:
    from ..io.checkpoint import CheckpointError
    from ..io.run_folder import run_to_folder

    kw = dict(command_line=payload.get("command_line", ""), quiet=payload.get("quiet", True),
              label=payload["case"],
              should_stop=should_stop)
    if resume:
        try:
            return run_to_folder(config, folder, resume=True, **kw).summary
        except CheckpointError as exc:  # unreadable checkpoint: start the case again
            log.warning("case %s: %s; restarting it", payload["case"], exc)
            clear_run(folder)
    return run_to_folder(config, folder, **kw).summary
