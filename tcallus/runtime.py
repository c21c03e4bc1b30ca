"""Taichi runtime initialisation: the only place that calls ``ti.init``.

Entry points (CLI, examples, test fixtures, benchmarks) call :func:`init` once;
library code never does. Kernels use f64 throughout.
"""
from __future__ import annotations

import contextlib
import io
import logging
import os
from pathlib import Path

import taichi as ti

log = logging.getLogger(__name__)

ARCHS = ("cpu", "cuda", "vulkan", "metal", "opengl", "gpu")
_state: dict = {"arch": None, "threads": None, "actual": None}


def default_cache_dir() -> str:
    """Project-local offline-cache folder (override with TCALLUS_TI_CACHE)."""
    env = os.environ.get("TCALLUS_TI_CACHE")
    if env:
        return env
    return str(Path.home() / ".cache" / "tcallus" / "taichi")


def init(arch: str = "cpu", threads: int | None = None, debug: bool = False) -> str:
    """Initialise Taichi once (f64, offline cache on).

    Parameters
    ----------
    arch : one of ``cpu, cuda, vulkan, metal, opengl, gpu``.
    threads : CPU worker threads (default: all cores).

    Calling again with the same settings is a no-op; with different settings
    Taichi is reset (fields made earlier become invalid, so only entry points
    should do that).
    """
    if arch not in ARCHS:
        raise ValueError(f"arch={arch!r} is not supported; allowed: {', '.join(ARCHS)}")
    if threads is not None and threads < 1:
        raise ValueError(f"threads={threads} must be >= 1")
    if _state["arch"] == arch and _state["threads"] == threads:
        return arch
    if _state["arch"] is not None:
        ti.reset()
    kwargs = dict(
        arch=getattr(ti, arch),
        default_fp=ti.f64,
        default_ip=ti.i32,
        offline_cache=True,
        offline_cache_file_path=default_cache_dir(),
        log_level=ti.WARN,
        debug=debug,
    )
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    if arch != "cpu":
        kwargs["log_level"] = ti.ERROR  # Taichi's own fallback warning: ours below is one line
    with contextlib.redirect_stdout(io.StringIO()) as banner:  # "[Taichi] Starting on arch=..."
        ti.init(**kwargs)
    log.debug(banner.getvalue().strip())
    actual = _arch_in_use()
    _state.update(arch=arch, threads=threads, actual=actual)
    if arch not in ("cpu", "gpu") and actual != arch or arch == "gpu" and actual == "cpu":
        log.warning("--arch %s: no such device or driver here; Taichi runs on the CPU", arch)
    log.info("taichi initialised: arch=%s (asked for %s) threads=%s", actual, arch, threads)
    return actual


#: Taichi's names of its backends -> ours
_CPU_ARCHS = {"x64", "arm64", "cpu"}


def _arch_in_use() -> str:
    """The backend Taichi really runs on (it falls back to the CPU silently)."""
    from taichi.lang import impl

    name = str(impl.current_cfg().arch).rsplit(".", 1)[-1]
    return "cpu" if name in _CPU_ARCHS else name


def ensure_init() -> None:
    """Initialise with defaults if no entry point has done so yet."""
    if _state["arch"] is None:
        init()


def current_arch() -> str | None:
    """The backend in use (``cpu`` after a fallback from an absent GPU); None before init."""
    return _state["actual"]


def requested_arch() -> str | None:
    """The ``arch`` given to :func:`init`."""
    return _state["arch"]


def requested_threads() -> int | None:
    """The ``threads`` given to :func:`init` (None: not set, Taichi uses all cores)."""
    t = _state["threads"]
    return int(t) if t else None


def cpu_threads() -> int:
    """CPU threads the solvers may use: the ``threads`` given to :func:`init`,
    else the cores available to this process."""
    t = _state["threads"]
    if t:
        return int(t)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)
