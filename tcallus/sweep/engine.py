"""Client side of a sweep: cases to a Dask cluster, progress, results.

:func:`run_sweep` writes the sweep folder::

    DIR/sweep.toml        copy of the sweep file
    DIR/cases.csv         index: case (= folder name), config_hash, varied values
    DIR/case_NNNN_.../    one ``tcallus run`` folder per case (+ sweep_case.json; .tcallus.lock)
    DIR/results.csv       one row per case (see tcallus.sweep.results), rewritten as cases end
    DIR/figures/*.png     healing time against each varied key, IFS curves coloured by it
    DIR/sweep.json        one entry per session: engine, workers, counts, wall time

The engine is ``dask.distributed``: by default a ``LocalCluster`` of worker
processes (one thread each; Taichi runs ``threads`` CPU threads in each),
sized to the machine; ``scheduler="tcp://host:8786"`` sends the same cases to
an existing cluster (the folder must then be on a file system every worker
sees, and the workers need tcallus installed). Each case is one task
(:func:`tcallus.sweep.task.run_case`); a task catches the run's errors and
returns them, a worker that dies is replaced by its nanny and Dask runs the
task again elsewhere (up to ``retries`` times), and the task resumes the
case's folder from its checkpoint. Finished cases of an earlier session are
skipped before anything is submitted.
"""
from __future__ import annotations

import datetime
import json
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from .results import case_row, cell_text, write_figures, write_results
from .spec import SweepError, SweepSpec
from .task import TOPIC, folder_state, read_record, run_case, write_record

log = logging.getLogger(__name__)

__all__ = ["SweepResult", "SweepEngineError", "run_sweep", "default_workers", "write_index",
           "plan"]


class SweepEngineError(RuntimeError):
    """The engine is not available (Dask missing) or the cluster cannot be reached."""


@dataclass
class SweepResult:
    folder: Path
    rows: list  # results.csv rows (dicts), in case order
    counts: dict  # status -> number of cases, plus "skipped" (finished in an earlier session)
    wall_seconds: float
    workers: int | None
    figures: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r["status"] == "finished" for r in self.rows)


def _require_dask():
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        raise SweepEngineError("tcallus sweep needs Dask: pip install 'tcallus[sweep]' "
                               f"(import failed: {exc})") from None


def default_workers(n_cases: int, threads: int = 1) -> int:
    """Workers of the local cluster: the usable cores / threads per worker, at most one per case."""
    try:
        from dask.system import CPU_COUNT  # honours affinity masks and cgroup quotas
    except ImportError:  # pragma: no cover
        import os

        CPU_COUNT = os.cpu_count() or 1
    return max(1, min(int(n_cases), int(CPU_COUNT) // max(1, int(threads))))


def _now() -> str:
    return datetime.datetime.now().isoformat(timespec="seconds")


def write_index(spec: SweepSpec, out: Path) -> None:
    """``sweep.toml`` (copy of the sweep file) and ``cases.csv`` in ``out``."""
    import csv
    import io

    from ..io.writers import atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    if spec.source_text:
        src = Path(spec.source).resolve() if spec.source else None
        if src != (out / "sweep.toml").resolve():
            head = f"# copy of {spec.source}" + (f" (with --set {' '.join(spec.overrides)})"
                                                 if spec.overrides else "") + "\n"
            atomic_write_text(out / "sweep.toml", head + spec.source_text)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["case", "config_hash", *spec.keys])
    for c in spec.cases:
        w.writerow([c.name, c.config_hash, *(cell_text(c.values[k]) for k in spec.keys)])
    atomic_write_text(out / "cases.csv", buf.getvalue())


def plan(spec: SweepSpec, out: Path) -> dict:
    """``case name -> folder state`` (new, finished, resumable, restart, changed)."""
    return {c.name: folder_state(Path(out) / c.name, c.config_hash) for c in spec.cases}


class SweepProgress:
    """Cases done / failed / running: a tqdm bar on a terminal, log lines otherwise.

    ``start`` and ``end`` may be called from the client's event thread.
    """

    def __init__(self, total: int, done: int = 0, quiet: bool = False, label: str = "sweep"):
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


def _mark_lost(folder: Path, error: str) -> None:
    """The task was lost (its worker died too often): record it in sweep_case.json."""
    rec = read_record(folder)
    last = rec["attempts"][-1] if rec["attempts"] else None
    if last is None or last.get("status") != "running":
        last = {"started": None}
        rec["attempts"].append(last)
    last.update(status="failed", error=error, finished=_now())
    folder.mkdir(parents=True, exist_ok=True)
    write_record(folder, rec)


def run_sweep(spec: SweepSpec, out, *, client=None, scheduler: str | None = None,
              workers: int | None = None, threads: int = 1, arch: str | None = None,
              retries: int = 2, rerun_changed: bool = False, quiet: bool = False,
              figures: bool = True, dashboard: str | None = None,
              command_line: str = "") -> SweepResult:
    """Run every unfinished case of ``spec`` into ``out/<case>`` on Dask.

    ``client``: an existing ``distributed.Client`` (kept open); otherwise
    ``scheduler`` (address of a running cluster) or a new local cluster of
    ``workers`` processes (default :func:`default_workers`). ``threads``:
    Taichi CPU threads per worker; ``arch``: Taichi backend (default each
    case's ``runtime.arch``). ``retries``: how often a task whose worker died
    (or that raised outside the run) is run again. ``rerun_changed``: replace
    case folders that hold a run of another configuration (otherwise an error
    before anything runs). ``dashboard``: address of the local cluster's
    Dask dashboard (e.g. ``":8787"``; default none).
    """
    t0 = time.perf_counter()
    started = _now()
    out = Path(out).resolve()
    states = plan(spec, out)
    changed = [n for n, s in states.items() if s == "changed"]
    if changed and not rerun_changed:
        raise SweepError(
            f"{out}: {len(changed)} case folder(s) hold runs of another configuration (the sweep "
            f"file or --set changed since they ran): {', '.join(changed[:5])}"
            f"{' ...' if len(changed) > 5 else ''}; use another --out, or --rerun-changed to "
            "replace them")
    write_index(spec, out)
    days = spec.result_days
    pending = [c for c in spec.cases if states[c.name] != "finished"]
    rows = {c.name: case_row(c, out / c.name, days) for c in spec.cases}
    skipped = len(spec.cases) - len(pending)
    log.info("sweep %s: %d cases, %d finished earlier, %d to run (%s)", spec.name, len(spec.cases),
             skipped, len(pending), ", ".join(f"{s} {sum(v == s for v in states.values())}"
                                             for s in ("new", "resumable", "restart", "changed")
                                             if s in states.values()))

    def save_rows():
        write_results(out / "results.csv", spec.keys, days, [rows[c.name] for c in spec.cases])

    n_workers = None
    own: list = []
    progress = None
    futures: dict = {}
    stop_event = f"tcallus-stop-{spec.name}-{os.getpid()}-{time.time_ns()}"
    try:
        if pending:
            if client is None:
                client, own, n_workers = _start(scheduler, workers, threads, retries, len(pending),
                                                 dashboard)
            else:
                n_workers = len(client.scheduler_info().get("workers", {}))
            progress = SweepProgress(len(spec.cases), done=skipped, quiet=quiet, label=spec.name)
            _run_pending(client, spec, out, pending, rows, progress, futures, save_rows,
                         threads=threads, arch=arch, retries=retries, rerun_changed=rerun_changed,
                         command_line=command_line, stop_event=stop_event)
        save_rows()
    except BaseException as exc:
        if futures and client is not None:
            if isinstance(exc, KeyboardInterrupt):  # SIGINT/SIGTERM/SIGHUP: stop the cases cleanly
                _stop_cases(client, futures, stop_event, rows, spec, out)
            try:
                client.cancel(list(futures))
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        for c in spec.cases:  # the state of every folder as we leave it
            rows[c.name] = case_row(c, out / c.name, days)
        save_rows()
        raise
    finally:
        if progress is not None:
            progress.close()
        for obj in own:
            try:
                obj.close()
            except Exception:  # noqa: BLE001
                pass
    figs = []
    ordered = [rows[c.name] for c in spec.cases]
    if figures:
        try:
            figs = write_figures(spec.cases, ordered, spec.keys, out, title=spec.name)
        except Exception as exc:  # noqa: BLE001 - figures never lose the results
            log.warning("sweep figures failed: %s", exc)
    counts = {}
    for r in ordered:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    counts["skipped"] = skipped
    wall = time.perf_counter() - t0
    _log_session(out, spec, {
        "started": started, "finished": _now(), "wall_seconds": round(wall, 3),
        "engine": ("none (nothing to run)" if not pending else "existing client" if not own
                   else scheduler or "LocalCluster"), "workers": n_workers, "threads_per_worker": threads,
        "cases_run": len(pending), "counts": counts, "command_line": command_line,
        "tcallus_version": __version__, "dask_version": _dask_version()})
    log.info("sweep %s: %s in %.1f s; results %s", spec.name, counts, wall, out / "results.csv")
    return SweepResult(folder=out, rows=ordered, counts=counts, wall_seconds=wall,
                       workers=n_workers, figures=figs)


def _dask_version() -> str | None:
    try:
        import distributed

        return distributed.__version__
    except ImportError:  # pragma: no cover
        return None


def _log_session(out: Path, spec: SweepSpec, session: dict) -> None:
    from ..io.writers import atomic_write_text

    path = out / "sweep.json"
    try:
        doc = json.loads(path.read_text())
        if not isinstance(doc.get("sessions"), list):
            raise ValueError
    except (OSError, ValueError, AttributeError):
        doc = {"sessions": []}
    doc.update(name=spec.name, mode=spec.mode, cases=len(spec.cases), keys=list(spec.keys))
    doc["sessions"].append(session)
    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")


def _start(scheduler, workers, threads, retries, n_pending, dashboard=None):
    _require_dask()
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except OSError as exc:
            raise SweepEngineError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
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


#: seconds the client waits for running cases to finish their day after a stop signal
STOP_GRACE_SECONDS = 60.0


def _stop_cases(client, futures, stop_event, rows, spec, out) -> None:
    """Ask every case to stop after its day in flight (Dask ``Event``), wait up to
    :data:`STOP_GRACE_SECONDS`, and record what they returned (``interrupted``)."""
    from distributed import Event, wait

    log.warning("stopping the sweep: the running cases end after their current day")
    try:
        Event(stop_event, client=client).set()
        wait(list(futures), timeout=STOP_GRACE_SECONDS)
    except Exception as exc:  # noqa: BLE001 - e.g. the grace ran out: cancel the rest
        log.warning("not every case stopped within %.0f s: %s", STOP_GRACE_SECONDS, exc)
    by_name = {c.name: c for c in spec.cases}
    for fut, name in futures.items():
        if fut.status == "finished":
            try:
                rows[name] = case_row(by_name[name], out / name, spec.result_days, fut.result())
            except Exception:  # noqa: BLE001
                pass


def _run_pending(client, spec, out, pending, rows, progress, futures, save_rows, *, threads, arch,
                 retries, rerun_changed, command_line, stop_event=None):
    from distributed import as_completed

    def on_event(event):
        msg = event[1] if isinstance(event, tuple) and len(event) == 2 else event
        if not isinstance(msg, dict) or "case" not in msg:
            return
        if msg.get("event") == "start":
            progress.start(msg["case"], msg.get("worker") or "")
        elif msg.get("event") == "end":
            progress.stopped(msg["case"])
        elif msg.get("event") == "waiting":
            log.info("%s: waiting for another process that still writes its folder", msg["case"])

    subscribed = False
    try:
        client.subscribe_topic(TOPIC, on_event)
        subscribed = True
    except Exception as exc:  # noqa: BLE001 - progress without the running count
        log.debug("no worker events: %s", exc)
    by_name = {c.name: c for c in pending}
    try:
        for c in pending:
            payload = {"case": c.name, "folder": str(out / c.name), "config": c.config.to_dict(),
                       "arch": arch, "threads": threads, "rerun_changed": rerun_changed,
                       "stop_event": stop_event,
                       "command_line": f"{command_line} (case {c.name})".strip()}
            fut = client.submit(run_case, payload, key=f"tcallus-{spec.name}-{c.name}-"
                                f"{c.config_hash[:12]}", retries=retries, priority=-c.index,
                                pure=False)
            futures[fut] = c.name
        for fut in as_completed(list(futures)):
            name = futures[fut]
            case = by_name[name]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost task: recorded
                res = {"case": name, "status": "failed", "action": "lost", "seconds": None,
                       "error": f"{type(exc).__name__}: {exc}"}
                _mark_lost(out / name, res["error"])
            rows[name] = case_row(case, out / name, spec.result_days, res)
            progress.end(name, rows[name]["status"], res.get("seconds"),
                         rows[name].get("error") or "")
            save_rows()
            fut.release()
    finally:
        if subscribed:
            try:
                client.unsubscribe_topic(TOPIC)
            except Exception:  # noqa: BLE001
                pass
