"""The healing model of Lacroix & Prendergast (2002).

- :mod:`tcallus.healing.geometry`: the axisymmetric callus model (regions, cell
  origin layers, boundary node sets).
- :mod:`tcallus.healing.tissues`: Table 1 tissue properties, the integer tissue
  codes and the per-code property table.
- :mod:`tcallus.healing.cells`: the cell-model seam (cells.model) and the
  paper's model, progenitor cells spreading by diffusion (eq. 3) from the
  origins, with the paper's diffusion coefficients;
  :mod:`tcallus.healing.diffusion` holds its finite-volume Taichi kernel.
- :mod:`tcallus.healing.proliferation` (paper eq. 4 with a growth factor),
  :mod:`tcallus.healing.lineages` (MSCs, fibroblasts, chondrocytes,
  osteoblasts), :mod:`tcallus.healing.moving_origin` (the source following the
  callus) and their Taichi kernels, :mod:`tcallus.healing.reaction_diffusion`.
- :mod:`tcallus.healing.stimuli`: the day's element stimuli by name and unit.
- :mod:`tcallus.healing.regulation`: the regulation-rule seam
  (regulation.theory), the Prendergast (1997) rule S = gamma/a + v/b and its
  bands.
- :mod:`tcallus.healing.materials`: the rule of mixtures (paper eq. 2), the
  10-day temporal smoothing (the tissue history) and the tissue fractions.
- :mod:`tcallus.healing.measures`: IFS, bridging and the equilibrium test;
  :mod:`tcallus.healing.history_row`: a day's history.csv row.
- :mod:`tcallus.healing.simulation`: the daily loop (biology, materials,
  mechanics, stimuli, rule) and its state of named arrays.

The predicted cost of a run, checked before day 0, is :mod:`tcallus.io.preflight`.

Nothing here writes a file: run folders, writers and the checkpoint are in
:mod:`tcallus.io`, figures in :mod:`tcallus.plot`.

Nothing here initialises Taichi; entry points call :func:`tcallus.runtime.init`.
"""
