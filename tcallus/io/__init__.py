"""Run folders: everything a run writes and reads back, outside the model.

- :mod:`tcallus.io.run_folder`: one healing run into a run folder
  (:func:`~tcallus.io.run_folder.run_to_folder`: config.toml, the observers
  that write the days, summary.json, resume, the figures at the end).
- :mod:`tcallus.io.writers`: the folder layout, history.csv, the field files
  (npz, vtu, pvd), summary.json and atomic writes.
- :mod:`tcallus.io.preflight`: a run's cost (substeps, memory, disk, time)
  predicted and refused before day 0.
- :mod:`tcallus.io.checkpoint`: the resume checkpoint of the last finished day.
- :mod:`tcallus.io.lock`: the one-writer lock of a folder.
- :mod:`tcallus.io.signals`: SIGINT/SIGTERM/SIGHUP of entry points as
  :class:`~tcallus.errors.RunInterrupted`.
"""
