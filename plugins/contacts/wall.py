"""Soft-sphere repulsion between membrane vertices and the channel walls (the study's Eq. 26): the kernel
over the geometry's signed wall distance (flowsolvers/wall_distance.py) with the soft-sphere law of laws.py."""
from __future__ import annotations

import math

import attrs
import numba
import numpy as np

from core.errors import FieldError
from core.scene import positive, quantity
from core.units import UnitSystem
from core.simulation import Operation
from core.stability import Limit, upper_limit
from core.threads import partitions
from flowsolvers.wall_distance import distance_to_walls_within
from plugins.contacts.laws import SoftSphereLaw, soft_sphere_force

STUDY_A_MODEL = 0.0005
"""Eq. 26's a in the study's model units [F][L]^2.2."""
STUDY_A = UnitSystem.from_study().strength_from_model_units(STUDY_A_MODEL, 1.2)
"""The same in SI: 3.15e-26 N m^2.2."""


@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def add_wall_repulsion(x, origin, dx, planes, segments, boxes, period, strength, exponent, cutoff, floor, h,
                       force_scale, force_at_cutoff, force, parts):
    """Eq. 26 of the study: U = a d^-n for d < r_cut, d the distance of a vertex to the nearest wall; the
    force n a d^-(n+1) less ``force_at_cutoff`` (0 for Eq. 26; its value at r_cut for the shifted force)
    along grad d is added to ``force`` (times ``force_scale``: SI -> lattice); closer than ``floor`` the
    force keeps its value at the floor. ``x`` in lattice coordinates, origin/dx/cutoff/floor/h in m, the
    forces in N. Returns the smallest distance seen (m).

    The vertices are cut into ``parts`` ranges (core.threads.partitions). Within a range each distance is
    searched below max(r_cut, the smallest so far) (``distance_to_walls_within``): a vertex farther than both
    feels no force and cannot lower the minimum, so the walls it cannot be nearer to are not visited; forces
    and minimum are the numbers of the search over every wall (the study case's wall operation: 0.15-0.21 ->
    0.07-0.10 ms per coupled step). The
    gradient's points lie within d + h < r_cut + h of a wall, and are searched below r_cut + 2 h."""
    n = x.shape[0]
    best_of_part = np.empty(parts)
    near = cutoff + 2.0 * h
    for t in numba.prange(parts):
        best = np.inf
        for i in range(t * n // parts, (t + 1) * n // parts):
            px = origin[0] + dx * x[i, 0]
            py = origin[1] + dx * x[i, 1]
            pz = origin[2] + dx * x[i, 2]
            d = distance_to_walls_within(px, py, pz, planes, segments, boxes, period, max(best, cutoff))
            if d < best:
                best = d
            if d >= cutoff:
                continue
            gx = (distance_to_walls_within(px + h, py, pz, planes, segments, boxes, period, near)
                  - distance_to_walls_within(px - h, py, pz, planes, segments, boxes, period, near)) / (2 * h)
            gy = (distance_to_walls_within(px, py + h, pz, planes, segments, boxes, period, near)
                  - distance_to_walls_within(px, py - h, pz, planes, segments, boxes, period, near)) / (2 * h)
            gz = (distance_to_walls_within(px, py, pz + h, planes, segments, boxes, period, near)
                  - distance_to_walls_within(px, py, pz - h, planes, segments, boxes, period, near)) / (2 * h)
            r = max(d, floor)
            mag = soft_sphere_force(r, strength, exponent, force_scale) - force_scale * force_at_cutoff
            force[i, 0] += mag * gx
            force[i, 1] += mag * gy
            force[i, 2] += mag * gz
        best_of_part[t] = best
    # the smallest distance by a serial loop: a parallel reduction here compiled at about 0.5 s
    out = np.inf
    for t in range(parts):
        if best_of_part[t] < out:
            out = best_of_part[t]
    return out


def _strength_given_once(instance, attribute, value):
    if value is not None and instance.strength is not None:
        raise FieldError(attribute.name, value, f"give the wall strength once: strength = {instance.strength!r} "
                                                f"(N m^(n+1)) is given too")
    if value is not None:
        positive(instance, attribute, value)


def _floor_inside_cutoff(instance, attribute, value):
    if value and not instance.min_distance < instance.cutoff:
        raise FieldError(attribute.name, value, f"the shifted force needs min_distance < cutoff: min_distance = "
                                                f"{instance.min_distance!r} m holds the force at its value there, and at "
                                                f"or beyond cutoff = {instance.cutoff!r} m the shifted force is 0 or "
                                                f"attractive; lower min_distance")


@attrs.frozen(kw_only=True)
class SoftSphereWallConfig:
    strength: float | None = quantity(None, "power_law_strength", "a of U = a r^-n (N m^(n+1), 2.2 for n = 1.2); default "
                                      "Eq. 26's 0.0005 [F][L]^2.2 = 3.15e-26 N m^2.2",
                                      check=attrs.validators.optional(positive))
    strength_model: float | None = quantity(None, None, "a in the model units [F][L]^(n+1) of [units] (Eq. 26: "
                                            "0.0005), converted with the exponent n + 1; instead of strength",
                                            check=_strength_given_once)
    exponent: float = quantity(1.2, None, "n of U = a r^-n", check=positive)
    cutoff: float = quantity(1e-7, "length", "r_cut (m); study: 0.1 [L]", check=positive)
    min_distance: float = quantity(5e-8, "length", "closer than this the force stays at its value there: the "
                                   "potential's stiffness grows as d^-(n+2), and at 50 nm it is still well inside "
                                   "the explicit integrator's limit for the study's vertex mass and time step "
                                   "(a vertex pressed closer was launched out of the channel)", check=positive)
    shifted: bool = quantity(False, doc="false: Eq. 26, the force jumps from n a r_cut^-(n+1) to 0 at the "
                             "cut-off; true: the force shifted to 0 there, n a (d^-(n+1) - r_cut^-(n+1)), "
                             "continuous, so that a short cut-off does not kick the vertices crossing it "
                             "(needs min_distance < cutoff)", check=_floor_inside_cutoff)


class SoftSphereWall:
    """U(r) = a r^-n for r < r_cut, r the vertex's distance to the nearest wall (the geometry's exact
    signed distance); the force points along the distance gradient."""

    def __init__(self, cfg: SoftSphereWallConfig, context):
        units = context.units
        if cfg.strength is None:
            a = STUDY_A if cfg.strength_model is None else units.strength_from_model_units(cfg.strength_model,
                                                                                           cfg.exponent)
            cfg = attrs.evolve(cfg, strength=a, strength_model=None)
        self.cfg = cfg
        self.strength_multiple = cfg.strength / STUDY_A
        """a as a multiple of Eq. 26's 3.15e-26 N m^2.2 (meaningful for the study's n = 1.2)."""
        self.model = context.component("membrane_model")
        self.geometry = context.component("flow_solver").geometry
        self.units = units
        self.h = 1e-3 * self.units.grid_spacing
        self.min_distance = np.inf
        self.solver = context.component("flow_solver")
        self.path = context.path("contact")
        self.origin = np.asarray(self.geometry.origin, dtype=np.float64)
        self.force_to_lattice = units.to_lattice(1.0, "force")
        """N -> lattice force units, converted once (the kernel works in SI distances and forces)."""
        self.force_at_cutoff = SoftSphereLaw(cfg.strength, cfg.exponent).force(cfg.cutoff) if cfg.shifted else 0.0
        """N: what the shifted force subtracts (0 for Eq. 26's cut force)."""

    def add_forces(self, sim=None):
        cfg = self.cfg
        walls = self.geometry.walls
        if walls is None:
            return
        for m in self.model.membranes:
            dmin = add_wall_repulsion(m.x, self.origin, self.units.grid_spacing, walls.planes, walls.segments,
                                      walls.boxes, walls.period, cfg.strength, cfg.exponent, cfg.cutoff, cfg.min_distance,
                                      self.h, self.force_to_lattice, self.force_at_cutoff, m.f, partitions())
            self.min_distance = min(self.min_distance, dmin)

    def snapshot(self) -> dict:
        return {"min_distance": float(self.min_distance)}

    def restore(self, snap: dict):
        # the smallest distance is over the whole run: a rewind does not raise it, a resumed run gets it back
        self.min_distance = min(self.min_distance, snap["min_distance"])

    def operations(self):
        return [Operation("wall-repulsion", "forces", self.add_forces)]

    def derived(self):
        return {"min_wall_distance": self.min_distance}

    def stability_limits(self) -> list[Limit]:
        """omega dt of the wall contact at the closest expected distance, per membrane (a warning).

        The contact stiffness is k(d) = n (n + 1) a d^-(n+2) (from U = a d^-n), highest at the force floor
        ``min_distance`` (closer, the force stays constant). A vertex pressed onto a wall with the force F
        sits where n a d^-(n+1) = F: ``pressing_force`` estimates F from the driving pressure; the vertex
        alone moves (the wall is fixed), so omega^2 = k(d) / m, and the explicit integrator needs
        omega dt < 2. A warning, not a refusal: the pressing force is an estimate."""
        u = self.units
        cfg = self.cfg
        if self.geometry.walls is None:
            return []
        f_unit = u.from_lattice(1.0, "force")
        law = SoftSphereLaw(u.strength_to_lattice(cfg.strength, cfg.exponent), cfg.exponent)     # lattice
        n = cfg.exponent
        cut = u.to_lattice(cfg.cutoff, "length")
        floor = u.to_lattice(cfg.min_distance, "length")
        f_cut = law.force(cut) if cfg.shifted else 0.0     # the shifted force: F(d) - F(r_cut)
        solver = self.solver
        out = []
        worst = None
        held = None
        for m in self.model.membranes:
            F = pressing_force(self.model, solver, m)
            d = law.balance_distance(F + f_cut, cut)
            if held is None or d < held[0]:
                held = (d, m, F)
            d = max(d, floor)
            k = law.stiffness(d)
            w = math.sqrt(k / m.mass)
            if worst is None or w > worst[0]:
                worst = (w, m, F, d, k)
        if worst is None:
            return out
        w, m, F, d, k = worst
        path = self.path
        d_held, m_held, F_held = held
        dt_max = u.time_step * 2.0 / w
        f_floor = law.force(floor) - f_cut
        ratio = f_floor / F_held if F_held > 0 else math.inf
        out.append(Limit(
            path=f"{path}.strength", value=ratio, limit=WALL_HOLD, ok=bool(ratio >= WALL_HOLD), safe=f">= {WALL_HOLD}",
            quantity="largest wall force / expected pressing force",
            message=(f"the wall repulsion a = {cfg.strength:.3g} N m^{n + 1:g} stops growing at its force floor "
                     f"{path}.min_distance = {cfg.min_distance:.3g} m, at {f_floor * f_unit:.3g} N, {ratio:.2g} of the "
                     f"expected pressing force {F_held * f_unit:.3g} N on a {m_held.name} vertex: the vertex can be "
                     f"pushed into the wall; raise {path}.strength above "
                     f"{cfg.strength * WALL_HOLD / ratio:.3g} or lower {path}.min_distance")))
        out.append(upper_limit(
            f"{path}.strength", w, 2.0, quantity="omega dt (wall contact)", severity="warning",
            safe="omega dt < 2 at the closest expected distance",
            message=(f"the wall repulsion a = {cfg.strength:.3g} N m^{n + 1:g} reaches the stiffness "
                     f"{u.from_lattice(k, 'surface_tension'):.3g} N/m at the closest expected distance "
                     f"{d * u.grid_spacing:.3g} m (where it balances {F * f_unit:.3g} N pressing a {m.name} vertex "
                     f"of {m.vertex_mass:.3g} kg), omega dt = {w:.3g} at time step {u.time_step:.3g} s, "
                     f"{'below' if w < 2 else 'above'} 2: lower {path}.strength, raise {path}.min_distance or "
                     f"lower units.time_step below {dt_max:.3g} s")))
        return out


WALL_HOLD = 0.5
"""The wall's largest force (at its floor, min_distance) must be at least this fraction of the expected
pressing force (which takes 10 x the driving pressure where 3.1-6.1 x was measured: PRESSURE_CONCENTRATION).
Measured with ``squeezelab stability-map`` (family contact, the study's squeeze with a 500-vertex cell)."""

PRESSURE_CONCENTRATION = 10.0
"""How many times the driving pressure over a vertex's area a vertex is pressed with at the closest
approach. In the study's passage the closest vertices felt 3.1-6.1 times it from the wall (115 nm with the
scene's wall, 16 nm with Eq. 26's) and 0.4-1.0 times it from the other membrane (Morse, 0.93-0.98 um):
10 puts the expected closest distance nearer than all of them (core/stability.py)."""


def pressing_force(model, solver, m) -> float:
    """The force (lattice units) expected to press a vertex of membrane m onto a wall or another membrane:
    PRESSURE_CONCENTRATION x the driving pressure |f| L (body force times the periodic length: the pressure
    drop the flow puts across the channel, and so across a cell that blocks it) x the area per vertex
    S / n of m. Zero without a flow solver or driving."""
    if solver is None:
        return 0.0
    rho = solver.density_lattice
    f = float(np.abs(solver.body_force_lattice).max()) * rho
    length = solver.geometry.shape[0]
    return PRESSURE_CONCENTRATION * f * length * m.reference.area / m.n


def make_soft_sphere_wall(cfg, context):
    return SoftSphereWall(cfg, context)
