"""Taichi runtime initialisation (the only place that calls ``ti.init``) and the
process's compute settings.

Entry points (CLI, examples, test fixtures, benchmarks) call :func:`init` once;
library code never does. Kernels use f64 throughout.

Three settings, one meaning each (the ``[runtime]``, ``[solver]`` and
``[output]`` config keys; a command-line flag overrides its key for one
invocation without being recorded in the run's config.toml):

=========================== =========================== ===========================
CPU threads of Taichi       ``runtime.threads``         ``--threads N`` (:func:`init`)
direct solver's processes   ``solver.processes``        ``--processes N``
background writer           ``output.background``       ``--no-background-writer``
=========================== =========================== ===========================

The flags reach the library through :func:`set_overrides` (processes,
background); :func:`solver_processes` and :func:`background_writer` resolve
flag, then key, then the automatic default (0 processes = all cores of the
process from :attr:`~tcallus.linsolve.direct.solver.DirectSolver.TEAM_MIN_UNKNOWNS`
unknowns, else one; a background writer only with more than one core).
Taichi is imported when :func:`init` runs, so importing this module (the
configuration does, for its ``[runtime]`` section) stays cheap.
"""
from __future__ import annotations

import contextlib
import io
import logging
import os
from dataclasses import dataclass
from pathlib import Path

from .config.registry import register_section
from .config.schema import Section, param

log = logging.getLogger(__name__)

ARCHS = ("cpu", "cuda", "vulkan", "metal", "opengl", "gpu")
#: the GPU backends ``gpu`` tries, in this order (Taichi's own ``ti.gpu`` order)
GPU_ARCHS = ("cuda", "vulkan", "metal", "opengl")


def probe(arch: str, timeout: float = 120.0) -> bool:
    """Whether Taichi starts on the GPU backend ``arch`` here, tried in a subprocess: a
    missing driver can crash the process that tries it (Taichi's OpenGL backend
    segfaults on a machine without a display), so the run's own process never does."""
    import subprocess
    import sys

    code = ("import taichi as ti\n"
            f"ti.init(arch=ti.{arch}, log_level=ti.ERROR)\n"
            "from taichi.lang import impl\n"
            "print('ARCH', str(impl.current_cfg().arch).rsplit('.', 1)[-1])\n")
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=timeout)
    except (OSError, subprocess.TimeoutExpired):
        return False
    got = [ln.split()[1] for ln in r.stdout.splitlines() if ln.startswith("ARCH ")]
    return r.returncode == 0 and got == [arch]
_state: dict = {"arch": None, "threads": None, "actual": None, "generation": 0,
                "emulate": False, "emulate_asked": False}
#: the environment variable that makes a CPU run take a GPU backend's code paths
#: (:func:`init`'s ``emulate_device``)
EMULATE_ENV = "TCALLUS_EMULATE_DEVICE"
#: the command line's --processes / --no-background-writer (None: not given)
_overrides: dict = {"processes": None, "background": None, "share": None}


def default_cache_dir() -> str:
    """Project-local offline-cache folder (override with TCALLUS_TI_CACHE)."""
    env = os.environ.get("TCALLUS_TI_CACHE")
    if env:
        return env
    return str(Path.home() / ".cache" / "tcallus" / "taichi")


def init(arch: str = "cpu", threads: int | None = None, debug: bool = False,
         emulate_device: bool | None = None) -> str:
    """Initialise Taichi once (f64, offline cache on).

    Parameters
    ----------
    arch : one of ``cpu, cuda, vulkan, metal, opengl, gpu``. A named GPU backend that
        is not present raises :class:`~tcallus.errors.InputError` before anything runs;
        ``gpu`` takes the best one present and falls back to the CPU with one warning.
    threads : CPU worker threads (default: all cores).
    emulate_device : on the CPU backend, take the code paths of a GPU backend anyway
        (:func:`on_cpu` False: kernel arrays are Taichi ndarrays copied to and from
        numpy, no bound launches, the parallel loop forms): a GPU run's data paths and
        host <-> device copies, tested and counted on a machine without a GPU. None
        (default): the environment variable ``TCALLUS_EMULATE_DEVICE`` (``1`` on).

    Calling again with the same settings is a no-op; with different settings
    Taichi is reset (fields made earlier become invalid, so only entry points
    should do that).
    """
    import taichi as ti

    from .errors import InputError

    if arch not in ARCHS:
        raise InputError(f"--arch {arch}: not a Taichi backend tcallus runs on; allowed: "
                         f"{', '.join(ARCHS)}")
    if threads is not None and threads < 1:
        raise ValueError(f"threads={threads} must be >= 1")
    if emulate_device is None:
        emulate_device = os.environ.get(EMULATE_ENV, "") not in ("", "0")
    emulate_device = bool(emulate_device)
    if (_state["arch"] == arch and _state["threads"] == threads
            and _state["emulate_asked"] == emulate_device):
        return arch
    # a GPU backend is tried in a subprocess first (an absent driver may crash the
    # process); a named one that is not here is refused before anything runs
    target = arch
    if arch == "gpu":
        target = next((a for a in GPU_ARCHS if probe(a)), "cpu")
    elif arch != "cpu" and not probe(arch):
        raise InputError(f"--arch {arch}: no {arch} device or driver on this machine; allowed "
                         "here: cpu, or gpu (the best GPU backend present, else the CPU with "
                         "one warning)")
    if _state["arch"] is not None:
        ti.reset()
    kwargs = dict(
        arch=getattr(ti, target),
        default_fp=ti.f64,
        default_ip=ti.i32,
        offline_cache=True,
        offline_cache_file_path=default_cache_dir(),
        log_level=ti.WARN,
        debug=debug,
    )
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    if target != "cpu":
        kwargs["log_level"] = ti.ERROR  # Taichi's own fallback warning: ours below is one line
    with contextlib.redirect_stdout(io.StringIO()) as banner:  # "[Taichi] Starting on arch=..."
        ti.init(**kwargs)
    log.debug(banner.getvalue().strip())
    actual = _arch_in_use()
    _state.update(arch=arch, threads=threads, actual=actual, generation=_state["generation"] + 1,
                  emulate=emulate_device and actual == "cpu", emulate_asked=emulate_device)
    if arch == "gpu" and actual == "cpu":
        log.warning("--arch gpu: no GPU device or driver here; Taichi runs on the CPU")
    log.info("taichi initialised: arch=%s (asked for %s) threads=%s%s", actual, arch, threads,
             " (emulating a device: the GPU code paths)" if _state["emulate"] else "")
    return actual


#: Taichi's names of its backends -> ours
_CPU_ARCHS = {"x64", "arm64", "cpu"}


def _arch_in_use() -> str:
    """The backend Taichi really runs on (it falls back to the CPU silently)."""
    from taichi.lang import impl

    name = str(impl.current_cfg().arch).rsplit(".", 1)[-1]
    return "cpu" if name in _CPU_ARCHS else name


def generation() -> int:
    """How many times :func:`init` has started Taichi in this process (0: not yet):
    what Taichi made before the latest start (fields, launch contexts) is invalid."""
    return _state["generation"]


def ensure_init() -> None:
    """Initialise with defaults if no entry point has done so yet."""
    if _state["arch"] is None:
        init()


def current_arch() -> str | None:
    """The backend in use (``cpu`` after a fallback from an absent GPU); None before init."""
    return _state["actual"]


def on_cpu() -> bool:
    """Whether kernels run on the CPU backend (or Taichi has not started yet) and take
    its code paths: numpy arrays as the kernels' memory, bound launches, the serial loop
    forms. False on a GPU backend, and on the CPU when :func:`init` emulates a device."""
    return _state["actual"] in (None, "cpu") and not _state["emulate"]


def emulating_device() -> bool:
    """Whether the CPU backend takes a GPU backend's code paths (:func:`init`)."""
    return bool(_state["emulate"])


def requested_arch() -> str | None:
    """The ``arch`` given to :func:`init`."""
    return _state["arch"]


def available_cores() -> int:
    """The CPU cores available to this process (its affinity mask)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def set_overrides(processes: int | None = None, background: bool | None = None,
                  share: int | None = None) -> None:
    """The command line's ``--processes`` and ``--no-background-writer`` (None:
    not given, the config key decides) for the rest of this process; ``share``: a
    study worker's share of the cores, the direct solver's processes where neither
    the flag nor ``solver.processes`` says (None: the solver's automatic choice)."""
    for name, n in (("processes", processes), ("share", share)):
        if n is not None and int(n) < 0:
            raise ValueError(f"{name}={n} must be >= 0 (0 = automatic)")
    _overrides.update(processes=None if processes is None else int(processes),
                      background=background, share=None if share is None else int(share))


def solver_processes(configured: int = 0) -> int | None:
    """Processes of the direct solver's elimination tree: the ``--processes``
    flag, else ``configured`` (``solver.processes``), else a study worker's share
    of the cores; None (0 or unset in all) = the solver's automatic choice."""
    for n in (_overrides["processes"], configured or None, _overrides["share"]):
        if n is not None:
            return int(n) if n else None
    return None


def background_writer(configured: bool = True) -> bool:
    """Whether a run writes its files on a background thread: the
    ``--no-background-writer`` flag, else ``configured`` (``output.background``),
    and never with a single core (nothing to overlap)."""
    on = _overrides["background"]
    on = configured if on is None else on
    return bool(on) and available_cores() > 1


# configuration section ([runtime]) ---------------------------------------------------------------
@register_section("runtime")
@dataclass(frozen=True)
class RuntimeConfig(Section):
    """Taichi runtime."""

    _prefix = "runtime"

    arch: str = param("cpu", "Taichi backend ('gpu' = the best available GPU backend).",
                      choices=("cpu", "cuda", "vulkan", "metal", "opengl", "gpu"))
    threads: int = param(0, "CPU threads of the Taichi runtime; 0 = all cores.", "threads",
                         min=0)
    max_hours: float = param(72.0, "Refuse, before day 0, a run whose predicted compute time "
                             "(a lower bound from the solver, the unknowns, the ramp steps, the "
                             "days and the diffusion substeps; see tcallus.io.preflight) "
                             "exceeds this; 0 = no limit.", "hours", min=0.0)
