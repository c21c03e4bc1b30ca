"""Parameter studies on Dask: ``tcallus sweep SWEEP.toml --out DIR``.

* :mod:`~tcallus.sweep.spec`: the sweep file (base config, varied keys as a
  grid, a list of cases or Latin-hypercube samples); every case's Config is
  built and validated up front.
* :mod:`~tcallus.sweep.task`: the worker side, one case into its own
  ``tcallus run`` folder (skip if finished, resume if killed, errors returned).
* :mod:`~tcallus.sweep.engine`: the client side, a ``dask.distributed`` local
  cluster or an existing scheduler, progress, ``results.csv``.
* :mod:`~tcallus.sweep.results`: rows and figures of the study.
* the ``sweep`` subcommand is :mod:`tcallus.cli.sweep`.

Dask is an optional extra (``pip install 'tcallus[sweep]'``); only
:func:`run_sweep` needs it.

    >>> from tcallus.sweep import load_sweep, run_sweep
    >>> spec = load_sweep("examples/sweep_gap_load.toml")
    >>> res = run_sweep(spec, "runs/gap_load", workers=2)      # doctest: +SKIP
    >>> res.rows[0]["day_ifs_below_0.01"]                       # doctest: +SKIP
"""
from .engine import SweepEngineError, SweepResult, default_workers, run_sweep
from .results import read_results
from .spec import Case, SweepError, SweepSpec, load_sweep, parse_sweep

__all__ = ["Case", "SweepError", "SweepSpec", "SweepEngineError", "SweepResult", "load_sweep",
           "parse_sweep", "run_sweep", "default_workers", "read_results"]
