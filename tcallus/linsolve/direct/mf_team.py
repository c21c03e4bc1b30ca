"""Worker processes for the multifrontal factorisation and solves.

Threads do not make the multifrontal factorisation faster in CPython: BLAS
releases the GIL, but the per-front Python work between the BLAS calls
(assembly, extend-add, slicing: about half the time at L2) holds it, so two
tree threads gained ~1.0-1.2x while two independent processes of the same
work ran 1.2-1.4x faster on the 2-core development machine
(``bench/threads.py``). A :class:`SubtreeTeam` therefore hands independent
subtrees of the nested-dissection tree to worker processes:

* the factor buffer, the matrix values and the solve vector live in shared
  memory (``multiprocessing.shared_memory``); each process eliminates its
  subtrees into the shared buffer with the same code as the serial
  factorisation (so the factor is bitwise the same), and the update matrix
  of each worker subtree's root comes back through shared memory; the main
  process takes a share of the subtrees itself, then eliminates the top
  fronts, those of at least :attr:`SubtreeTeam.THREADED_TOP_FLOPS` with BLAS on
  all the team's cores (the 3D callus at 0.5 mm: its factor then agrees with the
  serial one to round-off, not bit for bit);
* forward solve: every process solves its subtrees; updates addressed to
  unknowns inside its subtree go straight into the vector, those addressed to
  the top fronts into its own shared delta vector, which the main process
  subtracts in a fixed order (so the result does not depend on timing);
  backward solve: the main process does the top fronts, then every process
  its subtrees (they only read the top unknowns).

Workers are started once per (tree, process count) as fresh interpreters
that connect back through an authenticated local socket (never ``fork`` of a
process that runs Taichi's thread pool; never an import of the caller's main
script, as ``multiprocessing``'s spawn does). Any failure of a worker raises
:class:`TeamError`; the direct solver then goes on in one process.
"""
from __future__ import annotations

import logging
import os
import pickle
import traceback
from multiprocessing import shared_memory

import numpy as np

log = logging.getLogger(__name__)


class TeamError(RuntimeError):
    """A worker process failed or could not be started."""


def shared_memory_free() -> int | None:
    """Free bytes of /dev/shm (None where it cannot be told)."""
    try:
        st = os.statvfs("/dev/shm")
    except (OSError, AttributeError):
        return None
    return st.f_bavail * st.f_frsize


def _assign(costs: list[float], n: int) -> list[list[int]]:
    """Longest-processing-time split of tasks (indices) over n bins."""
    bins: list[list[int]] = [[] for _ in range(n)]
    load = [0.0] * n
    for t in sorted(range(len(costs)), key=lambda t: -costs[t]):
        b = int(np.argmin(load))
        bins[b].append(t)
        load[b] += costs[t]
    return bins


def _untrack(shm) -> None:
    """A worker only attaches: its own resource tracker must not unlink the
    block when the worker exits (CPython < 3.13 registers every attach)."""
    try:
        from multiprocessing import resource_tracker

        resource_tracker.unregister(shm._name, "shared_memory")
    except Exception:  # pragma: no cover - private API moved
        pass


class _Shared:
    """Named shared-memory arrays (created by the main process, attached by workers)."""

    def __init__(self, specs: dict[str, int], create: bool, names: dict[str, str] | None = None):
        self.blocks: dict[str, shared_memory.SharedMemory] = {}
        self.arrays: dict[str, np.ndarray] = {}
        for key, n in specs.items():
            size = max(8 * int(n), 8)
            if create:
                shm = shared_memory.SharedMemory(create=True, size=size)
            else:
                shm = shared_memory.SharedMemory(name=names[key])
                _untrack(shm)
            self.blocks[key] = shm
            self.arrays[key] = np.ndarray((int(n),), dtype=np.float64, buffer=shm.buf)

    @property
    def names(self) -> dict[str, str]:
        return {k: b.name for k, b in self.blocks.items()}

    def close(self, unlink: bool, keep: tuple[str, ...] = ()) -> None:
        """Unmap (and unlink) the blocks. Blocks in ``keep`` are only unlinked:
        numpy arrays over a mapping do not keep it mapped, so a block that
        others still read (the factor buffer) must stay open; its
        SharedMemory object is then held by them (``MultifrontalFactor._shm``)
        and unmapped when they are gone."""
        self.arrays.clear()
        for key, b in self.blocks.items():
            if unlink:
                try:
                    b.unlink()
                except FileNotFoundError:  # pragma: no cover - already gone
                    pass
            if key not in keep:
                try:
                    b.close()
                except BufferError:  # pragma: no cover - a live export keeps it
                    pass
        self.blocks.clear()


class _Part:
    """One process's share: subtrees (postorder front ranges) and how its
    fronts' boundaries split into unknowns inside them and top unknowns."""

    def __init__(self, sym, ranges: list[tuple[int, int]]):
        self.ranges = ranges
        inside = np.zeros(sym.n, dtype=bool)
        for f0, f1 in ranges:
            for f in range(f0, f1):
                a = sym.own_start[f]
                inside[a:a + sym.own_size[f]] = True
        self.split = {}
        for f0, f1 in ranges:
            for f in range(f0, f1):
                bp = sym.bnd_pos[f]
                if bp.size:
                    m = inside[bp]
                    self.split[f] = (np.flatnonzero(m), bp[m], np.flatnonzero(~m), bp[~m])
        touched = [s[3] for s in self.split.values()]
        self.top_touched = np.unique(np.concatenate(touched)) if touched else np.zeros(0, np.intp)

    def forward(self, fac, y: np.ndarray, delta: np.ndarray) -> None:
        from scipy.linalg import blas

        sym = fac.symbolic
        delta[self.top_touched] = 0.0
        for f0, f1 in self.ranges:
            for f in range(f0, f1):
                a, n = sym.own_start[f], sym.own_size[f]
                yo = blas.dtpsv(n, fac.M[f], y[a:a + n], lower=1)
                y[a:a + n] = yo
                sp = self.split.get(f)
                if sp is not None:
                    upd = fac.L21[f] @ yo
                    y[sp[1]] -= upd[sp[0]]
                    delta[sp[3]] += upd[sp[2]]

    def backward(self, fac, y: np.ndarray) -> None:
        for f0, f1 in reversed(self.ranges):
            fac._backward_fronts(range(f1 - 1, f0 - 1, -1), y)


def _views(fac, sym, buf: np.ndarray) -> None:
    """M / L21 of every front as views into the factor buffer."""
    for f, fr in enumerate(sym.fronts):
        s, b = fr.own.size, fr.bnd.size
        o = int(sym.factor_offset[f])
        fac.M[f] = buf[o:o + s * (s + 1) // 2]
        fac.L21[f] = buf[o + s * (s + 1) // 2:o + s * (s + 1) // 2 + b * s].reshape(
            (b, s), order="F") if b else None


def _serve() -> None:  # pragma: no cover - runs in the worker process
    """Worker process entry (``python -c "from tcallus.linsolve.direct.mf_team import _serve; _serve()"``):
    connect back to the main process, then serve its commands."""
    import signal
    from multiprocessing.connection import Client

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    address = os.environ["TCALLUS_MF_ADDRESS"]
    conn = Client(address, authkey=bytes.fromhex(os.environ["TCALLUS_MF_KEY"]))
    _worker(conn, conn.recv_bytes())


def _worker(conn, payload: bytes) -> None:  # pragma: no cover - runs in the worker process
    """Worker loop: attach to the shared arrays, then serve commands."""
    try:
        from .multifrontal import MultifrontalFactor, _blas_single_thread

        sym, names, specs, part_ranges, upd_off, k = pickle.loads(payload)
        sh = _Shared(specs, create=False, names=names)
        part = _Part(sym, part_ranges)
        fac = MultifrontalFactor.__new__(MultifrontalFactor)
        fac.symbolic, fac.buf = sym, sh.arrays["buf"]
        fac.M, fac.L21 = [None] * len(sym.fronts), [None] * len(sym.fronts)
        conn.send(("ready", None))
    except BaseException:
        conn.send(("error", traceback.format_exc()))
        return
    try:
        while True:
            cmd = conn.recv()
            try:
                with _blas_single_thread():
                    if cmd == "factor":
                        updates: dict = {}
                        data = sh.arrays["data"]
                        for f0, f1 in part.ranges:
                            for f in range(f0, f1):
                                fac._eliminate(f, data, updates)
                            r = f1 - 1
                            U = updates.pop(r, None)
                            if U is not None:
                                o, b = upd_off[r]
                                sh.arrays["upd"][o:o + b * b] = U.reshape(-1, order="F")
                        conn.send(("ok", None))
                    elif cmd == "forward":
                        part.forward(fac, sh.arrays["y"], sh.arrays[f"delta{k}"])
                        conn.send(("ok", None))
                    elif cmd == "backward":
                        part.backward(fac, sh.arrays["y"])
                        conn.send(("ok", None))
                    elif cmd == "stop":
                        conn.send(("ok", None))
                        break
            except Exception as exc:
                conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    finally:
        sh.close(unlink=False)
        conn.close()


class SubtreeTeam:
    """``n_procs`` processes (this one and n_procs - 1 workers) on one tree.

    The tree is cut into ``tasks_per_proc * n_procs`` subtrees, shared out by
    cost (longest first). More subtrees balance better but leave more top
    fronts to one process; 4 per process was fastest at L1 and L2 on the
    2-core machine (factorisation + 10 solves, L2: 0.79 s against 0.84-0.89 s
    with 2 and 0.88 s with 8).
    """

    #: a top front of at least this many flops of dense work is eliminated with BLAS on
    #: n_procs threads (the workers wait meanwhile): on the 3D callus at 0.5 mm (the top
    #: fronts 1.3 of its 2.9 Tflop) the tops took 31 s instead of 50 s, the factorisation
    #: 72 s instead of 93 s. Multi-threaded BLAS sums in another order, so such a factor
    #: agrees with the serial one to round-off instead of bit for bit; smaller trees (2D,
    #: and the 3D callus at 0.75 mm and coarser, where no top front reaches it) keep the bits.
    THREADED_TOP_FLOPS = 5e10

    def __init__(self, sym, n_procs: int, tasks_per_proc: int = 4):
        from .multifrontal import task_roots

        if n_procs < 2:
            raise ValueError("SubtreeTeam needs at least 2 processes")
        self.symbolic = sym
        self.n_procs = n_procs
        roots, tops = task_roots(sym, tasks_per_proc * n_procs)
        cost = np.zeros(len(sym.fronts))
        for f, fr in enumerate(sym.fronts):
            cost[f] = sym.flops[f] + sum(cost[c] for c in fr.children)
        bins = _assign([float(cost[r]) for r in roots], n_procs)
        self.tops = sorted(tops)
        #: top fronts eliminated with n_procs BLAS threads (:attr:`THREADED_TOP_FLOPS`)
        self.threaded_tops = {f for f in self.tops if sym.flops[f] >= self.THREADED_TOP_FLOPS}
        ranges = [sorted((int(sym.first[roots[t]]), roots[t] + 1) for t in b) for b in bins]
        self.top_pos = np.concatenate(
            [np.arange(sym.own_start[f], sym.own_start[f] + sym.own_size[f]) for f in self.tops]
        ) if self.tops else np.zeros(0, np.intp)
        # worker subtree roots' updates: one shared area each
        upd_off, o = {}, 0
        for rr in ranges[1:]:
            for _, f1 in rr:
                b = sym.fronts[f1 - 1].bnd.size
                upd_off[f1 - 1] = (o, b)
                o += b * b
        specs = {"buf": sym.factor_entries, "data": sym.indices.size, "y": sym.n, "upd": o}
        specs.update({f"delta{k}": sym.n for k in range(n_procs)})
        need = 8 * sum(specs.values())
        free = shared_memory_free()
        if free is not None and free < 1.2 * need:
            raise TeamError(f"/dev/shm has {free / 2**20:.0f} MiB free, the team needs "
                            f"{need / 2**20:.0f} MiB")
        self.upd_off = upd_off
        self.shared = _Shared(specs, create=True)
        self.part = _Part(sym, ranges[0])
        self.conns, self.procs = [], []
        try:
            self._start_workers(ranges, specs, upd_off)
        except BaseException:
            self.close()
            raise
        log.info("multifrontal team: %d processes, %d subtrees, %d top fronts",
                 n_procs, len(roots), len(self.tops))

    def _start_workers(self, ranges, specs, upd_off, timeout_s: float = 120.0) -> None:
        """Start the workers as fresh interpreters (``subprocess``, not
        ``multiprocessing``: a worker must not import the caller's main
        script, which ``spawn`` and ``forkserver`` do, nor ``fork`` a process
        that runs Taichi's thread pool) and connect them back through an
        authenticated local socket."""
        import subprocess
        import sys
        from multiprocessing.connection import Listener

        key = os.urandom(16)
        family = "AF_UNIX" if hasattr(__import__("socket"), "AF_UNIX") else "AF_INET"
        with Listener(family=family, authkey=key) as listener:
            sock = getattr(getattr(listener, "_listener", None), "_socket", None)
            if sock is not None:  # short waits, so that a worker that died is noticed
                sock.settimeout(1.0)
            root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
            env = dict(os.environ, TCALLUS_MF_ADDRESS=str(listener.address),
                       TCALLUS_MF_KEY=key.hex(), OPENBLAS_NUM_THREADS="1",
                       PYTHONPATH=os.pathsep.join([root] + [p for p in [
                           os.environ.get("PYTHONPATH")] if p]))
            for k in range(1, self.n_procs):
                p = subprocess.Popen(
                    [sys.executable, "-c", "from tcallus.linsolve.direct.mf_team import _serve; _serve()"],
                    env=env, stdin=subprocess.DEVNULL)
                self.procs.append(p)
                conn = self._accept(listener, p, k, timeout_s)
                self.conns.append(conn)
                conn.send_bytes(pickle.dumps((self.symbolic, self.shared.names, specs, ranges[k],
                                              upd_off, k), protocol=pickle.HIGHEST_PROTOCOL))
        self._collect("start")

    @staticmethod
    def _accept(listener, proc, k: int, timeout_s: float):
        """The worker's connection; TeamError as soon as it has exited, or after
        ``timeout_s``."""
        import time

        t_end = time.monotonic() + timeout_s
        while True:
            try:
                return listener.accept()
            except OSError as exc:  # socket.timeout (1 s) included
                if proc.poll() is not None:
                    raise TeamError(f"multifrontal team: worker {k} exited with status "
                                    f"{proc.returncode} before connecting") from None
                if time.monotonic() > t_end:
                    raise TeamError(f"multifrontal team: worker {k} did not connect within "
                                    f"{timeout_s:g} s ({exc})") from None

    # ------------------------------------------------------------------
    def _broadcast(self, cmd: str) -> None:
        for k, c in enumerate(self.conns, start=1):
            try:
                c.send(cmd)
            except OSError as exc:  # BrokenPipeError: the worker is gone
                raise TeamError(f"multifrontal team: worker {k} is gone ({exc})") from None

    def _collect(self, what: str) -> None:
        errors = []
        for k, c in enumerate(self.conns, start=1):
            try:
                status, info = c.recv()
            except (EOFError, OSError) as exc:
                status, info = "error", f"worker {k} died ({exc})"
            if status == "error":
                errors.append(info)
        if errors:
            raise TeamError(f"multifrontal team, {what}: {errors[0]}")

    def _own_share(self, work, what: str) -> None:
        """This process's share of a command the workers run too; their replies
        are collected even if it fails (so none is left for the next command)."""
        try:
            work()
        except BaseException:
            try:
                self._collect(what)
            except TeamError:
                pass
            raise
        self._collect(what)

    def factor(self, fac, data: np.ndarray) -> None:
        """Fill ``fac`` (its buffer is the shared one) with the factor of ``data``."""
        from .multifrontal import FactorisationError, blas_threads

        self.shared.arrays["data"][:] = data
        self._broadcast("factor")
        updates: dict = {}
        err = None
        try:
            for f0, f1 in self.part.ranges:
                for f in range(f0, f1):
                    fac._eliminate(f, data, updates)
        except BaseException as exc:  # first hear the workers out: no stale replies
            err = exc
        try:
            self._collect("factorisation")
        except TeamError as exc:
            if "FactorisationError" in str(exc) and err is None:
                err = FactorisationError(str(exc).splitlines()[0])
            elif err is None:
                raise
        if err is not None:
            raise err
        upd = self.shared.arrays["upd"]
        for r, (o, b) in self.upd_off.items():
            # views: the shared area is written again only by the next factorisation
            updates[r] = upd[o:o + b * b].reshape((b, b), order="F")
        # the top fronts, one after the other while the workers wait; the large ones
        # with BLAS on all the team's cores (their dense work is most of the time there)
        for f in self.tops:
            if f in self.threaded_tops:
                with blas_threads(self.n_procs):
                    fac._eliminate(f, data, updates)
            else:
                fac._eliminate(f, data, updates)
        _views(fac, self.symbolic, fac.buf)
        if updates:
            raise RuntimeError("multifrontal team: update matrices left over")  # pragma: no cover

    def solve(self, fac, b: np.ndarray) -> np.ndarray:
        sym = self.symbolic
        y = self.shared.arrays["y"]
        y[:] = np.asarray(b, dtype=np.float64)[sym.order]
        self._broadcast("forward")
        self._own_share(lambda: self.part.forward(fac, y, self.shared.arrays["delta0"]),
                        "forward solve")
        tp = self.top_pos
        for k in range(self.n_procs):  # fixed order: deterministic sums
            y[tp] -= self.shared.arrays[f"delta{k}"][tp]
        fac._forward_fronts(self.tops, y)  # top fronts: plain scatter, one process
        y *= sym.sign_pos
        fac._backward_fronts(reversed(self.tops), y)
        self._broadcast("backward")
        self._own_share(lambda: self.part.backward(fac, y), "backward solve")
        x = np.empty(sym.n)
        x[sym.order] = y
        return x

    def close(self) -> None:
        for c in self.conns:
            try:
                c.send("stop")
                if c.poll(5):
                    c.recv()
            except (OSError, EOFError):
                pass
            c.close()
        for p in self.procs:
            try:
                p.wait(timeout=5)
            except Exception:  # pragma: no cover - a stuck worker
                p.kill()
                p.wait()
        self.conns, self.procs = [], []
        if getattr(self, "shared", None) is not None:
            self.shared.close(unlink=True, keep=("buf",))
            self.shared = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
