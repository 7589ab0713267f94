"""Soft-sphere repulsion between membrane vertices and the channel walls (the study's Eq. 26)."""
from __future__ import annotations

import attrs
import numpy as np

from core.scene import positive, quantity
from core.simulation import Operation
from flowsolvers.wall_distance import add_wall_repulsion

# Eq. 26 gives a = 0.0005 in the study's units ([F][L]^2.2): in SI, 0.0005 * 1e-9 N * (1e-6 m)^2.2.
STUDY_A = 0.0005 * 1e-9 * (1e-6) ** 2.2


@attrs.frozen(kw_only=True)
class SoftSphereWallConfig:
    strength: float = quantity(STUDY_A, None, "a of U = a r^-1.2 (N m^2.2); study: 0.0005 [F][L]^2.2",
                               check=positive)
    exponent: float = quantity(1.2, None, "n of U = a r^-n", check=positive)
    cutoff: float = quantity(1e-7, "length", "r_cut (m); study: 0.1 [L]", check=positive)


class SoftSphereWall:
    """U(r) = a r^-n for r < r_cut, r the vertex's distance to the nearest wall (the geometry's exact
    signed distance); the force points along the distance gradient."""

    def __init__(self, cfg: SoftSphereWallConfig, context):
        self.cfg = cfg
        self.model = context.component("membrane_model")
        self.geometry = context.component("flow_solver").geometry
        self.units = context.units
        self.h = 1e-3 * self.units.grid_spacing
        self.min_distance = np.inf

    def add_forces(self, sim=None):
        u = self.units
        cfg = self.cfg
        walls = self.geometry.walls
        if walls is None:
            return
        origin = np.asarray(self.geometry.origin, dtype=np.float64)
        scale = u.to_lattice(1.0, "force")
        for m in self.model.membranes:
            dmin = add_wall_repulsion(m.x, origin, u.grid_spacing, walls.planes, walls.segments, walls.period,
                                      cfg.strength, cfg.exponent, cfg.cutoff, self.h, scale, m.f)
            self.min_distance = min(self.min_distance, dmin)

    def operations(self):
        return [Operation("wall-repulsion", "forces", self.add_forces)]

    def derived(self):
        return {"min_wall_distance": self.min_distance}


def make_soft_sphere_wall(cfg, context):
    return SoftSphereWall(cfg, context)
