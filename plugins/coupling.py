"""Fluid-membrane couplings: the study's friction IBM (Eq. 18-19) and a classical Peskin IBM."""
from __future__ import annotations

import math

import attrs
import numba
import numpy as np

from core.errors import FieldError, SceneError
from core.scene import one_of, positive, quantity
from core.simulation import Operation
from plugins import ibm_kernels as K


def _opt_positive(instance, attribute, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise FieldError(attribute.name, value, "must be a finite number > 0 (or left out)")


@attrs.frozen(kw_only=True)
class FrictionConfig:
    """Friction coefficient zeta of Eq. 18, by Eq. 19 unless given."""

    friction_coefficient: float | None = quantity(None, "friction", "zeta (kg/s); default: Eq. 19",
                                                  check=_opt_positive)
    scale: float = quantity(1.0, None, "multiplies zeta (Eq. 19 or friction_coefficient): a stiffer coupling "
                                       "leaks less fluid through the membrane (slip u - v = F / zeta)",
                            check=positive)
    reference_friction: float = quantity(1.82e-9, "friction",
                                         "zeta_ref: 1.82 in the study's units ([F][t]/[L] = 1e-9 kg/s)",
                                         check=positive)
    reference_vertices: int = quantity(393, None, "n_ref of Eq. 19", check=positive)
    reference_area: float = quantity(201e-12, "area", "S_ref of Eq. 19 (201 um^2)", check=positive)
    reference_viscosity: float = quantity(1.53e-3, "dynamic_viscosity", "viscosity zeta_ref belongs to",
                                          check=positive)
    stencil: str = quantity("trilinear", None,
                            "'trilinear' (the study's linear interpolation, 2 nodes per axis) or 'delta4' "
                            "(Peskin's 4-point delta, smoother: see docs/validation.md)",
                            check=one_of("trilinear", "delta4"))


def friction_coefficient(cfg: FrictionConfig, n_vertices: int, area: float, viscosity: float) -> float:
    """Eq. 19, zeta = zeta_ref (n_ref / n) sqrt(S / S_ref), scaled linearly with the viscosity (Stokes drag);
    SI in, SI out."""
    return (cfg.reference_friction * (viscosity / cfg.reference_viscosity) * cfg.reference_vertices / n_vertices
            * math.sqrt(area / cfg.reference_area))


class FrictionIBM:
    """Eq. 18: F = zeta (u - v) on each vertex (u trilinearly interpolated), -F spread to the fluid with
    the same weights; both membranes of a cell get the cell's zeta (Eq. 19 with the cell's sqrt(S)/n)."""

    def __init__(self, cfg: FrictionConfig, context):
        self.solver = context.component("flow_solver")
        self.model = context.component("membrane_model")
        units = context.units
        cell = self.model.membranes[0]
        area_si = units.from_lattice(cell.reference.area, "area")
        mu = self.solver.config.viscosity
        zeta_si = cfg.scale * (cfg.friction_coefficient or friction_coefficient(cfg, cell.n, area_si, mu))
        self.zeta_si = zeta_si
        self.zeta = units.to_lattice(zeta_si, "friction")
        for m in self.model.membranes:
            if self.zeta / m.mass >= 1.0:
                raise SceneError(context.path("fluid_coupling", "friction_coefficient"), zeta_si,
                                 f"gives zeta dt / m = {self.zeta / m.mass:.3g} for the {m.name}; the explicit "
                                 "coupling needs it well below 1: raise vertex_mass or lower units.time_step")
        self.u = self.solver.request_velocity_field()
        self.field = self.solver.request_force_field()
        self.scale = self.solver.force_field_scale
        self.stencil = cfg.stencil
        self._buffers = None

    def exchange(self, sim=None):
        if self.stencil == "trilinear":
            for m in self.model.membranes:
                K.friction_trilinear(self.u, m.x, m.v, self.zeta, m.f, self.field, self.scale)
            return
        threads = numba.get_num_threads()
        if threads == 1:
            for m in self.model.membranes:
                K.friction_delta4(self.u, m.x, m.v, self.zeta, m.f, self.field, self.scale)
            return
        if self._buffers is None or self._buffers.shape[0] != threads:
            self._buffers = np.zeros((threads, 3, self.field[0].size), dtype=self.field.dtype)
        for m in self.model.membranes:
            K.friction_delta4_parallel(self.u, m.x, m.v, self.zeta, m.f, self.field, self.scale, self._buffers)

    def operations(self):
        return [Operation("friction-coupling", "coupling", self.exchange)]

    def derived(self):
        return {"fluid_coupling": "friction-ibm", "coupling_stencil": self.stencil,
                "friction_coefficient": self.zeta_si,
                "friction_dt_over_mass": self.zeta / self.model.membranes[0].mass}


class PeskinIBM:
    """Classical immersed boundary (Peskin 2002): membrane forces spread with the 4-point delta, vertices
    advected with the fluid velocity interpolated with the same delta (no vertex mass, no integrator)."""

    def __init__(self, cfg, context):
        if context.has("integrator"):
            raise SceneError("components.integrator", context.scene.components["integrator"],
                             "must be left out with fluid_coupling = 'peskin-ibm', which moves the vertices itself")
        self.solver = context.component("flow_solver")
        self.model = context.component("membrane_model")
        self.u = self.solver.request_velocity_field()
        self.field = self.solver.request_force_field()
        self.scale = self.solver.force_field_scale
        self._uv = {m.name: np.zeros_like(m.x) for m in self.model.membranes}

    def spread(self, sim=None):
        for m in self.model.membranes:
            K.spread_delta4(self.field, m.x, m.f, self.scale)

    def advect(self, sim=None):
        for m in self.model.membranes:
            uv = self._uv[m.name]
            K.interpolate_delta4(self.u, m.x, uv)
            m.v[...] = uv
            m.x += uv

    def operations(self):
        return [Operation("peskin-spread", "coupling", self.spread),
                Operation("peskin-advect", "integration", self.advect)]

    def derived(self):
        return {"fluid_coupling": "peskin-ibm"}


def make_friction(cfg, context):
    return FrictionIBM(cfg, context)


def make_peskin(cfg, context):
    return PeskinIBM(cfg, context)
