"""The ``[output]`` configuration section: what each run writes into its folder,
and how (the background writer).
"""
from __future__ import annotations

from dataclasses import dataclass

from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

__all__ = ["OutputConfig"]


@register_section("output")
@dataclass(frozen=True)
class OutputConfig(Section):
    """What each run writes into its folder."""

    _prefix = "output"

    fields_every: int = param(5, "Save the element and nodal fields (fields/day_NNNN.npz) every "
                              "this many days, besides day 0, the map days and the last day "
                              "(always saved); 0 = only those.", "days", min=0)
    vtk: bool = param(True, "Also write the fields as VTK (.vtu) files for ParaView.")
    vtk_every: int = param(10, "Write the VTK files (vtk/day_NNNN.vtu) every this many days, "
                           "besides day 0, the map days and the last day; 0 = only those.",
                           "days", min=0)
    precision: str = param("float32", "Storage precision of the saved fields (npz and vtu); "
                           "the resume checkpoint (state/) is always float64.",
                           choices=("float32", "float64"))
    full: bool = param(False, "Save every day's fields (npz and vtu) in float64, whatever "
                       "fields_every, vtk_every and precision say (about 0.7 MB a day at "
                       "level 0, 11 MB at level 2).")
    figures: bool = param(True, "Draw the figures (tissue maps, IFS and stimulus histories) at "
                          "the end of the run.")
    map_days: tuple[int, ...] = param((1, 2, 5, 11, 15, 20, 30, 60),
                                      "Days of the tissue maps (paper Fig. 6).", "days", min=0,
                                      kind="list[int]")
    background: bool = param(True, "Write each day's fields and checkpoint on a background "
                             "thread while the next day is computed (the files are the same; "
                             "never on a single core). The command line's "
                             "--no-background-writer turns it off.")
