"""Membrane model components: the cell (and optionally a nucleus) as spring networks (Eq. 6-16).

The component owns the membranes' vertex state (flat arrays, lattice units: positions in grid-node
coordinates, node (i, j, k) at (i, j, k)) and adds their internal forces at the start of each step.
Moduli are given in SI; Eq. 12 and Eq. 16 convert a shear modulus G or a bending modulus k_c instead.
"""
from __future__ import annotations

import math

import attrs
import numba
import numpy as np

from core.errors import FieldError, SceneError, SimulationError
from core.scene import finite, non_negative, positive, quantity
from core.simulation import Observable, Operation
from membranes import forces as F
from membranes.mesh import Mesh, ReferenceGeometry, edge_lengths, read_off, sphere


def _opt_positive(instance, attribute, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise FieldError(attribute.name, value, "must be a finite number > 0 (or left out)")


@attrs.frozen(kw_only=True)
class MembraneConfig:
    """One membrane: its mesh, placement and Table II moduli (SI)."""

    vertices: int = quantity(2000, None, "vertices of the sphere mesh (ignored with mesh_file); for the nucleus, "
                                         "0 picks the count that gives it the cell's sqrt(S)/n (equal friction, "
                                         "Eq. 19)", check=non_negative)
    radius: float = quantity(6e-6, "length", "radius (m); the study's cell: D/2 = 6 um", check=positive)
    center: tuple[float, float, float] = quantity((0.0, 0.0, 0.0), "length", "centre (m)", check=finite)
    mesh_file: str = quantity("", None, ".off mesh of the relaxed shape (m); scaled to the radius, moved to center")
    stretching: float = quantity(7e-4, "surface_tension", "k_s (Eq. 7), Table II: 7e-4 N/m", check=non_negative)
    shear_modulus: float | None = quantity(None, "surface_tension", "G; if given, k_s = 4 G / sqrt(3) (Eq. 12)",
                                           check=_opt_positive)
    local_area: float = quantity(2e-5, "surface_tension", "k_al (Eq. 8), Table II: 2e-5 N/m", check=non_negative)
    global_area: float = quantity(3e-4, "surface_tension", "k_ag (Eq. 9), Table II: 3e-4 N/m", check=non_negative)
    bending: float = quantity(5e-18, "energy", "k_b (Eq. 10), Table II: 5e-18 N m", check=non_negative)
    bending_modulus: float | None = quantity(None, "energy", "k_c; if given, k_b = sqrt(3) k_c (Eq. 16)",
                                             check=_opt_positive)
    volume: float = quantity(900.0, "pressure", "k_v (Eq. 11), Table II: 900 N/m^2", check=non_negative)
    vertex_mass: float = quantity(1e-15, "mass", "mass of one vertex (Eq. 6); 1 [M] = 1e-15 kg", check=positive)

    @property
    def k_s(self) -> float:
        return 4.0 * self.shear_modulus / math.sqrt(3.0) if self.shear_modulus is not None else self.stretching

    @property
    def k_b(self) -> float:
        return math.sqrt(3.0) * self.bending_modulus if self.bending_modulus is not None else self.bending


def macroscopic_moduli(k_s: float, k_al: float, k_ag: float) -> dict:
    """Eq. 12-15: shear modulus G, compression modulus K, Young's modulus Y, Poisson ratio of the network."""
    G = k_s * math.sqrt(3.0) / 4.0
    K = k_s * math.sqrt(3.0) / 2.0 + k_al / 2.0 + k_ag / 2.0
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
                                       check=positive)
    max_volume_drift: float = quantity(0.1, None, "stop when a membrane's volume drifts by more than this "
                                                  "(relative)", check=positive)
    max_vertex_speed: float = quantity(0.5, None, "stop when a vertex moves faster than this many grid spacings "
                                              "per time step (lattice units): a blow-up. Contact kicks (a "
                                              "nucleus vertex meeting a cell vertex inside the Morse range) "
                                              "reach about 0.2 for a step or two and are not one",
                                       check=positive)
    containment_check_interval: float = quantity(
        1e-5, "time", "time between two checks that the nucleus is inside the cell (a winding-number test: "
                      "about 75 ms for 1000 nucleus and 2000 cell vertices)", check=positive)


class Membrane:
    """Vertex state of one membrane (lattice units) and its reference geometry."""

    def __init__(self, name: str, mesh: Mesh, config: MembraneConfig, units, to_lattice_position):
        self.name = name
        self.config = config
        self.mesh_si = mesh
        self.x = to_lattice_position(mesh.vertices)
        self.v = np.zeros_like(self.x)
        self.f = np.zeros_like(self.x)
        self.triangles = mesh.triangles
        self.edges = mesh.edges
        self.wings = mesh.wings
        self.reference = ReferenceGeometry.of(self.x, mesh)
        lat = units.to_lattice
        self.mass = lat(config.vertex_mass, "mass")
        self.k_s = lat(config.k_s, "surface_tension")
        self.k_al = lat(config.local_area, "surface_tension")
        self.k_ag = lat(config.global_area, "surface_tension")
        self.k_b = lat(config.k_b, "energy")
        self.k_v = lat(config.volume, "pressure")
        self._buffers = None

    @property
    def n(self) -> int:
        return len(self.x)

    def add_internal_forces(self, neo_hookean: bool = True):
        ref = self.reference
        x, f = self.x, self.f
        threads = numba.get_num_threads()
        if threads > 1:
            if self._buffers is None or self._buffers.shape[0] != threads:
                self._buffers = np.zeros((threads,) + x.shape)
            F.add_internal_forces(x, self.edges, ref.edge_length, self.k_s, neo_hookean, self.triangles,
                                  ref.triangle_area, self.k_al, ref.area, self.k_ag, ref.volume, self.k_v,
                                  self.wings, ref.dihedral_angle, self.k_b, f, self._buffers)
            return
        if self.k_s:
            F.add_stretching(x, self.edges, ref.edge_length, self.k_s, neo_hookean, f)
        if self.k_al or self.k_ag or self.k_v:
            F.add_area_and_volume(x, self.triangles, ref.triangle_area, self.k_al, ref.area, self.k_ag,
                                  ref.volume, self.k_v, f)
        if self.k_b:
            F.add_bending(x, self.wings, ref.dihedral_angle, self.k_b, f)

    def volume(self) -> float:
        return F.volume(self.x, self.triangles)

    def area(self) -> float:
        return F.surface_area(self.x, self.triangles)

    def centroid(self) -> np.ndarray:
        return self.x.mean(axis=0)


def build_mesh(cfg: MembraneConfig, center, path: str) -> Mesh:
    if cfg.mesh_file:
        try:
            mesh = read_off(cfg.mesh_file)
        except (OSError, ValueError) as e:
            raise SceneError(f"{path}.mesh_file", cfg.mesh_file, f"cannot be read: {e}") from None
        return mesh.placed(center, cfg.radius)
    if cfg.vertices < 12:
        raise SceneError(f"{path}.vertices", cfg.vertices, "must be at least 12")
    return sphere(cfg.vertices, cfg.radius, center)


class SpringNetworkMembranes:
    """The OIF spring-network model (Eq. 7-11) on every membrane of the scene."""

    def __init__(self, config: MembraneModelConfig, context, neo_hookean: bool = True, name="oif-neohookean"):
        self.config = config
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
                d = geometry.signed_distance(mesh.vertices)
                if np.any(d <= 0):
                    raise SceneError(f"{path}.center", cfg.center,
                                     f"puts {int(np.sum(d <= 0))} vertices of the {mname} inside a wall "
                                     f"(closest {d.min():.3g} m); move it into the fluid")
            self.membranes.append(Membrane(mname, mesh, cfg, self.units, to_lat))
        outside = self.nucleus_vertices_outside()
        if outside:
            raise SceneError(context.path("membrane_model", "nucleus"), None,
                             f"puts {outside} nucleus vertices outside the cell: make it smaller "
                             "or move its center inside the cell")

    # scheduler ---------------------------------------------------------------------------------
    def add_forces(self, sim=None):
        """Zero the vertex forces and add every membrane's internal forces (first operation of a step)."""
        for m in self.membranes:
            m.f[...] = 0.0
            m.add_internal_forces(self.neo_hookean)

    def snapshot(self) -> dict:
        """Copies of every membrane's positions, velocities and forces."""
        return {m.name: (m.x.copy(), m.v.copy(), m.f.copy()) for m in self.membranes}

    def restore(self, snap: dict):
        for m in self.membranes:
            x, v, f = snap[m.name]
            m.x[...] = x
            m.v[...] = v
            m.f[...] = f

    def nucleus_vertices_outside(self) -> int:
        """How many nucleus vertices lie outside the cell membrane (winding number < 1/2); 0 without a nucleus."""
        if len(self.membranes) < 2:
            return 0
        cell, nucleus = self.membranes[0], self.membranes[1]
        w = np.empty(nucleus.n)
        F.winding_numbers(nucleus.x, cell.x, cell.triangles, w)
        return int(np.sum(w < 0.5))

    def violations(self, containment: bool = True) -> list[str]:
        """What is wrong with the membranes now (empty when all is well): NaN, over-stretched edges,
        volume drift, vertices inside a wall and, with ``containment``, nucleus vertices outside the cell."""
        out = []
        c = self.config
        for m in self.membranes:
            if not np.isfinite(m.x).all():
                out.append(f"the {m.name} membrane blew up (NaN/Inf positions): lower units.time_step or the moduli")
                continue
            speed = float(np.sqrt((m.v * m.v).sum(axis=1)).max()) if m.n else 0.0
            if not np.isfinite(speed) or speed > c.max_vertex_speed:
                u = self.units
                out.append(f"the {m.name} membrane blew up: a vertex moves at {speed:.3g} grid spacings per step "
                           f"({u.from_lattice(speed, 'velocity'):.3g} m/s), beyond membrane_model.max_vertex_speed "
                           f"= {c.max_vertex_speed:g}: lower units.time_step, the driving force or the moduli")
                continue
            lam = edge_lengths(m.x, m.edges) / m.reference.edge_length
            n_over = int(np.sum(lam > c.max_edge_stretch))
            if n_over:
                out.append(f"{n_over} edges of the {m.name} membrane are stretched beyond "
                           f"membrane_model.max_edge_stretch = {c.max_edge_stretch:g} times their rest length "
                           f"(largest {lam.max():.2f})")
            drift = m.volume() / m.reference.volume - 1.0
            if abs(drift) > c.max_volume_drift:
                out.append(f"the {m.name} volume drifted by {drift:+.1%}, beyond membrane_model.max_volume_drift "
                           f"= {c.max_volume_drift:g}: raise its volume modulus (k_v)")
            if self.geometry is not None:
                d = self.geometry.signed_distance(self.positions_si(m))
                if np.any(d < 0):
                    out.append(f"{int(np.sum(d < 0))} vertices of the {m.name} are inside a wall (deepest "
                               f"{-d.min():.3g} m): strengthen the wall contact or lower the speed")
        if containment and all(np.isfinite(m.x).all() for m in self.membranes):
            outside = self.nucleus_vertices_outside()
            if outside:
                out.append(f"{outside} nucleus vertices are outside the cell membrane: strengthen the "
                           "cell-nucleus contact (e.g. [contact.morse] epsilon or r_cut)")
        return out

    def check(self, sim=None, containment: bool = False):
        """Stop the run with a clear message when a membrane is broken (see violations())."""
        problems = self.violations(containment)
        if problems:
            step = getattr(sim, "step", "?")
            raise SimulationError(f"at step {step}: " + "; ".join(problems))

    def operations(self):
        n = max(1, int(round(self.config.check_interval / self.units.time_step)))
        ops = [Operation("membrane-forces", "forces", self.add_forces),
               Operation("membrane-check", "damage", self.check, interval=n, phase=n - 1)]
        if len(self.membranes) > 1:
            k = max(1, int(round(self.config.containment_check_interval / self.units.time_step)))
            ops.append(Operation("nucleus-containment", "damage", lambda sim: self.check(sim, containment=True),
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

    def derived(self):
        out = {"membrane_model": self.name}
        for m in self.membranes:
            out[f"{m.name}_vertices"] = m.n
            out[f"{m.name}_reference_volume"] = self.units.from_lattice(m.reference.volume, "volume")
            out[f"{m.name}_reference_area"] = self.units.from_lattice(m.reference.area, "area")
            mods = macroscopic_moduli(m.config.k_s, m.config.local_area, m.config.global_area)
            out[f"{m.name}_shear_modulus"] = mods["shear_modulus"]
            out[f"{m.name}_volume_drift"] = m.volume() / m.reference.volume - 1.0
        return out


def make_oif(config: MembraneModelConfig, context):
    return SpringNetworkMembranes(config, context, neo_hookean=True, name="oif-neohookean")


def make_linear(config: MembraneModelConfig, context):
    return SpringNetworkMembranes(config, context, neo_hookean=False, name="oif-linear")
