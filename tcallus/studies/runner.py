"""The study runner: cases (name, config, folder) into their run folders, on a process pool or Dask.

``tcallus reproduce`` and ``tcallus sweep`` both hand their cases to
:func:`run_cases`. Every case runs as :func:`tcallus.studies.case.run_case`
(the folder lock, skip when finished, resume from a checkpoint, the attempt
record ``sweep_case.json``, errors returned as ``status = "failed"``), on one
of two backends with the same events and results:

``local``
    a pool of spawned worker processes (:mod:`concurrent.futures`), one
    Taichi runtime per worker (``threads`` CPU threads). A worker that dies
    breaks the pool: the pool is started again and the unfinished cases are
    submitted again (each at most ``retries`` times), resuming from their
    checkpoints. Used when ``distributed`` does not import.
``dask``
    a ``dask.distributed`` local cluster, or the cluster at ``scheduler``;
    a worker that dies is replaced by its nanny and Dask runs the task again
    (up to ``retries`` times). Used when Dask imports, or always with a
    ``scheduler``/``client``.

On SIGINT/SIGTERM/SIGHUP (:class:`KeyboardInterrupt` in the caller) both
backends ask the running cases to stop after their day in flight, wait up to
:data:`STOP_GRACE_SECONDS`, report what the cases returned
(``interrupted``) and re-raise.
"""
from __future__ import annotations

import contextlib
import logging
import os
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass

from .case import TOPIC, read_record, run_case, write_record

log = logging.getLogger(__name__)

__all__ = ["StudyCase", "RunnerError", "RunInfo", "StudyProgress", "choose_backend", "run_cases",
           "default_workers", "dask_available", "STOP_GRACE_SECONDS", "BACKENDS"]

BACKENDS = ("auto", "local", "dask")
#: seconds the runner waits for running cases to finish their day after a stop signal
STOP_GRACE_SECONDS = 60.0


class RunnerError(RuntimeError):
    """The backend is not available (Dask missing) or the cluster cannot be reached."""


@dataclass(frozen=True)
class StudyCase:
    """One case of a study: its name, its Config and its run folder."""
    name: str
    config: object  # tcallus.config.Config
    folder: object  # pathlib.Path
    key: str = ""  # a unique task key (Dask); default the name

    def payload(self, **kw) -> dict:
        """The :func:`~tcallus.studies.case.run_case` payload of this case."""
        return {"case": self.name, "folder": str(self.folder), "config": self.config.to_dict(), **kw}


@dataclass
class RunInfo:
    engine: str  # "local process pool", "LocalCluster", the scheduler, "existing client"
    workers: int | None


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def choose_backend(backend: str = "auto", scheduler: str | None = None, client=None) -> str:
    """``local`` or ``dask``: Dask with a scheduler or client or when it imports (``auto``)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: one of {', '.join(BACKENDS)}")
    if scheduler or client is not None or backend == "dask":
        if not dask_available():
            why = f"--scheduler {scheduler}" if scheduler else "the Dask backend"
            raise RunnerError(f"{why} needs Dask: pip install 'tcallus[sweep]' "
                              "(without it, cases run on a local process pool)")
        return "dask"
    if backend == "local":
        return "local"
    return "dask" if dask_available() else "local"


def _cpu_count() -> int:
    try:
        from dask.system import CPU_COUNT  # honours affinity masks and cgroup quotas

        return int(CPU_COUNT)
    except ImportError:
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            return os.cpu_count() or 1


def default_workers(n_cases: int, threads: int = 1) -> int:
    """Worker processes: the usable cores / threads per worker, at most one per case."""
    return max(1, min(int(n_cases), _cpu_count() // max(1, int(threads))))


class StudyProgress:
    """Cases done / failed / running: a tqdm bar on a terminal, log lines otherwise.

    ``start`` and ``end`` may be called from the runner's event thread.
    """

    def __init__(self, total: int, done: int = 0, quiet: bool = False, label: str = "study"):
        self.total, self.quiet = total, quiet
        self.counts = {"finished": done, "failed": 0}
        self.running: set = set()
        self.completed: set = set()
        self._lock = threading.Lock()
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc=label, unit="case", dynamic_ncols=True)
            self._postfix()

    def _postfix(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix(done=self.counts["finished"], failed=self.counts["failed"],
                                 running=len(self.running))

    def start(self, case: str, where: str = "") -> None:
        with self._lock:
            if case in self.completed:
                return
            self.running.add(case)
            self._postfix()
        if self.bar is None and not self.quiet:
            log.info("started %s%s", case, f" on {where}" if where else "")

    def stopped(self, case: str) -> None:
        """The worker is done with ``case`` (its result may not have arrived yet)."""
        with self._lock:
            self.running.discard(case)
            self._postfix()

    def end(self, case: str, status: str, seconds: float | None = None, error: str = "") -> None:
        with self._lock:
            self.running.discard(case)
            self.completed.add(case)
            self.counts[status if status in self.counts else "failed"] += 1
            n = self.counts["finished"] + self.counts["failed"]
            if self.bar is not None:
                self.bar.update(1)
                self._postfix()
        if self.bar is None and not self.quiet:
            took = f" ({seconds:.1f} s)" if seconds else ""
            log.info("[%d/%d] %s %s%s%s  done %d, failed %d, running %d", n, self.total, case,
                     status, took, f": {error}" if error else "", self.counts["finished"],
                     self.counts["failed"], len(self.running))
        elif status != "finished":
            log.warning("%s failed: %s", case, error)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _now() -> str:
    import datetime

    return datetime.datetime.now().isoformat(timespec="seconds")


def mark_lost(folder, error: str) -> None:
    """The task was lost (its worker died too often): record it in sweep_case.json."""
    from pathlib import Path

    folder = Path(folder)
    rec = read_record(folder)
    last = rec["attempts"][-1] if rec["attempts"] else None
    if last is None or last.get("status") != "running":
        last = {"started": None}
        rec["attempts"].append(last)
    last.update(status="failed", error=error, finished=_now())
    folder.mkdir(parents=True, exist_ok=True)
    write_record(folder, rec)


def _lost(name: str, exc: BaseException) -> dict:
    return {"case": name, "status": "failed", "action": "lost", "seconds": None,
            "error": f"{type(exc).__name__}: {exc}"}


def _on_event(progress, msg) -> None:
    if progress is None or not isinstance(msg, dict) or "case" not in msg:
        return
    if msg.get("event") == "start":
        progress.start(msg["case"], msg.get("worker") or f"pid {msg.get('pid')}")
    elif msg.get("event") == "end":
        progress.stopped(msg["case"])
    elif msg.get("event") == "waiting":
        log.info("%s: waiting for another process that still writes its folder", msg["case"])


def run_cases(cases, on_result, *, backend: str = "auto", client=None, scheduler: str | None = None,
              workers: int | None = None, threads: int | None = 1, arch: str | None = None,
              retries: int = 2, rerun_changed: bool = False, command_line: str = "",
              progress=None, dashboard: str | None = None, label: str = "study",
              case_command_line: bool = True, in_process: bool = False, quiet: bool = True,
              own=None) -> RunInfo:
    """Run ``cases`` (:class:`StudyCase`) and call ``on_result(name, result)`` as each ends.

    ``result`` is :func:`~tcallus.studies.case.run_case`'s dict (``status``,
    ``action``, ``error``, ``seconds``, ``summary``, ...), or a ``lost`` one
    when the case's worker died more than ``retries`` times. ``threads``:
    Taichi CPU threads per worker; ``arch``: Taichi backend (default each
    case's ``runtime.arch``). ``progress``: a :class:`StudyProgress` (start
    and stop events of the workers). ``own``: a list that receives the
    objects the caller must close (Dask client and cluster). ``in_process``:
    run the cases one after another in this process, on its Taichi runtime
    (one accelerator), with the run's progress unless ``quiet``; a signal
    then stops the case in flight and is re-raised.
    """
    cases = list(cases)
    kind = choose_backend(backend, scheduler, client)
    payloads = [c.payload(arch=arch, threads=threads, rerun_changed=rerun_changed,
                          command_line=(f"{command_line} (case {c.name})".strip()
                                        if case_command_line else command_line))
                for c in cases]
    if in_process and kind == "local":
        for c, p in zip(cases, payloads):
            on_result(c.name, run_case(dict(p, init_runtime=False, quiet=quiet,
                                            raise_interrupt=True)))
        return RunInfo("this process", 1)
    if kind == "local":
        n = workers or default_workers(len(cases), threads or 1)
        log.info("local process pool: %d worker processes x %s Taichi threads", n, threads)
        _run_local(cases, payloads, on_result, n, retries, progress)
        return RunInfo("local process pool", n)
    own = [] if own is None else own
    if client is None:
        client, objs, n = _start_dask(scheduler, workers, threads or 1, retries, len(cases),
                                      dashboard)
        own.extend(objs)
        engine = scheduler or "LocalCluster"
    else:
        n = len(client.scheduler_info().get("workers", {}))
        engine = "existing client"
    _run_dask(client, cases, payloads, on_result, retries, progress, label)
    return RunInfo(engine, n)


# -- local process pool -----------------------------------------------------------------------
def _init_local_worker(stop, events) -> None:
    """Entry of a pool worker: the sweep's stop event and event queue; SIGINT is the parent's."""
    from .case import set_local_channel

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the cases (stop event)
    set_local_channel(stop, events)


def _run_local(cases, payloads, on_result, n, retries, progress) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed, wait
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    ctx = get_context("spawn")
    stop, events = ctx.Event(), ctx.Queue()
    done = threading.Event()

    def drain():
        while not done.is_set():
            try:
                _on_event(progress, events.get(timeout=0.2))
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):
                return

    th = threading.Thread(target=drain, name="tcallus-study-events", daemon=True)
    th.start()
    tries = {c.name: 0 for c in cases}
    todo = list(zip(cases, payloads))
    try:
        while todo:
            ex = ProcessPoolExecutor(max_workers=min(n, len(todo)), mp_context=ctx,
                                     initializer=_init_local_worker, initargs=(stop, events))
            futs = {}
            again = []
            try:
                futs = {ex.submit(run_case, p): c for c, p in todo}
                for f in as_completed(futs):
                    c = futs[f]
                    try:
                        res = f.result()
                    except BrokenProcessPool as exc:  # a worker died: every running case with it
                        tries[c.name] += 1
                        if tries[c.name] <= retries:
                            log.warning("%s: its worker process died; running it again "
                                        "(%d of %d)", c.name, tries[c.name], retries)
                            again.append(c)
                            continue
                        res = _lost(c.name, exc)
                        mark_lost(c.folder, res["error"])
                    except Exception as exc:  # noqa: BLE001 - e.g. not picklable: recorded
                        res = _lost(c.name, exc)
                        mark_lost(c.folder, res["error"])
                    on_result(c.name, res)
            except KeyboardInterrupt:  # SIGINT/SIGTERM/SIGHUP: stop the cases cleanly
                log.warning("stopping the study: the running cases end after their current day")
                stop.set()
                wait(list(futs), timeout=STOP_GRACE_SECONDS)
                for f, c in futs.items():
                    if f.done() and not f.cancelled() and f.exception() is None:
                        with contextlib.suppress(Exception):
                            on_result(c.name, f.result())
                ex.shutdown(wait=False, cancel_futures=True)
                raise
            ex.shutdown(wait=True)
            order = {c.name: i for i, c in enumerate(cases)}
            todo = sorted(((c, payloads[order[c.name]]) for c in again),
                          key=lambda cp: order[cp[0].name])
    finally:
        done.set()
        th.join(timeout=2)


# -- Dask -------------------------------------------------------------------------------------
def _start_dask(scheduler, workers, threads, retries, n_pending, dashboard=None):
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except OSError as exc:
            raise RunnerError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        n = len(client.scheduler_info().get("workers", {}))
        log.info("connected to %s: %d workers", scheduler, n)
        return client, [client], n
    n = workers or default_workers(n_pending, threads)
    # worker deaths a task survives before Dask gives up on it (KilledWorker)
    with dask.config.set({"distributed.scheduler.allowed-failures": int(retries)}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard)
        client = Client(cluster)
    log.info("local Dask cluster: %d worker processes x %d Taichi threads", n, threads)
    return client, [client, cluster], n


def _stop_dask(client, futures, stop_event, on_result) -> None:
    """Ask every case to stop after its day in flight (Dask ``Event``), wait up to
    :data:`STOP_GRACE_SECONDS`, and report what they returned (``interrupted``)."""
    from distributed import Event, wait

    log.warning("stopping the study: the running cases end after their current day")
    try:
        Event(stop_event, client=client).set()
        wait(list(futures), timeout=STOP_GRACE_SECONDS)
    except Exception as exc:  # noqa: BLE001 - e.g. the grace ran out: cancel the rest
        log.warning("not every case stopped within %.0f s: %s", STOP_GRACE_SECONDS, exc)
    for fut, c in futures.items():
        if fut.status == "finished":
            with contextlib.suppress(Exception):
                on_result(c.name, fut.result())


def _run_dask(client, cases, payloads, on_result, retries, progress, label) -> None:
    from distributed import as_completed

    stop_event = f"tcallus-stop-{label}-{os.getpid()}-{time.time_ns()}"
    subscribed = False
    try:
        client.subscribe_topic(TOPIC, lambda ev: _on_event(
            progress, ev[1] if isinstance(ev, tuple) and len(ev) == 2 else ev))
        subscribed = True
    except Exception as exc:  # noqa: BLE001 - progress without the running count
        log.debug("no worker events: %s", exc)
    futures: dict = {}
    try:
        for i, (c, p) in enumerate(zip(cases, payloads)):
            fut = client.submit(run_case, dict(p, stop_event=stop_event),
                                key=f"tcallus-{label}-{c.key or c.name}", retries=retries,
                                priority=-i, pure=False)
            futures[fut] = c
        for fut in as_completed(list(futures)):
            c = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost task: recorded
                res = _lost(c.name, exc)
                mark_lost(c.folder, res["error"])
            on_result(c.name, res)
            fut.release()
    except BaseException as exc:
        if futures:
            if isinstance(exc, KeyboardInterrupt):  # SIGINT/SIGTERM/SIGHUP: stop the cases cleanly
                _stop_dask(client, futures, stop_event, on_result)
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
        raise
    finally:
        if subscribed:
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(TOPIC)
