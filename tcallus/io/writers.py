"""Run-folder writers: observers of the daily loop that do all the I/O.

A run folder holds::

    config.toml        resolved configuration, tcallus version, command line
    history.csv        one row per finished day (appended and flushed daily)
    summary.json       ifs_initial, day IFS < 0.01, bridging day, days run, status
    fields/day_NNNN.npz per-element and nodal fields of the saved days (see below)
    vtk/day_NNNN.vtu   the same fields for ParaView (meshio), vtk/healing.pvd time series
    state/             the resume checkpoint of the last finished day (always float64)
    figures/*.png      tissue maps, IFS, probe stimuli, figures/tissue_maps.gif (at the end)

Which days are saved (:meth:`FieldWriter.from_config`, ``[output]`` of the
config): day 0, the tissue-map days (``output.map_days``), the last day and
every ``output.fields_every``-th day (npz) / ``output.vtk_every``-th day (vtu),
stored as ``output.precision`` (float32 by default: the figures, ``tcallus
plot`` and ParaView need no more); ``output.full = true`` saves every day in
float64. history.csv holds every day whatever is saved.

Units of the saved arrays (:data:`FIELD_UNITS`; each npz also carries them as
the JSON string ``units``): lengths and displacements mm, pressure and
stresses MPa, E MPa, permeability mm^4/(N s), fluid velocity and Darcy flux
um/s, strains, stimulus and fractions dimensionless, cell density in units
of n_max, IFS dimensionless.
"""
from __future__ import annotations

import csv
import io
import json
import logging
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..healing.measures import bridging_summary
from ..healing.stimuli import UNITS as STIMULUS_UNITS

log = logging.getLogger(__name__)

#: the nodal fields of the 2D (u_r, u_z, p) and the 3D model (u_x, u_y, u_z, p)
NODAL_FIELDS = ("u_r", "u_x", "u_y", "u_z", "p")
#: the grid and bookkeeping arrays of each npz, kept at their own dtype (the node
#: coordinates: r_nodes, z_nodes in 2D; x_nodes, y_nodes, z_nodes in 3D)
GRID_ARRAYS = ("r_nodes", "x_nodes", "y_nodes", "z_nodes", "region", "active", "day", "ifs")
PRECISIONS = {"float32": np.float32, "float64": np.float64}

#: unit of every saved array (npz key, vtu array name); "-" = dimensionless
FIELD_UNITS = {
    "r_nodes": "mm", "x_nodes": "mm", "y_nodes": "mm", "z_nodes": "mm", "region": "region code (tcallus.healing.geometry)",
    "active": "bool", "day": "day", "ifs": "-",
    "cells": "n_max (cell density / cells.n_max)", "E": "MPa", "nu": "-",
    "permeability_mm4": "mm^4/(N s)", "porosity": "-", "stimulus": "-",
    "tissue_code": "TissueCode (tcallus.healing.tissues)",
    "octahedral_shear_strain": "-", "darcy_flux_um_s": "um/s",
    "interstitial_velocity_um_s": "um/s", "fluid_velocity_um_s": "um/s",
    "pore_pressure_mpa": "MPa", "hydrostatic_stress_mpa": "MPa",
    "u_r": "mm", "u_x": "mm", "u_y": "mm", "u_z": "mm", "p": "MPa", "displacement": "mm",
}


def field_unit(name: str) -> str:
    """Unit of a saved array: :data:`FIELD_UNITS`, ``fraction_*`` and ``eps_*`` dimensionless,
    else the stimulus unit (:data:`tcallus.healing.stimuli.UNITS`)."""
    if name in FIELD_UNITS:
        return FIELD_UNITS[name]
    if name.startswith(("fraction_", "eps_")):
        return "-"
    if name in STIMULUS_UNITS:  # e.g. the derived stimuli
        return STIMULUS_UNITS[name]
    return "see docs/model.md"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write via a temporary file and rename, so a crash never leaves half a file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


class HistoryWriter:
    """Appends one CSV row per day (header from the first row)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._fields = None
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, newline="") as f:
                self._fields = next(csv.reader(f), None)
        self.rows: list[dict] = []

    def on_day(self, sim, result) -> None:
        row = result.row
        new = self._fields is None
        if new:
            self._fields = list(row)
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self._fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
            f.flush()
            os.fsync(f.fileno())
        self.rows.append(row)


def read_history(path: Path) -> list[dict]:
    """The rows of a history.csv as ``{column: float}``.

    A last line cut short (a process killed while it appended the row: fewer
    fields than the header, or a field that is not a number) is left out with a
    warning; such a line anywhere else raises ``ValueError`` naming the file
    and the line.
    """
    path = Path(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        raw = list(reader)
        header = reader.fieldnames or []
    rows = []
    for i, r in enumerate(raw):
        try:
            if None in r or any(v is None or v == "" for v in r.values()):
                raise ValueError("fewer or more fields than the header")
            rows.append({k: float(v) for k, v in r.items()})
        except ValueError as exc:
            line = i + 2  # 1-based, after the header
            if i == len(raw) - 1:
                log.warning("%s: last line %d is incomplete (%s; a run stopped while writing "
                            "it): left out", path, line, exc)
                break
            raise ValueError(f"{path}: line {line} is malformed ({exc}); the file has "
                             f"{len(header)} columns") from None
    return rows


class FieldWriter:
    """Per-day ``.npz`` fields and ParaView ``.vtu`` files with a ``.pvd`` series.

    Saves day 0, ``always_days`` (the tissue-map days), the last day
    (:meth:`finish`) and every ``every``-th day (npz) / ``vtk_every``-th day
    (vtu; None = ``every``); 0 = none besides those. Float arrays of the
    fields are stored as ``precision`` (the grid coordinates stay float64).
    """

    def __init__(self, folder: Path, every: int = 1, vtk: bool = True, always_days=(),
                 vtk_every: int | None = None, precision: str = "float64"):
        if precision not in PRECISIONS:
            raise ValueError(f"precision={precision!r}; allowed: {', '.join(PRECISIONS)}")
        self.folder = Path(folder)
        self.every = int(every)
        self.vtk_every = self.every if vtk_every is None else int(vtk_every)
        self.vtk = bool(vtk)
        self.always = set(int(d) for d in always_days)
        self.dtype = PRECISIONS[precision]
        (self.folder / "fields").mkdir(parents=True, exist_ok=True)
        if self.vtk:
            (self.folder / "vtk").mkdir(parents=True, exist_ok=True)
        self._last = None

    @classmethod
    def from_config(cls, folder: Path, output) -> "FieldWriter":
        """The writer of an ``[output]`` section (:class:`tcallus.config.OutputConfig`);
        ``output.full``: every day, float64."""
        if output.full:
            return cls(folder, every=1, vtk=output.vtk, always_days=output.map_days,
                       vtk_every=1, precision="float64")
        return cls(folder, every=output.fields_every, vtk=output.vtk,
                   always_days=output.map_days, vtk_every=output.vtk_every,
                   precision=output.precision)

    def _due(self, day: int, every: int) -> bool:
        return day == 0 or day in self.always or (every > 0 and day % every == 0)

    def wants_fields(self, day: int) -> bool:
        return self._due(day, self.every)

    def wants_vtk(self, day: int) -> bool:
        return self.vtk and self._due(day, self.vtk_every)

    def wants(self, day: int) -> bool:
        """Whether :meth:`write` has anything to write on ``day``."""
        return self.wants_fields(day) or self.wants_vtk(day)

    def remember(self, sim, result) -> None:
        """Keep the latest day, for :meth:`finish`."""
        self._last = (sim, result)

    def finish(self) -> None:
        """Write the last day's files that ``every`` / ``vtk_every`` skipped."""
        if self._last is not None:
            sim, result = self._last
            name = f"day_{result.day:04d}"
            self.write(sim, result, fields=not (self.folder / "fields" / f"{name}.npz").exists(),
                       vtk=self.vtk and not (self.folder / "vtk" / f"{name}.vtu").exists())

    def write(self, sim, result, fields: bool | None = None, vtk: bool | None = None) -> None:
        """The day's npz and vtu (None: as :meth:`wants_fields` / :meth:`wants_vtk` say)."""
        fields = self.wants_fields(result.day) if fields is None else fields
        vtk = self.wants_vtk(result.day) if vtk is None else vtk
        g = sim.grid
        data = {k: _stored(v, self.dtype) for k, v in result.fields.items()}
        if fields:
            arrays = {**g.coordinate_arrays(), "region": sim.region, "active": g.active,
                      "day": np.array(result.day), "ifs": np.array(result.ifs)}
            arrays.update(data)
            arrays["units"] = np.array(json.dumps({k: field_unit(k) for k in arrays}))
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)
            atomic_write_bytes(self.folder / "fields" / f"day_{result.day:04d}.npz", buf.getvalue())
        if vtk:
            write_vtu(self.folder / "vtk" / f"day_{result.day:04d}.vtu", g, sim.region, data)
            write_pvd(self.folder / "vtk")


def _stored(value, dtype) -> np.ndarray:
    """A field as saved: float arrays in ``dtype``, others unchanged."""
    v = np.asarray(value)
    return v.astype(dtype, copy=False) if np.issubdtype(v.dtype, np.floating) else v


def write_vtu(path: Path, grid, region, fields: dict) -> None:
    """Active elements as VTK cells (2D: quads, r -> x, z -> y; 3D: hexahedra) with cell
    and point data (floats in the dtype of ``fields``; units: :data:`FIELD_UNITS`) and
    the displacement vector."""
    import meshio

    pts, kind, cells = grid.vtk_cells()
    act = grid.active.ravel()
    cell_data = {"region": [np.asarray(region).ravel()[act].astype(np.int32)]}
    point_data = {}
    for k, v in fields.items():
        v = np.asarray(v)
        if k in NODAL_FIELDS:
            point_data[k] = v.ravel()
        elif v.size == grid.n_elements:
            cell_data[k] = [v.ravel()[act]]
    comps = [k for k in ("u_r", "u_x", "u_y", "u_z") if k in point_data]
    vec = [point_data[k] for k in comps]
    vec += [np.zeros_like(vec[0])] * (3 - len(vec))
    point_data["displacement"] = np.stack(vec, axis=1)
    mesh = meshio.Mesh(pts, [(kind, cells)], point_data=point_data, cell_data=cell_data)
    tmp = Path(path).with_name("." + Path(path).name + ".tmp")  # never matches day_*.vtu
    try:
        meshio.write(tmp, mesh, file_format="vtu")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_pvd(vtk_folder: Path, name: str = "healing.pvd") -> Path:
    """ParaView collection of every ``day_NNNN.vtu`` in the folder (timestep = day)."""
    vtk_folder = Path(vtk_folder)
    root = ET.Element("VTKFile", type="Collection", version="0.1")
    coll = ET.SubElement(root, "Collection")
    for f in sorted(p for p in vtk_folder.glob("day_*.vtu") if p.stem[4:].isdigit()):
        day = int(f.stem.split("_")[1])
        ET.SubElement(coll, "DataSet", timestep=str(day), group="", part="0", file=f.name)
    ET.indent(root)
    path = vtk_folder / name
    atomic_write_bytes(path, ET.tostring(root, xml_declaration=True, encoding="utf-8"))
    return path


def read_pvd(path: Path) -> list[tuple[float, Path]]:
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), Path(path).parent / d.get("file")) for d in root.iter("DataSet")]


def summarise(rows: list[dict], bridged_day, status: str, extra: dict | None = None) -> dict:
    """summary.json content from the history rows."""
    ifs = [r["ifs"] for r in rows]
    below = next((int(r["day"]) for r in rows if r["ifs"] < 0.01), None)
    out = {
        "status": status,
        "days_run": int(rows[-1]["day"]) if rows else -1,
        "ifs_initial": float(ifs[0]) if ifs else None,
        "ifs_final": float(ifs[-1]) if ifs else None,
        "day_ifs_below_0.01": below,
        "bridging_day": bridged_day,
        **bridging_summary(rows, bridged_day),
    }
    if extra:
        out.update(extra)
    return out


def write_summary(folder: Path, summary: dict) -> None:
    atomic_write_text(Path(folder) / "summary.json", json.dumps(summary, indent=2) + "\n")
