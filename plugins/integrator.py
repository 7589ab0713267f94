"""Newton's equation of motion for the vertices (the study's Eq. 6)."""
from __future__ import annotations

import numba

from core.simulation import Operation


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def leapfrog(x, v, f, inv_mass):
    """Kick-drift (dt = 1): v(t + 1/2) = v(t - 1/2) + F(t)/m, x(t + 1) = x(t) + v(t + 1/2)."""
    for i in range(x.shape[0]):
        for d in range(3):
            v[i, d] += f[i, d] * inv_mass
            x[i, d] += v[i, d]


class VelocityVerlet:
    """Velocity Verlet in its leapfrog (kick-drift) form: symplectic, second order, one force evaluation
    per step, the same trajectory as ESPResSo's velocity Verlet. The friction coupling reads the stored
    vertex velocity, i.e. the half-step velocity v(t - 1/2)."""

    def __init__(self, cfg, context):
        self.model = context.component("membrane_model")

    def advance(self, sim=None):
        for m in self.model.membranes:
            leapfrog(m.x, m.v, m.f, 1.0 / m.mass)

    def operations(self):
        return [Operation("integrate", "integration", self.advance)]

    def derived(self):
        return {"integrator": "velocity-verlet"}


def make_velocity_verlet(cfg, context):
    return VelocityVerlet(cfg, context)
