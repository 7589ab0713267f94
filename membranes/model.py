"""Membrane model components: the cell (and optionally a nucleus) as spring networks (Eq. 6-16).

The component owns the membranes' vertex state (flat arrays, lattice units: positions in grid-node
coordinates, node (i, j, k) at (i, j, k)) and adds their internal forces at the start of each step.
Moduli are given in SI; Eq. 12 and Eq. 16 convert a shear modulus G or a bending modulus k_c instead.
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from core.errors import BLEW_UP, LOST_PHYSICS, FieldError, SceneError, SimulationError
from core import console
from core.threads import partitions
from core.scene import finite, non_negative, one_of, optional_positive, positive, quantity
from core.simulation import Observable, Operation
from core.stability import Limit, upper_limit
from flowsolvers.wall_distance import smallest_wall_distance
from membranes import forces as F
from membranes.mesh import Mesh, ReferenceGeometry, read_mesh, sphere


MAX_SPHERE_VERTICES = 200_000
"""The largest sphere mesh built from a vertex count: building takes about 22 s at 1e5 vertices on this
project's machine and grows faster than linearly (20 convex hulls); larger meshes come from mesh_file."""


def _vertex_count(instance, attribute, value):
    non_negative(instance, attribute, value)
    if value > MAX_SPHERE_VERTICES:
        raise FieldError(attribute.name, value, f"must be at most {MAX_SPHERE_VERTICES} (a sphere of 1e5 vertices "
                                                "takes about 22 s to build, and the study's cell has 2000): give "
                                                "a mesh of your own in mesh_file for more")


def deepest_point(geometry, near=None) -> tuple[np.ndarray, float]:
    """The point of the fluid farthest from any wall and that distance (m): the centre and radius of the
    largest sphere that fits. The fluid node farthest from a wall (of those as far, the one nearest to
    ``near``), then refined on the exact shape (``signed_distance``; Nelder-Mead), so that the radius is
    not off by up to half a spacing."""
    from scipy.optimize import minimize
    grids = np.meshgrid(*(geometry.node_positions(a) for a in range(3)), indexing="ij")
    pts = np.stack([g[~geometry.solid] for g in grids], axis=1)
    d = geometry.signed_distance(pts)
    finite_d = np.isfinite(d)
    if not finite_d.any():
        return (pts[0] if len(pts) else np.zeros(3)), np.inf
    dx = geometry.spacing
    pts, d = pts[finite_d], d[finite_d]
    ties = pts[d >= d.max() - 1e-9 * dx]
    start = ties[np.argmin(np.sum((ties - np.asarray(near if near is not None else ties[0])) ** 2, axis=1))]
    best = minimize(lambda p: -float(geometry.signed_distance(p[None, :])[0]), start, method="Nelder-Mead",
                    options={"xatol": 1e-4 * dx, "fatol": 1e-6 * dx, "initial_simplex":
                             start + 0.5 * dx * np.vstack([np.zeros(3), np.eye(3)])})
    point = best.x if -best.fun >= d.max() else start
    return point, float(geometry.signed_distance(point[None, :])[0])


def _periodic_axes(geometry) -> list[int]:
    """The axes along which the lattice is periodic: those whose two end layers are not all solid (a wall
    is a layer of solid nodes outside the fluid; x, the flow direction, is periodic in every geometry)."""
    solid = geometry.solid
    return [a for a in range(3) if not (np.take(solid, 0, axis=a).all() and np.take(solid, -1, axis=a).all())]


def _refuse_outside_periodic_range(geometry, center, path: str) -> None:
    """A centre beyond the periodic length along a periodic axis: the kernels would wrap the membrane onto
    the lattice, while its positions (the passage's position, the outputs) would lie outside the channel."""
    for a in _periodic_axes(geometry):
        lo = geometry.origin[a] - 0.5 * geometry.spacing
        hi = lo + geometry.shape[a] * geometry.spacing
        if not lo <= center[a] < hi:
            axis = "xyz"[a]
            wrapped = lo + (center[a] - lo) % (hi - lo)
            raise SceneError(f"{path}.center", tuple(center),
                             f"lies at {axis} = {center[a]:.4g} m, outside the periodic length along {axis}, "
                             f"{lo:.4g} to {hi:.4g} m; give its place within it (the same place is {axis} = "
                             f"{wrapped:.4g} m)")


def _refuse_placement(geometry, mesh, cfg, mname: str, path: str) -> None:
    """A membrane with vertices in a wall: its size is at fault where it fits nowhere (moved to the point
    of the fluid farthest from the walls, a vertex still lies in a wall), else its place."""
    d = geometry.signed_distance(mesh.vertices)
    mid = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
    point, room = deepest_point(geometry, near=mid)
    moved = mesh.vertices - mid + point
    extent = float(np.ptp(mesh.vertices, axis=0).max())
    if smallest_wall_distance(geometry, moved) <= 0:
        raise SceneError(f"{path}.mesh_file" if cfg.mesh_file else f"{path}.radius", cfg.mesh_file or cfg.radius,
                         f"makes the {mname} {extent:.3g} m across, but no point of the fluid is farther than "
                         f"{room:.3g} m from a wall: it fits nowhere; make it smaller or the channel larger")
    where = ", ".join(f"{c:.3g}" for c in cfg.center + (point - mid))
    raise SceneError(f"{path}.center", cfg.center,
                     f"puts {int(np.sum(d <= 0))} vertices of the {mname} inside a wall (closest {d.min():.3g} m); "
                     f"move it into the fluid (it fits at [{where}] m, the place farthest from the walls)")


@attrs.frozen(kw_only=True)
class MembraneConfig:
    """One membrane: its mesh, placement and Table II moduli (SI)."""

    vertices: int = quantity(2000, None, "vertices of the sphere mesh (ignored with mesh_file); for the nucleus, "
                                         "0 picks the count that gives it the cell's sqrt(S)/n (equal friction, "
                                         "Eq. 19)", check=_vertex_count)
    radius: float = quantity(6e-6, "length", "radius (m); the study's cell: D/2 = 6 um", check=positive)
    center: tuple[float, float, float] = quantity((0.0, 0.0, 0.0), "length", "centre (m)", check=finite)
    mesh_file: str = quantity("", None, "mesh of the relaxed shape (.off; STL, PLY, OBJ, VTK, ... with the extra "
                                        "'mesh', membranes.mesh.read_mesh); scaled to the radius, moved to center. "
                                        "A relative path is read from the scene file's folder (else the working "
                                        "folder; from --set, the working folder) and stored absolute",
                              file=True)
    stretching: float = quantity(7e-4, "surface_tension", "k_s (Eq. 7), Table II: 7e-4 N/m", check=non_negative)
    shear_modulus: float | None = quantity(None, "surface_tension", "G; if given, k_s = 4 G / sqrt(3) (Eq. 12)",
                                           check=optional_positive)
    local_area: float = quantity(2e-5, "surface_tension", "k_al (Eq. 8), Table II: 2e-5 N/m", check=non_negative)
    global_area: float = quantity(3e-4, "surface_tension", "k_ag (Eq. 9), Table II: 3e-4 N/m", check=non_negative)
    bending: float = quantity(5e-18, "energy", "k_b (Eq. 10), Table II: 5e-18 N m", check=non_negative)
    bending_modulus: float | None = quantity(None, "energy", "k_c; if given, k_b = sqrt(3) k_c (Eq. 16)",
                                             check=optional_positive)
    volume: float = quantity(900.0, "pressure", "k_v (Eq. 11), Table II: 900 N/m^2", check=non_negative)
    vertex_mass: float = quantity(1e-15, "mass", "mass of one vertex (Eq. 6); 1 [M] = 1e-15 kg", check=positive)
    inner_viscosity: float | None = quantity(
        None, "dynamic_viscosity", "viscosity of the fluid this membrane encloses (Pa s): the cytoplasm for the cell, "
        "the nucleoplasm for the nucleus (flowsolvers.inner_fluid); unset: the fluid around it (the study: mu_1 = "
        "mu_2, Sec. II)", check=optional_positive)
    prestress: float = quantity(0.0, None, "alpha_p: the relaxed shape (edges, areas, in-plane law) is the mesh "
                                           "shrunk about its centre by 1 + alpha_p, so the membrane starts inflated; "
                                           "the volume term keeps the initial volume (0: it starts relaxed)",
                                check=non_negative)

    @property
    def k_s(self) -> float:
        return 4.0 * self.shear_modulus / math.sqrt(3.0) if self.shear_modulus is not None else self.stretching

    @property
    def k_b(self) -> float:
        return math.sqrt(3.0) * self.bending_modulus if self.bending_modulus is not None else self.bending


def macroscopic_moduli(k_s: float, k_al: float, k_ag: float) -> dict:
    """Eq. 12-15: shear modulus G, compression modulus K, Young's modulus Y, Poisson ratio of the network.
    The area terms enter K as AREA_CONVENTION (k_al + k_ag), the tension their forces give an inflated
    sphere (membranes.forces)."""
    G = k_s * math.sqrt(3.0) / 4.0
    K = k_s * math.sqrt(3.0) / 2.0 + F.AREA_CONVENTION * (k_al + k_ag)
    return {"shear_modulus": G, "compression_modulus": K, "young_modulus": 4 * K * G / (K + G),
            "poisson_ratio": (K - G) / (K + G)}


@attrs.frozen(kw_only=True)
class MembraneModelConfig:
    """[membrane_model]: the cell and, optionally, its nucleus."""

    cell: MembraneConfig = attrs.field(factory=MembraneConfig, metadata={"doc": "the outer (cell) membrane"})
    nucleus: MembraneConfig | None = attrs.field(default=None, metadata={"doc": "the nucleus (optional)"})
    check_interval: float = quantity(1e-6, "time", "time between two checks of the membranes' integrity",
                                     check=positive)
    max_edge_stretch: float = quantity(3.0, None, "stop when an edge is longer than this times its rest length",
                                       check=positive, mid_run=True)
    max_volume_drift: float = quantity(0.1, None, "stop when a membrane's volume drifts by more than this "
                                                  "(relative)", check=positive, mid_run=True)
    max_vertex_speed: float = quantity(0.2, None, "stop when a vertex moves faster than this many grid spacings "
                                              "per time step (lattice units; 0.2 is a lattice Mach number of "
                                              "0.35): a blow-up", check=positive, mid_run=True)
    containment_check_interval: float = quantity(
        1e-5, "time", "time between two checks that the nucleus is inside the cell (a winding number "
                      "counted along rays, about 1-2 ms for 1500 nucleus vertices and 6000 cell triangles)",
        check=positive)
    on_lost_physics: str = quantity("stop", None, "what a failed integrity check does (edges beyond max_edge_stretch, "
                                    "volume drift, vertices in a wall, nucleus vertices outside the cell): 'stop' the "
                                    "run, or 'report' it (logged when it first happens and written to the output) and "
                                    "go on; a blow-up (NaN, runaway vertices) always stops",
                                    check=one_of("stop", "report"), mid_run=True)


@attrs.frozen(kw_only=True)
class ContinuumMembraneConfig(MembraneConfig):
    """One membrane with a continuum in-plane law on its triangles (the Skalak model): the MembraneConfig
    fields, the shear modulus G_s from ``shear_modulus`` or Eq. 12 (G_s = sqrt(3) k_s / 4), and C."""

    area_dilation: float = quantity(1.0, None, "C of the Skalak law: area-dilation modulus K = G_s (1 + 2 C) "
                                               "(1: the value of the capsule benchmarks)", check=positive)


@attrs.frozen(kw_only=True)
class SkalakModelConfig(MembraneModelConfig):
    """[membrane_model] of the Skalak model: the cell and its nucleus each take ``area_dilation`` (C)."""

    cell: ContinuumMembraneConfig = attrs.field(factory=ContinuumMembraneConfig,
                                                metadata={"doc": "the outer (cell) membrane"})
    nucleus: ContinuumMembraneConfig | None = attrs.field(default=None, metadata={"doc": "the nucleus (optional)"})


class Membrane:
    """Vertex state of one membrane (lattice units) and its reference geometry.

    ``law``: None for the edge springs of Eq. 7, or ``membranes.forces.NEO_HOOKEAN`` / ``SKALAK`` for a
    continuum in-plane law on the triangles (``forces.add_in_plane_law``) in their place; the local and global
    area, volume and bending terms (Eq. 8-11) act in either case as configured."""

    def __init__(self, name: str, mesh: Mesh, config: MembraneConfig, units, to_lattice_position, law=None):
        self.name = name
        self.config = config
        self.mesh_si = mesh
        self.x = to_lattice_position(mesh.vertices)
        self.v = np.zeros_like(self.x)
        self.f = np.zeros_like(self.x)
        self.triangles = mesh.triangles
        self.edges = mesh.edges
        self.wings = mesh.wings
        relaxed = self.x                                                      # the shape without prestress
        if config.prestress:
            centre = self.x.mean(axis=0)
            relaxed = centre + (self.x - centre) / (1.0 + config.prestress)
        self.reference = ReferenceGeometry.of(relaxed, mesh)
        if relaxed is not self.x:
            # prestress: edges, areas and the in-plane law relax to the shrunk shape, but the enclosed fluid
            # keeps the volume it starts with, so the volume term (Eq. 11), the volume drift and the loading's
            # cell volume all refer to the initial volume
            self.reference = attrs.evolve(self.reference, volume=float(F.volume(self.x, self.triangles)))
        lat = units.to_lattice
        self.mass = lat(config.vertex_mass, "mass")
        self.k_s = lat(config.k_s, "surface_tension")
        self.k_al = lat(config.local_area, "surface_tension")
        self.k_ag = lat(config.global_area, "surface_tension")
        self.k_b = lat(config.k_b, "energy")
        self.k_v = lat(config.volume, "pressure")
        self._buffers = None
        self.law = law
        if law is not None:
            self.g_s = lat(self.shear_modulus, "surface_tension")
            self.area_dilation = float(getattr(config, "area_dilation", 1.0))
            self.inverse_metric = F.inverse_reference_metric(relaxed, self.triangles)

    @property
    def vertex_mass(self) -> float:
        """Vertex mass (SI, kg)."""
        return self.config.vertex_mass

    @property
    def radius(self) -> float:
        """Radius of the mesh as built (SI, m): with prestress, the inflated radius (the relaxed one is
        radius / (1 + prestress))."""
        return self.config.radius

    @property
    def shear_modulus(self) -> float:
        """In-plane shear modulus G_s = sqrt(3) k_s / 4 of the neo-Hookean network (SI, N/m; Eq. 12)."""
        return macroscopic_moduli(self.config.k_s, 0.0, 0.0)["shear_modulus"]

    @property
    def surface_poisson_ratio(self) -> float:
        """The in-plane Poisson ratio nu_s = (K - G) / (K + G) at small strain: the spring network's Eq. 12-15
        (1/3 without the area terms), the neo-Hookean law's 1/2, the Skalak law's C / (1 + C) (K = G (1 + 2 C)).
        The area terms' share of K is counted for the network only."""
        if self.law is None:
            return macroscopic_moduli(self.config.k_s, self.config.local_area, self.config.global_area)["poisson_ratio"]
        if self.law == F.SKALAK:
            return self.area_dilation / (1.0 + self.area_dilation)
        return 0.5

    @property
    def n(self) -> int:
        return len(self.x)

    def add_internal_forces(self, neo_hookean: bool = True):
        ref = self.reference
        x, f = self.x, self.f
        threads = partitions()           # the pool: the sum order never depends on the threads running
        k_s = self.k_s if self.law is None else 0.0      # a continuum law replaces the edge springs
        if self.law is not None:
            F.add_in_plane_law(x, self.triangles, self.inverse_metric, ref.triangle_area, self.g_s,
                               self.area_dilation, self.law, f)
        if threads > 1:
            if self._buffers is None or self._buffers.shape[0] != threads:
                self._buffers = np.zeros((threads,) + x.shape)
            F.add_internal_forces(x, self.edges, ref.edge_length, k_s, neo_hookean, self.triangles,
                                  ref.triangle_area, self.k_al, ref.area, self.k_ag, ref.volume, self.k_v,
                                  self.wings, ref.dihedral_angle, ref.dihedral_turn, self.k_b, f, self._buffers)
            return
        if k_s or self.k_b:              # one pass per edge: wing w is edge w (membranes.mesh._topology)
            F.add_edges_and_wings(x, self.wings, ref.edge_length, k_s, neo_hookean, ref.dihedral_angle,
                                  ref.dihedral_turn, self.k_b, f)
        if self.k_al or self.k_ag or self.k_v:
            F.add_area_and_volume(x, self.triangles, ref.triangle_area, self.k_al, ref.area, self.k_ag,
                                  ref.volume, self.k_v, f)

    def volume(self) -> float:
        return F.volume(self.x, self.triangles)

    def area(self) -> float:
        return F.surface_area(self.x, self.triangles)

    def centroid(self) -> np.ndarray:
        """The vertex mean: "the centroid" of every output, as on the study's platform (PyOIF)."""
        return self.x.mean(axis=0)

    def volume_centroid(self) -> np.ndarray:
        """The centroid of the enclosed volume (membranes.forces.volume_centroid), lattice coordinates."""
        return np.array(F.volume_centroid(self.x, self.triangles))


def build_mesh(cfg: MembraneConfig, center, path: str) -> Mesh:
    if cfg.mesh_file:
        try:
            mesh = read_mesh(cfg.mesh_file)
        except (OSError, ValueError) as e:
            raise SceneError(f"{path}.mesh_file", cfg.mesh_file, f"cannot be read: {e}") from None
        return mesh.placed(center, cfg.radius)
    if cfg.vertices < 12:
        raise SceneError(f"{path}.vertices", cfg.vertices, "must be at least 12")
    return sphere(cfg.vertices, cfg.radius, center)


class SpringNetworkMembranes:
    """The OIF spring-network model (Eq. 7-11) on every membrane of the scene."""

    def __init__(self, config: MembraneModelConfig, context, neo_hookean: bool = True, name="oif-neohookean",
                 law=None):
        self.config = config
        self.lost_physics: dict = {}
        """kind -> first step and time, number of checks, first and last text (on_lost_physics = "report"), over
        the whole run: every passage of a velocity targeting (a rewind keeps it) and up to a failure."""
        self.law = law
        """None (edge springs, Eq. 7) or the continuum in-plane law of every membrane (forces.SKALAK, ...)."""
        self.units = context.units
        self.neo_hookean = neo_hookean
        self.name = name
        solver = context.component("flow_solver") if context.has("flow_solver") else None
        geometry = solver.geometry if solver is not None else None
        self.geometry = geometry
        dx = self.units.grid_spacing
        origin = np.asarray(geometry.origin) if geometry is not None else np.zeros(3)
        self.origin = origin
        to_lat = lambda p: (np.asarray(p, float) - origin) / dx  # noqa: E731
        self.membranes: list[Membrane] = []
        self.path = context.path("membrane_model")
        self.explicit = context.has("integrator")
        """Whether an explicit integrator moves the vertices (with Newton's equation and the vertex mass)."""
        for mname in ("cell", "nucleus"):
            cfg = getattr(config, mname)
            if cfg is None:
                continue
            path = context.path("membrane_model", mname)
            if cfg.vertices == 0 and not cfg.mesh_file:
                if mname != "nucleus" or not self.membranes:
                    raise SceneError(f"{path}.vertices", 0, "must be at least 12 (0 is only for the nucleus)")
                cell = self.membranes[0]
                # equal sqrt(S)/n: n_nucleus = n_cell sqrt(S_nucleus / S_cell) = n_cell r_nucleus / r_cell
                n = max(12, int(round(cell.n * cfg.radius / self.config.cell.radius)))
                cfg = attrs.evolve(cfg, vertices=n)
            mesh = build_mesh(cfg, cfg.center, path)
            if geometry is not None:
                _refuse_outside_periodic_range(geometry, cfg.center, path)
                if smallest_wall_distance(geometry, mesh.vertices) <= 0:
                    _refuse_placement(geometry, mesh, cfg, mname, path)
            self.membranes.append(Membrane(mname, mesh, cfg, self.units, to_lat, law=law))
        outside = self.nucleus_vertices_outside()
        if outside:
            cell_cfg, nucleus_cfg = config.cell, config.nucleus
            what = f"puts {outside} nucleus vertices outside the cell"
            if not nucleus_cfg.mesh_file and not cell_cfg.mesh_file and nucleus_cfg.radius >= cell_cfg.radius:
                raise SceneError(context.path("membrane_model", "nucleus") + ".radius", nucleus_cfg.radius,
                                 f"{what}: it must be smaller than the cell's radius, {cell_cfg.radius:g} m")
            raise SceneError(context.path("membrane_model", "nucleus") + ".center", nucleus_cfg.center,
                             f"{what} (radius {nucleus_cfg.radius:g} m in a cell of {cell_cfg.radius:g} m centred at "
                             f"{tuple(cell_cfg.center)}): make the nucleus smaller or move it inside the cell")

    # scheduler ---------------------------------------------------------------------------------
    def zero_forces(self, sim=None):
        """Zero the vertex forces (role 'clear': the first operation of a step; every force term adds)."""
        for m in self.membranes:
            m.f[...] = 0.0

    def add_forces(self, sim=None):
        """Add every membrane's internal forces (Eq. 7-11) to its vertex forces."""
        for m in self.membranes:
            m.add_internal_forces(self.neo_hookean)

    def snapshot(self) -> dict:
        """Copies of every membrane's positions, velocities and forces, and what the checks reported so far
        (``lost_physics``)."""
        out = {m.name: (m.x.copy(), m.v.copy(), m.f.copy()) for m in self.membranes}
        out["lost_physics"] = {kind: dict(r) for kind, r in self.lost_physics.items()}
        return out

    def restore(self, snap: dict):
        """Back to a snapshot's membranes. The reported findings are over the whole run: a rewind (in this
        process) keeps the ones found since, a resumed run (a new process) gets the checkpoint's back."""
        for m in self.membranes:
            x, v, f = snap[m.name]
            m.x[...] = x
            m.v[...] = v
            m.f[...] = f
        for kind, r in (snap.get("lost_physics") or {}).items():
            self.lost_physics.setdefault(kind, dict(r))

    def nucleus_vertices_outside(self) -> int:
        """How many nucleus vertices lie outside the cell membrane (winding number below 1, counted along a ray:
        forces.crossing_numbers, 1.6 ms where the solid-angle sum took 370 ms for 1500 points and 6000
        triangles); 0 without a nucleus."""
        if len(self.membranes) < 2:
            return 0
        cell, nucleus = self.membranes[0], self.membranes[1]
        w = np.empty(nucleus.n, np.int64)
        F.crossing_numbers(nucleus.x, cell.x, cell.triangles, w)
        return int(np.sum(w < 1))

    def violations(self, containment: bool = True) -> list[str]:
        """What is wrong with the membranes now (empty when all is well): NaN, over-stretched edges,
        volume drift, vertices inside a wall and, with ``containment``, nucleus vertices outside the cell."""
        return [text for _, _, text in self._violations(containment)]

    def _violations(self, containment: bool) -> list[tuple[str, str, str]]:
        """(outcome, kind, text) of each violation: BLEW_UP for NaN/Inf and runaway vertices, else LOST_PHYSICS;
        ``kind`` names the check and the membrane (e.g. "cell volume drift")."""
        out = []
        c = self.config
        all_finite = True
        for m in self.membranes:
            finite_x, speed, n_over, lam_max = F.integrity(m.x, m.v, m.edges, m.reference.edge_length,
                                                           float(c.max_edge_stretch))
            if not finite_x:
                all_finite = False
                out.append((BLEW_UP, f"{m.name} blow-up", f"the {m.name} membrane blew up (NaN/Inf positions): lower "
                                                          "units.time_step or the moduli"))
                continue
            if not np.isfinite(speed) or speed > c.max_vertex_speed:
                u = self.units
                out.append((BLEW_UP, f"{m.name} blow-up",
                            f"the {m.name} membrane blew up: a vertex moves at {speed:.3g} grid spacings per "
                                     f"step ({u.from_lattice(speed, 'velocity'):.3g} m/s), beyond "
                                     f"membrane_model.max_vertex_speed = {c.max_vertex_speed:g}: lower "
                                     "units.time_step, the driving force or the moduli"))
                continue
            if n_over:
                out.append((LOST_PHYSICS, f"{m.name} edge stretch",
                            f"{n_over} edges of the {m.name} membrane are stretched beyond "
                                          f"membrane_model.max_edge_stretch = {c.max_edge_stretch:g} times their "
                                          f"rest length (largest {lam_max:.2f})"))
            drift = m.volume() / m.reference.volume - 1.0
            if abs(drift) > c.max_volume_drift:
                out.append((LOST_PHYSICS, f"{m.name} volume drift",
                            f"the {m.name} volume drifted by {drift:+.1%}, beyond "
                                          f"membrane_model.max_volume_drift = {c.max_volume_drift:g}: raise its "
                                          "volume modulus (k_v)"))
            if self.geometry is not None:
                d = self.geometry.signed_distance(self.positions_si(m))
                if np.any(d < 0):
                    out.append((LOST_PHYSICS, f"{m.name} in a wall",
                                f"{int(np.sum(d < 0))} vertices of the {m.name} are inside a wall "
                                              f"(deepest {-d.min():.3g} m): strengthen the wall contact or lower "
                                              "the speed"))
        if containment and all_finite:
            outside = self.nucleus_vertices_outside()
            if outside:
                out.append((LOST_PHYSICS, "nucleus outside the cell",
                            f"{outside} nucleus vertices are outside the cell membrane: strengthen "
                                          "the cell-nucleus contact (e.g. [contact.morse] epsilon or r_cut)"))
        return out

    def check(self, sim=None, containment: bool = False):
        """Stop the run with a clear message when a membrane is broken (see violations()); with
        ``on_lost_physics = "report"`` only a blow-up stops it, and the rest is recorded (``lost_physics``)."""
        problems = self._violations(containment)
        if not problems:
            return
        step = getattr(sim, "step", "?")
        report = self.config.on_lost_physics == "report"
        if report and all(o != BLEW_UP for o, _, _ in problems):
            t = getattr(sim, "time", math.nan)
            for _, kind, text in problems:
                seen = self.lost_physics.setdefault(kind, {"first_step": step, "first_time": t, "first": text,
                                                           "checks": 0})
                seen["checks"] += 1
                seen["last"] = text
                if seen["checks"] == 1:
                    console.warn(f"at step {step}: {text} (reported, not stopped: "
                                 "membrane_model.on_lost_physics = \"report\")")
            return
        outcome = BLEW_UP if any(o == BLEW_UP for o, _, _ in problems) else LOST_PHYSICS
        raise SimulationError(f"at step {step}: " + "; ".join(t for _, _, t in problems), outcome)

    def lost_physics_note(self) -> str:
        """What the checks found and reported (``on_lost_physics = "report"``): '' when nothing was."""
        return "; ".join(f"{kind} from step {r['first_step']} ({r['first_time']:.4g} s), in {r['checks']} checks; "
                         f"first: {r['first']}; last: {r['last']}" for kind, r in self.lost_physics.items())

    def operations(self):
        n = self.units.steps(self.config.check_interval)
        ops = [Operation("zero-forces", "clear", self.zero_forces),
               Operation("membrane-forces", "forces", self.add_forces),
               Operation("membrane-check", "check", self.check, interval=n, phase=n - 1)]
        if len(self.membranes) > 1:
            k = self.units.steps(self.config.containment_check_interval)
            ops.append(Operation("nucleus-containment", "check", lambda sim: self.check(sim, containment=True),
                                 interval=k, phase=k - 1))
        return ops

    def positions_si(self, m: Membrane) -> np.ndarray:
        return self.origin + m.x * self.units.grid_spacing

    def observables(self):
        out = {}
        for m in self.membranes:
            out[f"{m.name}_volume"] = Observable(m.volume, "volume", f"volume enclosed by the {m.name} membrane")
            out[f"{m.name}_area"] = Observable(m.area, "area", f"surface area of the {m.name} membrane")
            for d, ax in enumerate("xyz"):
                out[f"{m.name}_centroid_{ax}"] = Observable(
                    (lambda m=m, d=d: float(m.x[:, d].mean() + self.origin[d] / self.units.grid_spacing)),
                    "length", f"{ax} of the {m.name} vertex centroid")
            out[f"{m.name}_volume_centroid_x"] = Observable(
                (lambda m=m: float(m.volume_centroid()[0] + self.origin[0] / self.units.grid_spacing)),
                "length", f"x of the centroid of the volume the {m.name} membrane encloses")
        return out

    def areal_strain(self, m: Membrane) -> np.ndarray:
        """Per-triangle areal strain (A - A0) / A0 of membrane m (the input of Eq. 20-21)."""
        out = np.empty(len(m.triangles))
        F.areal_strain(m.x, m.triangles, m.reference.triangle_area, out)
        return out

    def meshes(self) -> dict:
        """Meshes for the snapshots (SI): triangles, vertex positions and per-triangle areal strain."""
        return {m.name: {"triangles": m.triangles, "positions": self.positions_si(m),
                         "cell_data": {"areal_strain": (self.areal_strain(m), "1")}} for m in self.membranes}

    # stability ---------------------------------------------------------------------------------
    def stiffness(self, m: Membrane) -> tuple[float, dict[str, float]]:
        """(k_eff, each term's own) of membrane m in lattice units: the largest eigenvalue of the membrane
        forces' stiffness matrix at the reference shape (``network_stiffness``; computed once, before the
        run, while the vertices are at the reference)."""
        cache = self.__dict__.setdefault("_stiffness", {})
        if m.name not in cache:          # before the run, the vertices sit at the reference shape
            ref = m.reference
            if getattr(m, "law", None) is None:     # edge springs (or a membrane of the spring model's shape)
                cache[m.name] = network_stiffness(m.x, m.edges, m.triangles, m.wings, k_s=m.k_s, k_al=m.k_al,
                                                  k_ag=m.k_ag, k_b=m.k_b, k_v=m.k_v, area=ref.area,
                                                  volume=ref.volume)
            else:
                cache[m.name] = continuum_stiffness(m)
        return cache[m.name]

    def omega_dt(self, m: Membrane) -> float:
        """omega dt of the stiffest mode of membrane m (lattice units: dt = 1): sqrt(k_eff / m)."""
        return math.sqrt(self.stiffness(m)[0] / m.mass)

    def stability_limits(self) -> list[Limit]:
        """The explicit integrator's limit on each membrane's stiffest mode: omega dt < 2 (velocity Verlet).

        Derivation: the leapfrog kick-drift v' = v + dt F(x)/m, x' = x + dt v' applied to a linear force
        F = -K x is stable iff (omega dt)^2 < 4 for every eigenvalue omega^2 of K/m (the amplification
        matrix [[1 - w^2, 1], [-w^2, 1]] on (x, v dt), w = omega dt, has determinant 1 and trace 2 - w^2).
        K is the stiffness matrix of the membrane forces at the reference shape, assembled term by term
        (``stiffness_rows``: k_s per edge, k_v / V0 grad V grad V^T, ...) and its largest eigenvalue found by
        Lanczos (``network_stiffness``). For two vertices and one spring it is the exact omega^2 = 2 k_s / m;
        on the study's meshes it matches the largest eigenvalue of the kernels' own Jacobian (finite
        differences) and the leapfrog runs blow up between omega dt = 1.9 and 2.1 (core/stability.py).
        The path names the modulus whose own term is stiffest. Only where an explicit integrator moves the
        vertices (the Peskin IBM's vertices have no mass). Large deformations soften the neo-Hookean springs
        (kappa < 1) and change the volume term's mode; the reference is the pre-run estimate."""
        if not self.explicit:
            return []
        out = []
        u = self.units
        dt = u.time_step
        alias = {"stretching": "shear_modulus", "bending": "bending_modulus", "in_plane_law": "shear_modulus"}
        for m in self.membranes:
            k_eff, terms = self.stiffness(m)
            if not terms:
                continue
            w = math.sqrt(k_eff / m.mass)
            top = max(terms, key=terms.get)
            field = alias[top] if top in alias and getattr(m.config, alias[top]) is not None else top
            if field == "in_plane_law":            # G_s of a continuum law comes from k_s when not given
                field = "stretching"
            modulus = m.shear_modulus if top == "in_plane_law" else \
                {"stretching": m.config.k_s, "bending": m.config.k_b}.get(top, getattr(m.config, top, 0.0))
            k_si = u.from_lattice(k_eff, "surface_tension")
            dt_max = 2.0 * math.sqrt(m.config.vertex_mass / k_si) if k_si > 0 else math.inf
            parts = ", ".join(f"{k} {u.from_lattice(v, 'surface_tension'):.2g}"
                              for k, v in sorted(terms.items(), key=lambda kv: -kv[1]) if v > 0.01 * k_eff)
            out.append(upper_limit(
                f"{self.path}.{m.name}.{field}", w, 2.0, quantity="omega dt", safe="omega dt < 2",
                message=(f"time step {dt:.3g} s is {'within' if w < 2 else 'above'} the limit {dt_max:.3g} s "
                         f"(omega dt = {w:.3g}, must stay "
                         f"below 2) of the explicit velocity Verlet for the {m.name}'s stiffest mode, k_eff = "
                         f"{k_si:.3g} N/m (terms alone, N/m: {parts}) with {top} = {modulus:.3g} at vertex mass "
                         f"{m.config.vertex_mass:.3g} kg: lower units.time_step below {dt_max:.3g} s, lower "
                         f"{self.path}.{m.name}.{field} or raise the vertex_mass")))
        return out

    def summary(self) -> list[str]:
        out = [", ".join(f"{m.name} volume drift {m.volume() / m.reference.volume - 1.0:+.2%}" for m in self.membranes)]
        if self.lost_physics:
            out.append("lost physics, reported and not stopped (membrane_model.on_lost_physics): "
                       + "; ".join(f"{k} from step {r['first_step']}" for k, r in self.lost_physics.items()))
        return out

    def derived(self):
        out = {"membrane_model": self.name}
        if self.law is not None:
            out["membrane_law"] = {F.SKALAK: "skalak", F.NEO_HOOKEAN: "neo-hookean"}[self.law]
        for m in self.membranes:
            out[f"{m.name}_vertices"] = m.n
            out[f"{m.name}_reference_volume"] = self.units.from_lattice(m.reference.volume, "volume")
            out[f"{m.name}_reference_area"] = self.units.from_lattice(m.reference.area, "area")
            mods = macroscopic_moduli(m.config.k_s, m.config.local_area, m.config.global_area)
            out[f"{m.name}_shear_modulus"] = mods["shear_modulus"]
            out[f"{m.name}_volume_drift"] = m.volume() / m.reference.volume - 1.0
        out["on_lost_physics"] = self.config.on_lost_physics
        out["lost_physics"] = self.lost_physics_note()
        return out


def _group_rows(grads, owners, weights, n):
    """Sparse [G, 3n] rows sqrt(weight_g) g_g for groups g whose scalar has the gradients ``grads`` [G, k, 3]
    with respect to their k vertices ``owners`` [G, k]: the term's stiffness is B^T B."""
    import scipy.sparse as sp
    G, k = owners.shape
    rows = np.repeat(np.arange(G), 3 * k)
    cols = (3 * owners[:, :, None] + np.arange(3)[None, None, :]).ravel()
    vals = (np.sqrt(weights)[:, None, None] * grads).ravel()
    return sp.csr_matrix((vals, (rows, cols)), shape=(G, 3 * n))


def _dense_row(grad, weight, n):
    """One global row sqrt(weight) grad [n, 3] (total area, volume) as a sparse [1, 3n] matrix."""
    import scipy.sparse as sp
    return sp.csr_matrix(math.sqrt(weight) * grad.reshape(1, 3 * n))


def stiffness_rows(x, edges, triangles, wings, k_s=0.0, k_al=0.0, k_ag=0.0, k_b=0.0, k_v=0.0, area=None,
                   volume=None) -> dict:
    """The stiffness matrix (minus the Jacobian of the forces) of each term of Eq. 7-11 at the reference
    shape ``x`` (all strains zero), as B^T B with B a sparse [groups, 3n] matrix per term, in the units of
    the moduli (lattice units for the model's moduli).

    At the reference each term's stiffness is a sum of outer products c g g^T of the gradients g of the
    quantity it holds (the first-order part vanishes with the strain):

    * stretching (Eq. 7): per edge, g = grad of the edge length (+-e_hat on its two ends), c = k_s, the
      neo-Hookean spring's small-strain stiffness (kappa(1) = 1, so dF/dl = k_s at l = l0);
    * local area (Eq. 8, centroid form): per triangle F_i = -k_al dA m_i / sum |m|^2 has the Jacobian
      k_al m_i (grad_j A)^T / sum |m|^2; m_i is parallel to grad_i A on an equilateral triangle
      (m_i = (2 / sqrt 3) grad_i A), so it is taken as c grad A grad A^T with c = k_al |m| / (|grad A| sum |m|^2)
      (same norm);
    * global area (Eq. 9) and volume (Eq. 11): one global row each, g = grad S, c = k_ag / (2 S0) (the
      area convention of membranes.forces.AREA_CONVENTION) and
      g = grad V, c = k_v / V0 (rank one: the eigenvalue is k_v |grad V|^2 / V0 ~ k_v S^2 / (n V0), i.e.
      k_v A^2 / V0 per vertex summed over the n vertices, A = S / n);
    * bending (Eq. 10): per wing, g = grad of the dihedral angle, c = k_b.

    For two vertices and one edge this gives the exact 2 k_s of a single spring."""
    n = len(x)
    out = {}
    if k_s and len(edges):
        a, b = edges[:, 0], edges[:, 1]
        e = x[b] - x[a]
        e /= np.linalg.norm(e, axis=1)[:, None]
        out["stretching"] = _group_rows(np.stack([-e, e], axis=1), edges, np.full(len(edges), k_s), n)
    if len(triangles) and (k_al or k_ag or k_v):
        i, j, k = triangles[:, 0], triangles[:, 1], triangles[:, 2]
        xi, xj, xk = x[i], x[j], x[k]
        nrm = np.cross(xj - xi, xk - xi)
        nn = np.linalg.norm(nrm, axis=1)[:, None]
        u = nrm / nn
        # grad_p A = 0.5 n x (x_r - x_q) for (p, q, r) cyclic
        gA = 0.5 * np.stack([np.cross(u, xk - xj), np.cross(u, xi - xk), np.cross(u, xj - xi)], axis=1)
        if k_al:
            g = (xi + xj + xk) / 3.0
            mvec = np.stack([xi - g, xj - g, xk - g], axis=1)
            m_norm = np.linalg.norm(mvec.reshape(len(triangles), 9), axis=1)
            gA_norm = np.linalg.norm(gA.reshape(len(triangles), 9), axis=1)
            c = k_al * m_norm / (gA_norm * m_norm**2)
            out["local_area"] = _group_rows(gA, triangles, c, n)
        if k_ag:
            grad = np.zeros((n, 3))
            for q in range(3):
                np.add.at(grad, triangles[:, q], gA[:, q])
            S0 = float(nn.sum() / 2.0) if area is None else area
            out["global_area"] = _dense_row(grad, F.AREA_CONVENTION * k_ag / S0, n)
        if k_v:
            gV = np.stack([np.cross(xj, xk), np.cross(xk, xi), np.cross(xi, xj)], axis=1) / 6.0
            grad = np.zeros((n, 3))
            for q in range(3):
                np.add.at(grad, triangles[:, q], gV[:, q])
            V0 = float(np.einsum("ij,ij->i", xi, np.cross(xj, xk)).sum() / 6.0) if volume is None else volume
            out["volume"] = _dense_row(grad, k_v / abs(V0), n)
    if k_b and len(wings):
        a, b, c, d = (x[wings[:, q]] for q in range(4))
        e = b - a
        el = np.linalg.norm(e, axis=1)[:, None]
        n1 = np.cross(e, c - a)
        n2 = np.cross(-e, d - b)
        n1sq = (n1 * n1).sum(axis=1)[:, None]
        n2sq = (n2 * n2).sum(axis=1)[:, None]
        gc = -el * n1 / n1sq
        gd = -el * n2 / n2sq
        t1 = ((c - b) * e).sum(axis=1)[:, None] / el
        t2 = ((d - b) * e).sum(axis=1)[:, None] / el
        ga = -(t1 * n1 / n1sq + t2 * n2 / n2sq)
        gb = -(ga + gc + gd)
        out["bending"] = _group_rows(np.stack([ga, gb, gc, gd], axis=1), wings, np.full(len(wings), k_b), n)
    return out


def largest_symmetric_eigenvalue(n: int, matvec, dense=None) -> float:
    """Largest eigenvalue of a symmetric n x n operator given by ``matvec``: dense for n <= 900 (the matrix
    ``dense()``, or its columns from ``matvec``, symmetrised), else Lanczos. Lanczos starts from a fixed
    random vector: a uniform one is a rigid translation, which every in-plane law maps to zero (ARPACK then
    stops with 'starting vector is zero')."""
    if n <= 900:
        if dense is not None:
            K = dense()
        else:
            K = np.column_stack([matvec(e) for e in np.eye(n)])
            K = 0.5 * (K + K.T)
        return float(np.linalg.eigvalsh(K)[-1])
    import scipy.sparse.linalg as sla
    op = sla.LinearOperator((n, n), matvec=matvec, dtype=float)
    v0 = np.random.default_rng(12345).standard_normal(n)
    return float(sla.eigsh(op, k=1, which="LA", tol=1e-4, v0=v0, maxiter=20 * n)[0][0])


def largest_eigenvalue(B) -> float:
    """Largest eigenvalue of B^T B (B sparse [rows, 3n])."""
    if B.shape[0] == 0 or B.nnz == 0:
        return 0.0
    return largest_symmetric_eigenvalue(B.shape[1], lambda v: B.T @ (B @ v), dense=lambda: (B.T @ B).toarray())


def continuum_stiffness(m: Membrane) -> tuple[float, dict[str, float]]:
    """(k_eff, each term's own) for a membrane with a continuum in-plane law: the law's stiffness matrix is
    not assembled but applied as the directional derivative of its forces, -(F(x + h v) - F(x - h v)) / 2h,
    at the shape now (before the run: the start, inflated where there is prestress), added to the other
    terms' B^T B, and its largest eigenvalue found by Lanczos (dense below 300 vertices)."""
    import scipy.sparse as sp
    ref = m.reference
    rows = stiffness_rows(m.x, m.edges, m.triangles, m.wings, k_al=m.k_al, k_ag=m.k_ag, k_b=m.k_b, k_v=m.k_v,
                          area=ref.area, volume=ref.volume)
    x0 = np.ascontiguousarray(m.x, dtype=np.float64)
    n3 = x0.size
    h = 1e-6 * float(np.sqrt(np.mean(ref.triangle_area)))

    def law_matvec(v):
        d = v.reshape(x0.shape) * h
        fp, fm = np.zeros_like(x0), np.zeros_like(x0)
        F.add_in_plane_law(x0 + d, m.triangles, m.inverse_metric, ref.triangle_area, m.g_s, m.area_dilation, m.law, fp)
        F.add_in_plane_law(x0 - d, m.triangles, m.inverse_metric, ref.triangle_area, m.g_s, m.area_dilation, m.law, fm)
        return (-(fp - fm) / (2.0 * h)).reshape(-1)

    others = sp.vstack(list(rows.values())).tocsr() if rows else None

    def total_matvec(v):
        out = law_matvec(v)
        return out + others.T @ (others @ v) if others is not None else out

    terms = {k: largest_eigenvalue(B) for k, B in rows.items()}
    terms["in_plane_law"] = largest_symmetric_eigenvalue(n3, law_matvec)
    total = largest_symmetric_eigenvalue(n3, total_matvec) if rows else terms["in_plane_law"]
    return total, terms


def network_stiffness(x, edges, triangles, wings, **moduli) -> tuple[float, dict[str, float]]:
    """(largest eigenvalue of the whole stiffness matrix, largest eigenvalue of each term alone) at the
    reference shape ``x`` (see ``stiffness_rows``); omega^2 = the first over the vertex mass. The
    per-term values say which modulus sets the limit; they need not add up to the total (their modes are
    different: the volume term's is the uniform breathing mode, the stretching term's a grid-scale one)."""
    import scipy.sparse as sp
    rows = stiffness_rows(x, edges, triangles, wings, **moduli)
    if not rows:
        return 0.0, {}
    terms = {k: largest_eigenvalue(B) for k, B in rows.items()}
    total = largest_eigenvalue(sp.vstack(list(rows.values())).tocsr()) if len(rows) > 1 else next(iter(terms.values()))
    return total, terms


def make_oif(config: MembraneModelConfig, context):
    return SpringNetworkMembranes(config, context, neo_hookean=True, name="oif-neohookean")


def make_linear(config: MembraneModelConfig, context):
    return SpringNetworkMembranes(config, context, neo_hookean=False, name="oif-linear")


def make_skalak(config: SkalakModelConfig, context):
    return SpringNetworkMembranes(config, context, name="skalak", law=F.SKALAK)


def make_neohookean_continuum(config: MembraneModelConfig, context):
    return SpringNetworkMembranes(config, context, name="neohookean-continuum", law=F.NEO_HOOKEAN)
