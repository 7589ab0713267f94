"""The nucleus held in its cell by the cytoskeleton: a linear tether between the two membranes' centroids.

The study's compound cell has nothing between its nucleus and its cell membrane but the buffer and the
Morse repulsion (Eq. 17): the nucleus is free to move through the cell until it presses on the membrane.
In a real cell the cytoskeleton (actin, intermediate filaments, the LINC complex) holds it, and the
cytoplasm is an elastic solid on the passage's time scale (a few hundred microseconds). This component
models that at the lowest order: the restoring force of an elastic medium on a displaced rigid sphere.
By the correspondence between Stokes flow and incompressible linear elasticity (velocity -> displacement,
viscosity -> shear modulus), a sphere of radius a displaced by delta in an unbounded incompressible solid of
shear modulus G is held by F = 6 pi G a delta, the elastic twin of Stokes' drag. In a cell of finite size
the medium is confined and holds more firmly, so this is a lower bound for a given G.

F acts on the displacement of the nucleus's centroid from the cell's, relative to where it started:
F = -k (d - d0), d = c_nucleus - c_cell, spread evenly over the nucleus's vertices and its opposite over
the cell's, so the total momentum is unchanged. It is a departure from the study, off unless a scene lists
it (``contact = [..., "nucleus-tether"]``).
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from core.errors import FieldError
from core.scene import optional_positive, quantity
from core.simulation import Observable, Operation
from core.stability import upper_limit
from plugins.contacts.pair import named_membranes


def tether_stiffness(shear_modulus: float, radius: float) -> float:
    """k = 6 pi G a (SI): the elastic analogue of Stokes' drag on a sphere of radius a (module docstring)."""
    return 6.0 * math.pi * shear_modulus * radius


@attrs.frozen(kw_only=True)
class TetherConfig:
    """[contact.nucleus-tether]: the cytoskeleton's hold on the nucleus, from a shear modulus or a stiffness."""

    shear_modulus: float | None = quantity(
        None, "pressure", "G of the cytoplasm as an elastic solid (Pa): k = 6 pi G a_nucleus (measured cytoplasm "
                          "moduli lie between some 10 and 1000 Pa)", check=optional_positive)
    stiffness: float | None = quantity(None, "surface_tension", "k (N/m) given directly, instead of shear_modulus",
                                       check=optional_positive)
    between: tuple[str, str] = quantity(("cell", "nucleus"), None, "the outer membrane and the one it holds")

    def __attrs_post_init__(self):
        if (self.shear_modulus is None) == (self.stiffness is None):
            raise FieldError("shear_modulus", self.shear_modulus,
                             f"with stiffness = {self.stiffness!r}: give exactly one of shear_modulus (Pa) and "
                             "stiffness (N/m)")
        if self.between[0] == self.between[1]:
            raise FieldError("between", list(self.between), "must name two different membranes (outer, inner)")


class NucleusTether:
    """F = -k (d - d0) on the inner membrane's centroid, its opposite on the outer's (role 'forces')."""

    def __init__(self, cfg: TetherConfig, context):
        self.model = context.component("membrane_model")
        self.path = context.path("contact")
        self.outer, self.inner = named_membranes(self.model, cfg.between, f"{self.path}.between")
        self.units = context.units
        self.stiffness_si = (cfg.stiffness if cfg.stiffness is not None
                             else tether_stiffness(cfg.shear_modulus, self.inner.radius))
        self.field = "stiffness" if cfg.stiffness is not None else "shear_modulus"
        self.k = self.units.to_lattice(self.stiffness_si, "surface_tension")
        self.rest = self.inner.centroid() - self.outer.centroid()
        """d0: the offset the scene starts with (the tether's rest state)."""
        self.force = np.zeros(3)
        """The force on the inner membrane at the last step (lattice units)."""

    def add_forces(self, sim=None):
        d = self.inner.centroid() - self.outer.centroid() - self.rest
        self.force = -self.k * d
        self.inner.f += self.force / self.inner.n
        self.outer.f -= self.force / self.outer.n

    def operations(self):
        return [Operation("contact-nucleus-tether", "forces", self.add_forces)]

    def observables(self):
        return {"tether_force": Observable(lambda: float(np.sqrt(self.force @ self.force)), "force",
                                           "the tether's force on the nucleus (magnitude) in the last force pass "
                                           "(0 before the first coupled step: a warm-up computes none)")}

    def snapshot(self) -> dict:
        return {"force": self.force.copy()}

    def restore(self, snap: dict):
        self.force = np.asarray(snap["force"], float).copy()

    def derived(self) -> dict:
        return {"tether_stiffness": self.stiffness_si}

    def stability_limits(self):
        """omega dt of the two bodies on the tether, omega^2 = k (1/M_inner + 1/M_outer), below 2 for the explicit
        integrator (the limit of the leapfrog on a spring)."""
        u = self.units
        w = math.sqrt(self.k * (1.0 / (self.inner.n * self.inner.mass) + 1.0 / (self.outer.n * self.outer.mass)))
        return [upper_limit(
            f"{self.path}.{self.field}", w, 2.0, quantity="omega dt (nucleus tether)",
            safe="omega dt < 2",
            message=(f"the tether's stiffness {self.stiffness_si:.3g} N/m on the {self.inner.name} "
                     f"({self.inner.n} vertices) and the {self.outer.name} ({self.outer.n}) gives omega dt = {w:.3g} "
                     f"at time step {u.time_step:.3g} s, {'below' if w < 2 else 'above'} 2: lower it or "
                     "units.time_step"))]


def make_nucleus_tether(cfg: TetherConfig, context):
    return NucleusTether(cfg, context)
