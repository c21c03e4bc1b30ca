"""Benchmark: the cost of a Taichi kernel launch, ordinary and bound (tcallus.bound_kernel).

A kernel that does almost nothing (one element written in a one-iteration parallel
loop), launched ``--repeat`` times with 0, 1, 5 and 20 array arguments (numpy arrays,
then Taichi ndarrays) plus one int, the ordinary way (``kernel(*args)``) and through
:class:`~tcallus.bound_kernel.BoundKernel` (the launch context kept; a scalar set again
each time, as the solvers do), interleaved in one process; microseconds per launch
(median of ``--rounds`` rounds) and the ratio ordinary / bound. Then the same for the
real kernel that motivated it: the 20-argument substitution of the large-strain
preconditioner (``bench/substitution.py`` measures it in full). It asserts nothing.

Usage::

    python bench/launch.py
    python bench/launch.py --repeat 2000 --rounds 5 --threads 1
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))


def _kernels():
    import taichi as ti

    A = ti.types.ndarray(dtype=ti.f64, ndim=1)

    @ti.kernel
    def k0(n: ti.i32):
        for _ in range(1):
            pass

    @ti.kernel
    def k1(a0: A, n: ti.i32):
        for _ in range(1):
            a0[0] += n

    @ti.kernel
    def k5(a0: A, a1: A, a2: A, a3: A, a4: A, n: ti.i32):
        for _ in range(1):
            a0[0] += n

    @ti.kernel
    def k20(a0: A, a1: A, a2: A, a3: A, a4: A, a5: A, a6: A, a7: A, a8: A, a9: A,
            b0: A, b1: A, b2: A, b3: A, b4: A, b5: A, b6: A, b7: A, b8: A, b9: A,
            n: ti.i32):
        for _ in range(1):
            a0[0] += n

    return {0: k0, 1: k1, 5: k5, 20: k20}


def _time(fn, repeat: int) -> float:
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args(argv)
    import numpy as np
    import taichi as ti

    from tcallus import runtime
    from tcallus.bound_kernel import BoundKernel

    runtime.init("cpu", threads=args.threads)
    kernels = _kernels()
    print(f"{'arguments':>10} {'kind':>11} {'ordinary us':>12} {'bound us':>9} {'x':>6}")
    for kind in ("numpy", "ti.ndarray"):
        for n_arr, kernel in kernels.items():
            if kind == "numpy":
                arrays = [np.zeros(16) for _ in range(n_arr)]
            else:
                arrays = [ti.ndarray(ti.f64, 16) for _ in range(n_arr)]
            bound = BoundKernel(kernel, *arrays, 1)
            bound()
            ordinary, fast = [], []
            for r in range(args.rounds):
                ordinary.append(_time(lambda: kernel(*arrays, 1), args.repeat))

                def launch():
                    bound.update(n_arr, 1)
                    bound()

                fast.append(_time(launch, args.repeat))
            o, b = statistics.median(ordinary), statistics.median(fast)
            print(f"{n_arr:>10} {kind:>11} {o:12.1f} {b:9.1f} {o / b:6.1f}", flush=True)
    _substitution(args)


def _substitution(args):
    """The 20-argument substitution kernel on the default 2D grid's day-0 factor."""
    import numpy as np

    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation
    from tcallus.linsolve.direct import solve_kernels as sk

    sim = HealingSimulation(Config.default().replace(**{"mechanics.kinematics": "small"}))
    state = sim.initial_state()
    sim.advance(state)
    solver = getattr(sim.poro.solver, "inner", sim.poro.solver)
    b = np.random.default_rng(0).standard_normal(sim.poro.system.n)
    solver._compiled_solve(b, "single")  # loads the factor in float32, binds the launch
    sub = solver._subst
    fwd, bwd = sub.factors["single"]
    launch = sub._launches["single"]

    def ordinary():
        sk.substitute(b, sub._x, sub.y, sub.order, fwd, bwd, sub.own_start, sub.own_size,
                      sub.fac_off, sub.bnd_ptr, sub.bnd_pos, sub.top_index, sub.task_first,
                      sub.task_end, sub.tops, sub.top_pos, sub.sign, sub.acc, sub.delta,
                      sub.task_first.size <= 1)

    def bound():
        sub._b[:] = b
        launch()

    reps = max(args.repeat // 20, 10)
    o = statistics.median(_time(ordinary, reps) for _ in range(args.rounds))
    f = statistics.median(_time(bound, reps) for _ in range(args.rounds))
    print(f"\nsubstitution (L0, {sim.poro.system.n} unknowns, single precision): ordinary "
          f"{o / 1e3:.3f} ms, bound {f / 1e3:.3f} ms ({o / f:.2f}x)")
    sim.poro.solver.close()


if __name__ == "__main__":
    main()
