"""Client side of a sweep: its cases to the study runner, progress, results.

:func:`run_sweep` writes the sweep folder::

    DIR/sweep.toml        copy of the sweep file
    DIR/cases.csv         index: case (= folder name), config_hash, varied values
    DIR/case_NNNN_.../    one ``tcallus run`` folder per case (+ sweep_case.json; .tcallus.lock)
    DIR/results.csv       one row per case (see tcallus.sweep.results), rewritten as cases end
    DIR/figures/*.png     healing time against each varied key, IFS curves coloured by it
    DIR/sweep.json        one entry per session: engine, workers, counts, wall time

The cases run on the study runner (:mod:`tcallus.studies.runner`), the one
``tcallus reproduce`` uses: on ``dask.distributed`` when it imports (by
default a ``LocalCluster`` of worker processes, one thread each; Taichi runs
``threads`` CPU threads in each, sized to the machine;
``scheduler="tcp://host:8786"`` sends the same cases to an existing cluster,
whose workers see the folder and have tcallus installed), else on a local
pool of spawned worker processes. Each case is one task
(:func:`tcallus.studies.case.run_case`); a task catches the run's errors and
returns them, a task whose worker died is run again (up to ``retries``
times), and the task resumes the case's folder from its checkpoint. Finished
cases of an earlier session are skipped before anything is submitted.
"""
from __future__ import annotations

import datetime
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..studies.runner import (RunnerError, StudyCase, StudyProgress, choose_backend,
                              default_workers, run_cases)
from .results import case_row, cell_text, write_figures, write_results
from .spec import SweepError, SweepSpec
from ..studies.case import folder_state

log = logging.getLogger(__name__)

__all__ = ["SweepResult", "SweepEngineError", "run_sweep", "default_workers", "write_index",
           "plan"]


#: the backend is not available (Dask missing) or the cluster cannot be reached
SweepEngineError = RunnerError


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


def run_sweep(spec: SweepSpec, out, *, client=None, scheduler: str | None = None,
              workers: int | None = None, threads: int = 1, arch: str | None = None,
              retries: int = 2, rerun_changed: bool = False, quiet: bool = False,
              figures: bool = True, dashboard: str | None = None,
              command_line: str = "", backend: str = "auto") -> SweepResult:
    """Run every unfinished case of ``spec`` into ``out/<case>`` on the study runner.

    ``backend`` (:func:`tcallus.studies.runner.choose_backend`): ``auto``
    is Dask when it imports, else the local process pool; ``local``,
    ``dask``. ``client``: an existing ``distributed.Client`` (kept open);
    otherwise ``scheduler`` (address of a running cluster) or a new local
    cluster or pool of ``workers`` processes (default :func:`default_workers`). ``threads``:
    Taichi CPU threads per worker; ``arch``: Taichi backend (default each
    case's ``runtime.arch``). ``retries``: how often a task whose worker died
    (or that raised outside the run) is run again. ``rerun_changed``: replace
    case folders that hold a run of another configuration (otherwise an error
    before anything runs). ``dashboard``: address of the local cluster's
    Dask dashboard (e.g. ``":8787"``; default none).
    """
    t0 = time.perf_counter()
    started = _now()
    choose_backend(backend, scheduler, client)  # RunnerError before anything is written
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
    engine = "none (nothing to run)"
    own: list = []
    progress = None
    by_name = {c.name: c for c in spec.cases}

    def on_result(name, res):
        rows[name] = case_row(by_name[name], out / name, days, res)
        if progress is not None:
            progress.end(name, rows[name]["status"], res.get("seconds"), rows[name].get("error") or "")
        save_rows()

    try:
        if pending:
            progress = StudyProgress(len(spec.cases), done=skipped, quiet=quiet, label=spec.name)
            info = run_cases([StudyCase(c.name, c.config, out / c.name, key=f"{c.name}-"
                                        f"{c.config_hash[:12]}") for c in pending], on_result,
                             backend=backend, client=client, scheduler=scheduler, workers=workers,
                             threads=threads, arch=arch, retries=retries,
                             rerun_changed=rerun_changed, command_line=command_line,
                             progress=progress, dashboard=dashboard, label=spec.name, own=own)
            engine, n_workers = info.engine, info.workers
        save_rows()
    except BaseException:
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
        "engine": engine, "workers": n_workers, "threads_per_worker": threads,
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
