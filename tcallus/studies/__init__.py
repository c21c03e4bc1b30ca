"""Studies made of many healing runs, each an ordinary run folder.

- :mod:`tcallus.studies.reproduce`: ``tcallus reproduce``, the paper's five
  cell-origin scenarios on a local process pool, their table and figures.

Parameter studies on Dask are :mod:`tcallus.sweep`.
"""
