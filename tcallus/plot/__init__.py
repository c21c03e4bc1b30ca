"""Figures (matplotlib, Agg, no pyplot state), from saved run folders.

- :mod:`tcallus.plot.figures`: tissue maps (paper Fig. 6) and their animation,
  IFS against day (Fig. 9), probe stimuli (Figs 7-8).
- :mod:`tcallus.plot.regions`: the quarter model's regions, cell origins and
  boundary node sets.
- :mod:`tcallus.plot.replot`: a run folder's figures from its saved files
  (``tcallus plot DIR``, and the end of every run).
"""
