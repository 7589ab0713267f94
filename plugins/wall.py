"""Soft-sphere repulsion between membrane vertices and the channel walls (the study's Eq. 26)."""
from __future__ import annotations

import attrs
import numpy as np

from core.scene import positive, quantity
from core.simulation import Operation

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
        for m in self.model.membranes:
            p = self.model.positions_si(m)
            d = self.geometry.signed_distance(p)
            self.min_distance = min(self.min_distance, float(d.min()))
            near = np.nonzero(d < self.cfg.cutoff)[0]
            if near.size == 0:
                continue
            q = p[near]
            grad = np.empty_like(q)
            for k in range(3):
                e = np.zeros(3)
                e[k] = self.h
                grad[:, k] = (self.geometry.signed_distance(q + e) - self.geometry.signed_distance(q - e)) / (2 * self.h)
            r = np.maximum(d[near], 1e-3 * self.cfg.cutoff)
            mag = self.cfg.exponent * self.cfg.strength * r ** (-self.cfg.exponent - 1.0)  # N, = -dU/dr
            m.f[near] += u.to_lattice(mag[:, None] * grad, "force")

    def operations(self):
        return [Operation("wall-repulsion", "forces", self.add_forces)]

    def derived(self):
        return {"min_wall_distance": self.min_distance}


def make_soft_sphere_wall(cfg, context):
    return SoftSphereWall(cfg, context)
