"""The poroelastic analysis of the voxelised callus for the daily loop (model.dimension = 3).

:class:`VoxelMechanics` is to the 3D model what :class:`~tcallus.poro.ramp.PoroelasticModel`
is to the axisymmetric one, with the same methods the loop calls (``set_materials``,
``run``, ``stimuli``, ``nodal_fields``, ``n_unknowns``): the small-strain u-p model on
the hexahedral Q1-Q1 element (:class:`~tcallus.poro.structured_model.StructuredPoroModel`)
with the boundary conditions of the section's symmetry reduction
(:func:`boundary_conditions`: the quarter for the axial force, the half for bending or
shear, the full section for torsion; the fracture plane symmetric or antisymmetric), the
loads as tractions on the cortex end, the drained faces p = 0, and optionally fixator
springs (:func:`fixator_spring`) and displacement control.

Per day: the element matrices of the day's materials (one kernel and five bincounts,
the sparsity plans are made once), one set-up of the linear solver (every ramp step has
the same dt), one solve per ramp step. Units: mm, N, MPa, s.
"""
from __future__ import annotations

import numpy as np

from ..poro.assembly import ElementMaterials
from ..poro.ramp import RampResult
from ..poro.structured_model import StructuredBC, StructuredPoroModel
from .geometry3d import CallusModel3D

#: the nodal fields of a day (mm, mm, mm, MPa)
NODAL_NAMES = ("u_x", "u_y", "u_z", "p")


def boundary_conditions(geometry: CallusModel3D, *, force: float, bending_moment: float,
                        torque: float, shear_force: float = 0.0) -> StructuredBC:
    """The model's supports and loads (module docstring), the loads at their peak: the
    axial ``force`` (N, compressive, of the full bone), the ``bending_moment`` about x and
    the ``torque`` about z (N m), the transverse ``shear_force`` along y (N) as tractions
    on the cortex end, each the model's share of the full bone's
    (:attr:`CallusModel3D.share`) through the areas and moments of the voxelised end
    (exact for the Q1 face loads: the nodal moments equal the faces').

    z = 0: symmetric (u_z = 0) for the axial force and bending; antisymmetric for torsion
    and shear (u_x = u_y = 0 and p = 0, u_z free: the fracture plane does not move
    sideways or turn, the fragments move opposite ways). Torsion alone: u_z = 0 at three
    nodes on the axis lines of the plane (x = 0 or y = 0, where the warping of the 4-fold
    symmetric section vanishes) against the rigid translation and tilts that the plane
    leaves free. Shear: the loaded cortex end is guided (its u_z one shared unknown: it
    moves along the axis but cannot tilt, as held by a fixator's pins) and u_z = 0 at the
    axis node of the fracture plane (whose sections rotate under shear, so no further u_z
    is held). x = 0 (quarter, half): u_x = 0; y = 0
    (quarter): u_y = 0; the half model's translation along y in bending: u_y = 0 at the
    node on the bone axis of the fracture plane. On the full length (both fragments,
    :attr:`CallusModel3D.full_length`) there is no condition on z = 0: the far cortex end
    z = -L is clamped (all three components), the loads as above on z = L (the shear
    case's end guided). No rigid motion is left free (tested)."""
    g = geometry.grid
    faces, areas = geometry.load_faces, geometry.load_areas
    xyz = g.node_coordinates()
    xf, yf = (xyz[faces, d].mean(axis=1) for d in (0, 1))  # face centres
    share = geometry.share
    tractions = []
    if force:
        tractions.append((faces, areas, 2, -float(force) * share / float(areas.sum())))
    if bending_moment:
        I_x = float(np.sum(areas * yf ** 2)) / share  # of the full end, mm^4
        tractions.append((faces, areas, 2, 1e3 * float(bending_moment) * yf / I_x))
    fixed = {(2, 0): (2,)}
    drained_nodes = geometry.drained_nodes.copy()
    fixed_nodes, tied = [], []
    if geometry.full_length:  # no fracture-plane condition: the far cortex end clamped
        fixed = {}
        fixed_nodes = [(int(n), c) for n in np.unique(geometry.far_faces) for c in (0, 1, 2)]
    elif torque or shear_force:
        fixed = {(2, 0): (0, 1)}
        drained_nodes |= g.boundary_nodes(2, 0)
    if torque:
        J = float(np.sum(areas * (xf ** 2 + yf ** 2))) / share  # polar, of the full end
        tau = 1e3 * float(torque) / J
        tractions += [(faces, areas, 0, -tau * yf), (faces, areas, 1, tau * xf)]
    if shear_force:
        tractions.append((faces, areas, 1, float(shear_force) * share / float(areas.sum())))
        if not geometry.full_length:
            fixed_nodes = [(_axis_line_nodes(g)[0], 2)]
        end = np.unique(faces)  # guided: the cortex end's u_z one unknown (it cannot tilt)
        tied = [np.stack([end, np.full(end.size, 2)], axis=1)]
    elif torque and not geometry.full_length:
        fixed_nodes = [(n, 2) for n in _axis_line_nodes(g)]
    if geometry.grid.axes[0][0] >= 0:
        fixed[(0, 0)] = (0,)
    if geometry.grid.axes[1][0] >= 0:
        fixed[(1, 0)] = (1,)
    elif not (torque or shear_force or geometry.full_length):
        # the half model: only the fracture plane's u_z and the x = 0 plane's u_x hold it,
        # so its translation along y is free; one node's u_y holds it (no load along y,
        # so it takes no force). The full section under symmetric loads (built directly,
        # not by the config, which takes it only with a torque): its translation along x
        # and turn about z as well, by u_x at the axis node and at its +y neighbour
        axis_node, _, y_node = _axis_line_nodes(g)
        fixed_nodes = [(axis_node, 1)]
        if geometry.grid.axes[0][0] < 0:
            fixed_nodes += [(axis_node, 0), (y_node, 0)]
    return StructuredBC(fixed=fixed, drained_nodes=drained_nodes, face_tractions=tractions,
                        fixed_nodes=fixed_nodes, tied=tied)


def end_motion(grid, faces: np.ndarray, areas: np.ndarray, kind: str) -> np.ndarray:
    """The vector g (n_nodes, 3) with g . u = a mean motion of the end faces
    (area-weighted): ``u_z`` (mean axial displacement), ``u_y`` (mean displacement along
    y), ``rot_x`` (rotation about x: the slope of u_z in y), ``rot_y`` (about y: minus
    the slope of u_z in x), ``rot_z`` (about z, mm^-1)."""
    w = np.zeros(grid.n_nodes)
    np.add.at(w, faces.ravel(), np.repeat(areas / 4.0, 4))
    w /= w.sum()
    X = grid.node_coordinates()
    vec = np.zeros((grid.n_nodes, 3))
    if kind in ("u_z", "u_y"):
        vec[:, 2 if kind == "u_z" else 1] = w
    elif kind in ("rot_x", "rot_y"):
        c = X[:, 1] if kind == "rot_x" else X[:, 0]
        c = c - w @ c
        vec[:, 2] = (1.0 if kind == "rot_x" else -1.0) * w * c / np.sum(w * c ** 2)
    elif kind == "rot_z":
        x, y = X[:, 0], X[:, 1]
        r2 = np.sum(w * (x ** 2 + y ** 2))
        vec[:, 0], vec[:, 1] = -w * y / r2, w * x / r2
    else:
        raise ValueError(f"end motion {kind!r}; allowed: u_z, u_y, rot_x, rot_y, rot_z")
    return vec


#: (section, antisymmetric fracture plane) -> the fixator springs whose motion is free
#: on a reduced model (z >= 0; elsewhere symmetry holds it)
FIXATOR_SECTIONS = {("quarter", False): ("axial",), ("half", False): ("axial", "bending"),
                    ("half", True): ("shear",), ("full", True): ("torsional", "shear")}
#: section -> the fixator springs that act on the full-length model
FIXATOR_FULL_LENGTH = {"quarter": ("axial",), "half": ("axial", "bending", "shear"),
                       "full": ("axial", "bending", "torsional", "shear")}
#: fixator spring -> (history column, the load it shares, model units -> the column's)
FIXATOR_COLUMNS = {"axial": ("fixator_force_n", "force_n", 1.0),
                   "bending": ("fixator_moment_nm", "bending_moment_nm", 1e-3),
                   "torsional": ("fixator_torque_nm", "torque_nm", 1e-3),
                   "shear": ("fixator_shear_force_n", "shear_force_n", 1.0)}
FIXATOR_SHARES = {"axial": "callus_load_share", "bending": "callus_moment_share",
                  "torsional": "callus_torque_share", "shear": "callus_shear_share"}


def fixator_motions(geometry: CallusModel3D) -> tuple[str, ...]:
    """The fixator springs whose motion the model leaves free (:data:`FIXATOR_SECTIONS`,
    :data:`FIXATOR_FULL_LENGTH`)."""
    if geometry.full_length:
        return FIXATOR_FULL_LENGTH[geometry.section]
    return FIXATOR_SECTIONS.get((geometry.section, geometry.antisymmetric), ())


def fixator_spring(geometry: CallusModel3D, name: str, stiffness: float):
    """The model's spring of a fixator (full-bone ``stiffness``: N/mm axial and shear,
    N m/rad bending and torsional) on the loaded cortex end's mean motion (area-weighted,
    :func:`end_motion`): the mean axial displacement, the mean displacement along y, the
    rotation about x (the slope of u_z in y) or about z. Pin to pin the fixator spans
    both fragments: on a reduced model (z >= 0) twice the end's motion, on the full
    length (the far end held) the end's motion; the model holds its share of the
    section: k_model = (2 or 1) x share x k (x 1e3 for N m -> N mm)."""
    kind, unit = {"axial": ("u_z", 1.0), "bending": ("rot_x", 1e3),
                  "torsional": ("rot_z", 1e3), "shear": ("u_y", 1.0)}[name]
    vec = end_motion(geometry.grid, geometry.load_faces, geometry.load_areas, kind)
    spans = 1.0 if geometry.full_length else 2.0
    return vec, spans * geometry.share * unit * float(stiffness)


def _axis_line_nodes(grid) -> list[int]:
    """Three active nodes of the plane z = 0 on the lines x = 0 and y = 0: the one on the
    bone axis and its nearest neighbours along +x and +y."""
    x, y, _ = grid.axes
    i0, j0 = int(np.argmin(np.abs(x))), int(np.argmin(np.abs(y)))
    shape = grid.node_shape
    active = grid.active_nodes()
    nodes = [int(np.ravel_multi_index((i, j, 0), shape))
             for i, j in ((i0, j0), (i0 + 1, j0), (i0, j0 + 1))]
    if not all(active[n] for n in nodes):
        raise ValueError("torsion: the nodes at the bone axis of the fracture plane are not "
                         "in the model")
    return nodes


class VoxelMechanics:
    """The 3D model's daily ramp (module docstring): the section's supports and loads
    (:func:`boundary_conditions`; ``force`` N, ``bending_moment`` and ``torque`` N m,
    ``shear_force`` N, all of the full bone), the ``fixator`` springs (name -> full-bone
    stiffness, :func:`fixator_spring`), displacement control (``peak_ifm`` mm) and a
    ``sliding_nail`` (:func:`tcallus.healing.nail.sliding_interface`, along z);
    ``solver``: a linear solver of :mod:`tcallus.linsolve` (None: the direct one)."""

    nodal_names = NODAL_NAMES
    #: no day-to-day memory (large strain's predictor is 2D only)
    formulation = None

    def __init__(self, geometry: CallusModel3D, materials: ElementMaterials, *, solver,
                 stab_factor: float, force: float = 500.0, bending_moment: float = 0.0,
                 torque: float = 0.0, fixator: dict | None = None, peak_ifm: float = 0.0,
                 shear_force: float = 0.0, sliding_nail: bool = False):
        self.geometry = geometry
        self.loads = {"force_n": float(force), "bending_moment_nm": float(bending_moment),
                      "torque_nm": float(torque), "shear_force_n": float(shear_force)}
        #: displacement control: the imposed peak IFM (mm, compression positive), 0 = off
        self.peak_ifm = float(peak_ifm)
        self.reaction_n = None  # the force found at the last step (displacement control)
        # under displacement control the load is the unit axial force (1 N), scaled each step
        self.bc = boundary_conditions(geometry, force=1.0 if self.peak_ifm else force,
                                      bending_moment=bending_moment, torque=torque,
                                      shear_force=shear_force)
        #: the fixator's springs that act in this section: (name, full-bone stiffness)
        free = fixator_motions(geometry)
        self.fixator = [(name, k) for name, k in (fixator or {}).items()
                        if k > 0 and name in free]
        if self.fixator:
            self.bc.springs = [fixator_spring(geometry, name, k) for name, k in self.fixator]
        if sliding_nail:  # the nail's axial displacement its own at the interface
            from .nail import sliding_interface

            g = geometry.grid
            nodes, elems = sliding_interface(geometry.region, g.element_nodes(), g.n_nodes,
                                             g.active)
            self.bc.slide = (nodes, elems, 2)
        self._porosity = np.asarray(materials.porosity, dtype=float).ravel()
        self.model = StructuredPoroModel(geometry.grid, self.bc, **self._arrays(materials),
                                         stab_factor=stab_factor, solver=solver)

    def _arrays(self, m: ElementMaterials) -> dict:
        act = self.geometry.grid.active.ravel()
        out = {}
        for k, fill in (("E", 1.0), ("nu", 0.3), ("perm", 1.0)):
            a = np.asarray(getattr(m, k), dtype=float).ravel()
            out[k] = np.where(act, a, fill)  # inactive voxels: any finite value
        out["alpha"] = 1.0 if m.alpha is None else np.asarray(m.alpha, float).ravel()
        out["storage"] = 0.0 if m.storage is None else np.asarray(m.storage, float).ravel()
        return out

    @property
    def n_unknowns(self) -> int:
        return int(self.model.n_u + self.model.n_p)

    @property
    def solver(self):
        return self.model.solver

    def set_materials(self, materials: ElementMaterials) -> None:
        self._porosity = np.asarray(materials.porosity, dtype=float).ravel()
        self.model.set_materials(**self._arrays(materials))

    def run(self, times, factors) -> RampResult:
        """The ramp: every load of the constructor times ``factors`` (one per step) at
        ``times`` (s); the state at the last step in ``x``."""
        times = np.asarray(times, dtype=float)
        stats = self.model.solver.stats
        before = [int(stats["iterations"])]

        def record(t, x):
            its = int(stats["iterations"]) - before[0]
            before[0] = int(stats["iterations"])
            return its

        factors = np.asarray(factors, dtype=float)
        if self.peak_ifm:
            # the fragment end's mean u_z = -IFM / 2 (the other fragment is the mirror
            # image); on the full length the ends' relative mean u_z = -IFM
            m3 = self.geometry
            g = np.zeros((m3.grid.n_nodes, 3))
            g[m3.ifs_nodes, 2] = m3.ifs_weights
            half = 0.5
            if m3.full_length:  # the relative movement of the two fragment ends
                g[m3.far_ifs_nodes, 2] = -m3.ifs_weights
                half = 1.0
            states, forces = self.model.run_controlled(times, -half * self.peak_ifm * factors, g)
            self.reaction_n = float(forces[-1])
            its = [record(t, x) for t, x in zip(times, states)]
        else:
            its = self.model.run(times, factors, record=record)
        x = self._last
        return RampResult(x=x, times=times, iterations=its, newton_iterations=[1] * len(its))

    @property
    def _last(self) -> np.ndarray:
        return self.model.last_state

    def day_row(self, x: np.ndarray, factor: float) -> dict[str, float]:
        """History columns of the day's loads: under displacement control the axial force
        the imposed IFM needed, ``reaction_force_n`` (N, compression positive); with a
        fixator its loads and the callus's shares (:meth:`fixator_row`)."""
        out = {}
        if self.peak_ifm:
            out["reaction_force_n"] = self.reaction_n
        if self.fixator:
            out.update(self.fixator_row(x, factor))
        return out

    def fixator_row(self, x: np.ndarray, factor: float) -> dict[str, float]:
        """The fixator's loads at peak (full bone: N, N m) and the callus's shares of the
        applied loads (``factor``: the day's peak fraction of the configured loads; under
        displacement control the axial load is the reaction)."""
        out = {}
        forces = self.model.spring_forces(x) / self.geometry.share  # model -> full bone
        for (name, _), f in zip(self.fixator, forces):
            column, load_key, scale = FIXATOR_COLUMNS[name]
            value = abs(float(f)) * scale
            out[column] = value
            applied = abs(self.loads[load_key]) * factor
            if self.peak_ifm and load_key == "force_n":
                applied = abs(self.reaction_n)
            # the callus carries what the fixator does not (nan: no such load applied)
            out[FIXATOR_SHARES[name]] = 1.0 - value / applied if applied > 0 else float("nan")
        return out

    def stimuli(self, x: np.ndarray, velocity: str = "interstitial") -> dict:
        """Per-voxel stimuli of the state ``x`` (flat; the keys of
        :meth:`StructuredPoroModel.stimuli`)."""
        return self.model.stimuli(x, porosity=self._porosity, velocity=velocity)

    def nodal_fields(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """{u_x, u_y, u_z (mm), p (MPa)} per node (flat, the grid's node order)."""
        u, p = self.model.nodal(x)
        return {"u_x": u[:, 0], "u_y": u[:, 1], "u_z": u[:, 2], "p": p}
