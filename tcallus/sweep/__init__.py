"""Parameter studies: ``tcallus sweep SWEEP.toml --out DIR``.

* :mod:`~tcallus.sweep.spec`: the sweep file (base config, varied keys as a
  grid, a list of cases or Latin-hypercube samples); every case's Config is
  built and validated up front.
* :mod:`~tcallus.sweep.engine`: the client side: the cases to the study
  runner (:mod:`tcallus.studies.runner`: a local Dask cluster, an existing
  scheduler or, without Dask, a local process pool), progress, ``results.csv``.
  Each case is :func:`tcallus.studies.case.run_case` (skip if finished,
  resume if killed, errors returned), as in ``tcallus reproduce``.
* :mod:`~tcallus.sweep.results`: rows and figures of the study.
* the ``sweep`` subcommand is :mod:`tcallus.cli.sweep`.

Dask is an optional extra (``pip install 'tcallus[sweep]'``): without it
:func:`run_sweep` runs the cases on a local process pool; a ``scheduler``
needs it.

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
