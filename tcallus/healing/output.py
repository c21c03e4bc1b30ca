"""Run-folder writers: observers of the daily loop that do all the I/O.

A run folder holds::

    config.toml        resolved configuration, tcallus version, command line
    history.csv        one row per finished day (appended and flushed daily)
    summary.json       ifs_initial, day IFS < 0.01, bridging day, days run, status
    fields/day_NNNN.npz per-element and nodal fields of the day (see below)
    vtk/day_NNNN.vtu   the same fields for ParaView (meshio), vtk/healing.pvd time series
    figures/*.png      tissue maps, IFS, probe stimuli (written at the end)

Units of the fields: lengths and displacements mm, pressure and stresses MPa,
E MPa, permeability mm^4/(N s), fluid velocity um/s, strains and fractions
dimensionless, cell density in units of n_max.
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

log = logging.getLogger(__name__)

NODAL_FIELDS = ("u_r", "u_z", "p")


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
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


class FieldWriter:
    """Per-day ``.npz`` fields and ParaView ``.vtu`` files with a ``.pvd`` series."""

    def __init__(self, folder: Path, every: int = 1, vtk: bool = True, always_days=()):
        self.folder = Path(folder)
        self.every = int(every)
        self.vtk = bool(vtk)
        self.always = set(int(d) for d in always_days)
        (self.folder / "fields").mkdir(parents=True, exist_ok=True)
        if self.vtk:
            (self.folder / "vtk").mkdir(parents=True, exist_ok=True)
        self._last = None

    def wants(self, day: int) -> bool:
        return day == 0 or day in self.always or (self.every > 0 and day % self.every == 0)

    def on_day(self, sim, result) -> None:
        self.remember(sim, result)
        if self.wants(result.day):
            self.write(sim, result)

    def remember(self, sim, result) -> None:
        """Keep the latest day, for :meth:`finish`."""
        self._last = (sim, result)

    def finish(self) -> None:
        """Write the last day if it was skipped by ``every``."""
        if self._last is not None:
            sim, result = self._last
            if not (self.folder / "fields" / f"day_{result.day:04d}.npz").exists():
                self.write(sim, result)

    def write(self, sim, result) -> None:
        g = sim.grid
        arrays = {"r_nodes": g.r_nodes, "z_nodes": g.z_nodes, "region": sim.region,
                  "active": g.active, "day": np.array(result.day), "ifs": np.array(result.ifs)}
        arrays.update({k: np.asarray(v) for k, v in result.fields.items()})
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        atomic_write_bytes(self.folder / "fields" / f"day_{result.day:04d}.npz", buf.getvalue())
        if self.vtk:
            write_vtu(self.folder / "vtk" / f"day_{result.day:04d}.vtu", g, sim.region, result.fields)
            write_pvd(self.folder / "vtk")


def write_vtu(path: Path, grid, region, fields: dict) -> None:
    """Active elements as VTK quads (r -> x, z -> y) with cell and point data."""
    import meshio

    R, Z = grid.node_coords()
    pts = np.stack([R.ravel(), Z.ravel(), np.zeros(R.size)], axis=1)
    act = grid.active.ravel()
    cells = grid.element_nodes()[act]
    cell_data = {"region": [np.asarray(region).ravel()[act].astype(np.int32)]}
    point_data = {}
    for k, v in fields.items():
        v = np.asarray(v)
        if k in NODAL_FIELDS:
            point_data[k] = v.ravel()
        elif v.size == grid.n_elements:
            cell_data[k] = [v.ravel()[act].astype(np.float32)]  # ParaView: f32 halves the size
    point_data["displacement"] = np.stack(
        [np.asarray(fields["u_r"]).ravel(), np.asarray(fields["u_z"]).ravel(), np.zeros(R.size)], axis=1)
    mesh = meshio.Mesh(pts, [("quad", cells)], point_data=point_data, cell_data=cell_data)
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
    }
    if extra:
        out.update(extra)
    return out


def write_summary(folder: Path, summary: dict) -> None:
    atomic_write_text(Path(folder) / "summary.json", json.dumps(summary, indent=2) + "\n")
