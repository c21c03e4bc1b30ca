"""Benchmark: the host <-> device traffic of one healing day (issue 23, item 3's bench row).

Per model (the 2D default at level 0, large strain; 2D small strain; the 3D voxel model
at ``--h`` mm, small strain; each with its default solver, and with ``--solvers``
others), one day after two warm-up days is counted:

* **kernel launches** a day;
* **host arrays passed to kernels**: numpy arrays given as ``ti.types.ndarray()``
  arguments. On the CPU backend Taichi reads them in place (no copy), on a GPU backend
  each is copied to the device and back around the launch: this is the traffic a GPU day
  would carry, counted here on the CPU (calls and bytes);
* **explicit copies**: ``Ndarray.from_numpy`` / ``to_numpy`` calls and bytes (Taichi's
  own copy kernels behind them are not counted as launches); copies of at most
  :data:`SCALARS` entries (Gram-Schmidt coefficients, norms) are counted apart, as
  scalar reads.

``--emulate-device`` takes a GPU backend's code paths on the CPU
(:func:`tcallus.runtime.init`'s ``emulate_device``): the kernel arrays are Taichi
ndarrays there and the solvers take their device forms, so the counts are those of a
GPU day. Without it the CPU backend's paths are counted (numpy arrays read in place,
bound launches counted as launches).

The goal of issue 23 is a constant number of copies a day (the state in Taichi fields,
copies only for output, checkpoints and a researcher's Python rule); this bench says how
far each model is from it, per day and per kernel launch. It asserts nothing.

Usage::

    python bench/transfers.py
    python bench/transfers.py --h 2 --solvers mf-mg
    python bench/transfers.py --solvers mf-mg --emulate-device   # a GPU day's traffic
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))


#: Taichi's own kernels behind Ndarray.from_numpy / to_numpy (counted as copies)
COPY_KERNELS = ("ext_arr_to_ndarray", "ndarray_to_ext_arr")
#: a copy of at most this many entries counts as a scalar read (not a vector copy)
SCALARS = 64


class TrafficCounter:
    """Counts kernel launches, numpy arrays passed as kernel arguments and explicit
    ndarray copies while :attr:`on` (wraps Taichi's ``Kernel.__call__`` and
    ``Ndarray._ndarray_from_numpy`` / ``_ndarray_to_numpy`` once per process; the
    newest counter is the one counting)."""

    _current = None  # the counter the wrappers report to (they are installed once)

    def __init__(self):
        self.on = False
        self.reset()
        first = TrafficCounter._current is None
        TrafficCounter._current = self
        if first:
            self._install()

    @staticmethod
    def _install() -> None:
        import numpy as np
        from taichi.lang import _ndarray, kernel_impl

        call = kernel_impl.Kernel.__call__

        def counted_call(kernel, *args, **kwargs):
            counter = TrafficCounter._current
            if counter.on and getattr(kernel.func, "__name__", "") not in COPY_KERNELS:
                counter.launches += 1
                for a in list(args) + list(kwargs.values()):
                    if isinstance(a, np.ndarray):
                        counter.host_args += 1
                        counter.host_bytes += a.nbytes
            return call(kernel, *args, **kwargs)

        kernel_impl.Kernel.__call__ = counted_call

        # a bound launch (tcallus.bound_kernel, CPU only) bypasses Kernel.__call__
        from tcallus.bound_kernel import BoundKernel

        bound_call = BoundKernel.__call__

        def counted_bound(bk):
            counter = TrafficCounter._current
            if counter.on and bk.bound:
                counter.launches += 1
                for a in bk.args:
                    if isinstance(a, np.ndarray):
                        counter.host_args += 1
                        counter.host_bytes += a.nbytes
            return bound_call(bk)

        BoundKernel.__call__ = counted_bound
        for name, kind in (("_ndarray_from_numpy", "to_device"),
                           ("_ndarray_to_numpy", "to_host")):
            orig = getattr(_ndarray.Ndarray, name)

            def wrapped(nd, *args, _orig=orig, _kind=kind, **kwargs):
                counter = TrafficCounter._current
                if counter.on:
                    size = int(np.prod(nd.shape))
                    if size <= SCALARS:  # Gram-Schmidt coefficients, norms
                        counter.scalar_reads += 1
                    else:
                        counter.copies[_kind] += 1
                        counter.copy_bytes[_kind] += int(nd._get_element_size() * size)
                return _orig(nd, *args, **kwargs)

            setattr(_ndarray.Ndarray, name, wrapped)

    def reset(self) -> None:
        self.launches = self.host_args = self.host_bytes = self.scalar_reads = 0
        self.copies = {"to_device": 0, "to_host": 0}
        self.copy_bytes = {"to_device": 0, "to_host": 0}


MODELS = {
    "2D large (default)": {},
    "2D small": {"mechanics.kinematics": "small"},
    "3D small": {"model.dimension": 3, "mechanics.kinematics": "small"},
}


#: solver variants beyond the registry's names: (solver.name, attributes set on it)
VARIANTS = {"mf-mg-host": ("mf-mg", {"vectors": "host"})}


def count_day(counter: TrafficCounter, keys: dict, warm_days: int = 2,
              solver_attrs: dict | None = None) -> dict:
    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation

    sim = HealingSimulation(Config.default().replace(**keys))
    for k, v in (solver_attrs or {}).items():
        setattr(sim.poro.solver, k, v)
    state = sim.initial_state()
    for _ in range(warm_days):
        sim.advance(state)
    counter.reset()
    counter.on = True
    try:
        sim.advance(state)
    finally:
        counter.on = False
    n = int(sim.poro.n_unknowns) if hasattr(sim.poro, "n_unknowns") else int(sim.poro.system.n)
    sim.poro.solver.close()
    return {"unknowns": n, "launches": counter.launches, "host_args": counter.host_args,
            "host_mb": counter.host_bytes / 2 ** 20, "copies": dict(counter.copies),
            "scalar_reads": counter.scalar_reads,
            "copy_mb": {k: v / 2 ** 20 for k, v in counter.copy_bytes.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, default=2.0, help="the 3D voxel size (mm)")
    ap.add_argument("--solvers", nargs="*", default=[],
                    help="also count each model with these solvers (e.g. mf-mg; mf-mg-host: "
                         "mf-mg with its vectors in numpy, the form before the device one)")
    ap.add_argument("--emulate-device", action="store_true",
                    help="take a GPU backend's code paths on the CPU (runtime.init("
                         "emulate_device=True)): the kernel arrays as Taichi ndarrays, no "
                         "bound launches, the parallel forms; what a GPU day would copy")
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu", emulate_device=args.emulate_device)
    print("code paths:", "a GPU backend's (emulated on the CPU)" if args.emulate_device
          else "the CPU backend's")
    counter = TrafficCounter()
    print(f"{'model':24s} {'solver':10s} {'unknowns':>9} {'launches':>8} {'host args':>9} "
          f"{'host MB':>8} {'kB/unknown':>10} {'to dev':>6} {'to host':>7} "
          f"{'copy MB':>7} {'scalars':>7}")
    for name, keys in MODELS.items():
        keys = dict(keys)
        if "model.dimension" in keys:
            keys["model.voxel_size"] = args.h
        for solver in ["default"] + list(args.solvers):
            sname, attrs = VARIANTS.get(solver, (solver, {}))
            k = dict(keys) if solver == "default" else {**keys, "solver.name": sname}
            if solver != "default" and k.get("mechanics.kinematics", "large") == "large":
                continue  # the matrix-free solvers refuse large strain
            r = count_day(counter, k, solver_attrs=attrs)
            cmb = sum(r["copy_mb"].values())
            print(f"{name:24s} {solver:10s} {r['unknowns']:9d} {r['launches']:8d} "
                  f"{r['host_args']:9d} {r['host_mb']:8.1f} "
                  f"{r['host_mb'] * 1024 / r['unknowns']:10.1f} "
                  f"{r['copies']['to_device']:6d} {r['copies']['to_host']:7d} {cmb:7.1f} "
                  f"{r['scalar_reads']:7d}",
                  flush=True)


if __name__ == "__main__":
    main()
