"""Memory readings of this process for the benchmarks (Linux /proc), in MB."""
from __future__ import annotations

import gc
import os
import threading
import tracemalloc


def rss_mb() -> float:
    """Current resident set size."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def _status_mb(key: str, path: str = "/proc/self/status") -> float:
    with open(path) as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) / 1024
    return float("nan")


def hwm_mb() -> float:
    """Peak resident set size (VmHWM) since start or the last clear_refs reset."""
    return _status_mb("VmHWM:")


def peak_rss_of(pid: int) -> float:
    """Peak resident set size (VmHWM) of another process, e.g. a solver's worker."""
    try:
        return _status_mb("VmHWM:", f"/proc/{pid}/status")
    except OSError:  # the process has exited
        return float("nan")


def proc_mb(pid: int, name: str, key: str) -> float:
    """One entry (``key``, kB) of /proc/PID/``name`` (status, smaps_rollup), in MB."""
    return _status_mb(key, f"/proc/{pid}/{name}")


def available_mb() -> float:
    """Memory available to new allocations on the machine."""
    return _status_mb("MemAvailable:", "/proc/meminfo")


class PeakMemory:
    """Peak memory growth of a block (MB).

    ``rss_mb``: peak resident set size minus the RSS at entry. It comes from
    the kernel's high-water mark VmHWM, reset at entry through
    /proc/self/clear_refs: exact, and it sees peaks inside C routines that
    hold the GIL. Where that reset is not allowed, a thread samples
    /proc/self/statm every ``interval`` s instead (``sampled`` is then True).
    (The sampler is only the fallback: on the loaded 2-vCPU machine a
    jacobi-cg run looked 10-40 % slower with it, within noise but not
    worth the doubt.) It covers native allocations (SuperLU, Eigen, Taichi).
    ``py_mb``: tracemalloc peak of Python/numpy allocations (``None`` when
    tracemalloc is off).
    """

    def __init__(self, trace: bool = True, interval: float = 0.02):
        self.trace = trace
        self.interval = interval

    def __enter__(self):
        gc.collect()
        try:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
            self._hwm_ok = True
        except OSError:
            self._hwm_ok = False
        self.start = rss_mb()
        self.peak = self.start
        self.sampled = not self._hwm_ok
        self._stop = threading.Event()
        self._thread = None
        if self.sampled:
            self._thread = threading.Thread(target=self._sample, daemon=True)
            self._thread.start()
        if self.trace:
            tracemalloc.start()
            tracemalloc.reset_peak()
        return self

    def _sample(self):
        while not self._stop.wait(self.interval):
            self.peak = max(self.peak, rss_mb())

    def __exit__(self, *exc):
        self.py_mb = None
        if self.trace:
            self.py_mb = tracemalloc.get_traced_memory()[1] / 2 ** 20
            tracemalloc.stop()
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        peak = max(self.peak, rss_mb())
        if self._hwm_ok:
            peak = max(peak, hwm_mb())
        self.rss_mb = peak - self.start
        return False
