"""Studies made of many healing runs, each an ordinary run folder.

- :mod:`tcallus.studies.case`: one case into its run folder (the folder lock,
  skip when finished, resume from a checkpoint, ``sweep_case.json``).
- :mod:`tcallus.studies.runner`: the study runner, cases on a local process
  pool or on Dask, the same events and results.
- :mod:`tcallus.studies.reproduce`: ``tcallus reproduce``, the paper's five
  cell-origin scenarios on the runner, their table and figures.

Parameter studies (``tcallus sweep``) are :mod:`tcallus.sweep`, on the same runner.
"""
