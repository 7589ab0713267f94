"""The D3Q19 lattice Boltzmann flow solver (the study's Sec. III A, Eq. 3-5).

Body-force driven (Guo forcing), periodic in x, halfway bounce-back on a voxel solid mask, moving walls
by Ladd's correction. Populations are stored as deviations from the rest equilibrium w_i (f_i - w_i),
which keeps float32 accurate. Internal arrays are [q, z, y, x] (x contiguous); everything handed out
is in physical axes [x, y, z] and SI units.
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from core.errors import FieldError, SceneError, SimulationError
from core.scene import finite, in_range, one_of, positive, quantity
from core.simulation import Field, Observable, Operation
from flowsolvers import kernels
from flowsolvers.lattice import CS2

DTYPES = {"f64": np.float64, "f32": np.float32}
_COUPLING_FIELDS = ("force_field", "force_applied", "velocity_field", "density_field")
"""Optional per-node fields, allocated when a coupling asks for them; part of the solver's state."""


@attrs.frozen(kw_only=True)
class DrivingConfig:
    """How the flow is driven: a uniform body force (the study's way) or a target mean velocity."""

    mode: str = quantity("body_force", None, "'body_force' or 'mean_velocity'",
                         check=one_of("body_force", "mean_velocity"))
    body_force: tuple[float, float, float] = quantity((0.0, 0.0, 0.0), "force_density",
                                                      "uniform force per volume (mode body_force)", check=finite)
    mean_velocity: float = quantity(0.0, "velocity",
                                    "target mean x-velocity over the fluid nodes (mode mean_velocity)",
                                    check=finite)
    tolerance: float = quantity(1e-3, None, "relative accuracy of the mean velocity (mode mean_velocity)",
                                check=in_range(0.0, 0.5, lo_open=True))

    def __attrs_post_init__(self):
        if self.mode == "mean_velocity" and self.mean_velocity == 0.0:
            raise FieldError("mean_velocity", self.mean_velocity, "must be non-zero in mode 'mean_velocity'")


@attrs.frozen(kw_only=True)
class LBMConfig:
    """Fluid and solver options ([fluid] table)."""

    density: float = quantity(1000.0, "density", "fluid density rho", check=positive)
    viscosity: float = quantity(1e-3, "dynamic_viscosity", "dynamic viscosity mu", check=positive)
    precision: str = quantity("f64", None, "'f64' or 'f32' populations", check=one_of("f64", "f32"))
    max_mach: float = quantity(0.35, None, "stop the run when |u|/c_s exceeds this (lattice Mach number)",
                               check=in_range(0.0, 1.0, lo_open=True))
    stability_check_interval: int = quantity(100, None, "steps between two blow-up checks", check=positive)
    driving: DrivingConfig = attrs.field(factory=DrivingConfig, metadata={"doc": "driving of the flow"})


class LatticeBoltzmannSolver:
    """D3Q19 LBM with a swappable collision model; the fluid of every scene."""

    def __init__(self, config: LBMConfig, geometry, collision, units, path=lambda f: f"fluid.{f}"):
        self.config = config
        self.geometry = geometry
        self.collision = collision
        self.units = units
        self.dtype = DTYPES[config.precision]
        nu = config.viscosity / config.density
        self.tau = units.relaxation_time(nu)
        if self.tau <= 0.5 + 1e-4:
            raise SceneError(path("viscosity"), config.viscosity,
                             f"gives the lattice relaxation time tau = {self.tau:.6f}, which must exceed 1/2: "
                             "raise units.time_step or lower units.grid_spacing")
        self.omega_plus, self.omega_minus = collision.relaxation_rates(self.tau)
        for w, name in ((self.omega_plus, "omega+"), (self.omega_minus, "omega-")):
            if not (0.0 < w < 2.0):
                raise SceneError(path("viscosity"), config.viscosity,
                                 f"gives {name} = {w:.4f} outside the stable range (0, 2)")
        # Internal layout [z, y, x].
        solid = np.ascontiguousarray(np.transpose(geometry.solid, (2, 1, 0)))
        self.solid = solid
        self.fluid_mask = (~solid).astype(self.dtype)
        self.n_fluid = int((~solid).sum())
        if self.n_fluid == 0:
            raise SceneError("geometry", None, "has no fluid node")
        wall = np.ascontiguousarray(np.transpose(geometry.wall_velocity, (0, 3, 2, 1)))
        wall_lat = units.to_lattice(wall, "velocity")
        self.max_wall_speed = float(np.abs(wall_lat).max()) if wall_lat.size else 0.0
        dst, src, dirs, term = kernels.boundary_links(solid, wall_lat)
        self.links = (dst, src, term.astype(self.dtype))
        shape = (19,) + solid.shape
        self.f = np.zeros(shape, self.dtype)
        self.f_next = np.zeros(shape, self.dtype)
        self.kernel = kernels.StreamCollide(config.precision, solid.shape)
        self.force_field = None
        """Per-node force density the couplings add into for the next step (lattice units)."""
        self.force_applied = None
        """Force field of the last step (lattice units), for the half-force velocity correction."""
        self.velocity_field = None
        self.density_field = None
        self.steps = 0
        self._moments_step = -1
        self._rho = np.ones(solid.shape)
        self._u = np.zeros((3,) + solid.shape)
        d = config.driving
        if d.mode == "body_force":
            self.body_force_lattice = np.asarray(units.to_lattice(np.asarray(d.body_force), "force_density")
                                                 / self._density_lattice_factor(), float)
        else:
            self.body_force_lattice = np.array([self._initial_force_guess(d.mean_velocity), 0.0, 0.0])
        self.max_mach_seen = 0.0

    # ------------------------------------------------------------------------------------------
    def _density_lattice_factor(self) -> float:
        """Lattice density of the fluid (populations are normalised to rho_lattice = 1)."""
        return self.units.to_lattice(self.config.density, "density")

    def _initial_force_guess(self, mean_velocity: float) -> float:
        """Plane-Poiseuille estimate f = 12 nu U / h^2 (lattice units), h the characteristic length."""
        u = self.units.to_lattice(mean_velocity, "velocity")
        h = self.geometry.characteristic_length / self.units.grid_spacing
        return 12.0 * self.nu_lattice * u / h**2

    @property
    def nu_lattice(self) -> float:
        """Lattice kinematic viscosity (tau - 1/2) c_s^2."""
        return (self.tau - 0.5) * CS2

    def initialize(self, velocity=None, density=None):
        """Set the populations to the equilibrium of a velocity field [nx, ny, nz, 3] (m/s) and a density
        field [nx, ny, nz] (kg/m^3); defaults: fluid at rest at the scene's density."""
        from flowsolvers.lattice import VELOCITIES, WEIGHTS
        shape = self.solid.shape
        u = np.zeros((3,) + shape)
        if velocity is not None:
            u = np.transpose(self.units.to_lattice(np.asarray(velocity, float), "velocity"), (3, 2, 1, 0)).copy()
        rho = np.ones(shape)
        if density is not None:
            rho = np.transpose(np.asarray(density, float), (2, 1, 0)) / self.config.density
        u[:, self.solid] = 0.0
        usq = (u * u).sum(axis=0)
        for q in range(19):
            cu = VELOCITIES[q, 0] * u[0] + VELOCITIES[q, 1] * u[1] + VELOCITIES[q, 2] * u[2]
            feq = WEIGHTS[q] * ((rho - 1.0) + rho * (3.0 * cu + 4.5 * cu * cu - 1.5 * usq))
            self.f[q] = np.where(self.solid, 0.0, feq)
        self._moments_step = -1

    def snapshot(self) -> dict:
        """A copy of the solver's state (for keeping the last good state of a run)."""
        snap = {"f": self.f.copy(), "steps": self.steps, "body_force": self.body_force_lattice.copy()}
        for name in _COUPLING_FIELDS:
            arr = getattr(self, name)
            if arr is not None:
                snap[name] = arr.copy()
        return snap

    def restore(self, snap: dict):
        self.f[...] = snap["f"]
        self.steps = snap["steps"]
        self.body_force_lattice = snap["body_force"].copy()
        for name in _COUPLING_FIELDS:
            if name in snap:
                getattr(self, name)[...] = snap[name]
        self._moments_step = -1

    def request_velocity_field(self) -> np.ndarray:
        """Fluid velocity [3, z, y, x] (lattice units, with the half-force correction), refreshed by every
        step from then on (the kernel writes it while colliding); couplings interpolate from it."""
        if self.velocity_field is None:
            self.velocity_field = np.zeros((3,) + self.solid.shape, self.dtype)
            self.density_field = np.ones(self.solid.shape, self.dtype)
            rho, u = self.moments()
            self.velocity_field[...] = u
            self.density_field[...] = rho
        return self.velocity_field

    @property
    def force_field_scale(self) -> float:
        """Factor from a lattice force density to the force field's units (the kernel normalises rho to 1)."""
        return 1.0 / self._density_lattice_factor()

    def request_force_field(self) -> np.ndarray:
        """Per-node force density [3, z, y, x] (lattice units) that couplings add into; zeroed after each step."""
        if self.force_field is None:
            self.force_field = np.zeros((3,) + self.solid.shape, self.dtype)
            self.force_applied = np.zeros_like(self.force_field)
        return self.force_field

    # ------------------------------------------------------------------------------------------
    def step(self, sim=None):
        """One LB step: bounce-back pre-pass, fused stream-collide, swap."""
        dst, src, term = self.links
        kernels.apply_bounce_back(self.f, dst, src, term)
        fb = self.body_force_lattice.astype(self.dtype)
        self.kernel(self.f, self.f_next, self.fluid_mask, self.dtype(self.omega_plus),
                    self.dtype(self.omega_minus), fb[0], fb[1], fb[2], self.force_field, self.density_field,
                    self.velocity_field)
        self.f, self.f_next = self.f_next, self.f
        if self.force_field is not None:
            # keep the force of this step for the velocity moments; the field (a stable array that
            # couplings hold on to) accumulates the next step's force from zero
            np.copyto(self.force_applied, self.force_field)
            self.force_field[...] = 0.0
        self.steps += 1

    def moments(self):
        """(rho, u) in lattice units, internal axes; computed on demand from the stored populations."""
        if self._moments_step != self.steps:
            fb = self.body_force_lattice
            kernels.fluid_moments(self.f, ~self.solid, fb[0], fb[1], fb[2], self.force_applied, self._rho,
                                  self._u)
            self._moments_step = self.steps
        return self._rho, self._u

    def mean_velocity_lattice(self) -> float:
        """Mean x-velocity over the fluid nodes (lattice units)."""
        rho, u = self.moments()
        return float(u[0].sum() / self.n_fluid)

    def max_speed_lattice(self) -> float:
        rho, u = self.moments()
        return float(np.sqrt((u * u).sum(axis=0)).max())

    def total_mass_lattice(self) -> float:
        rho, u = self.moments()
        return float(rho[~self.solid].sum())

    def check_stability(self, sim=None):
        """Stop with a clear message on NaN/Inf or a lattice Mach number above ``max_mach``."""
        speed = self.max_speed_lattice()
        mach = speed / math.sqrt(CS2)
        if not math.isfinite(mach):
            raise SimulationError(f"the flow blew up (NaN/Inf in the velocity) by step {self.steps}: "
                                  f"tau = {self.tau:.4f}; lower the driving or raise the viscosity")
        self.max_mach_seen = max(self.max_mach_seen, mach)
        if mach > self.config.max_mach:
            raise SimulationError(
                f"lattice Mach number {mach:.3f} > fluid.max_mach = {self.config.max_mach} at step "
                f"{self.steps} (|u| = {self.units.from_lattice(speed, 'velocity'):.4g} m/s): the flow is "
                "too fast for the lattice; lower the driving or units.time_step")

    # ------------------------------------------------------------------------------------------
    def scale_flow(self, factor: float):
        """Multiply the body force and the flow by ``factor``: the populations are stored as deviations
        from w_i, so density deviation, velocity and stress all scale with them. For Stokes flow (Re << 1)
        the result is the steady flow of the scaled force, so a re-warm-up after a force change is short."""
        self.body_force_lattice = self.body_force_lattice * factor
        self.f *= self.f.dtype.type(factor)

    def steady_state(self, tolerance: float):
        """A predicate for Simulation.run: true when the mean velocity has stopped changing.

        In mode 'mean_velocity' the body force is rescaled (Stokes flow: U is proportional to f) each
        time the flow is steady, until the mean velocity is within driving.tolerance of the target.
        """
        state = {"last": None}
        d = self.config.driving
        target = self.units.to_lattice(d.mean_velocity, "velocity") if d.mode == "mean_velocity" else None

        def predicate(sim) -> bool:
            self.check_stability()
            u = self.mean_velocity_lattice()
            last, state["last"] = state["last"], u
            if last is None:
                return False
            steady = abs(u - last) <= tolerance * max(abs(u), 1e-30)
            if not steady:
                return False
            if target is None:
                return True
            if abs(u / target - 1.0) <= d.tolerance:
                return True
            self.body_force_lattice = self.body_force_lattice * (target / u if u != 0 else 2.0)
            state["last"] = None
            return False

        return predicate

    # ------------------------------------------------------------------------------------------
    def operations(self):
        return [Operation("fluid", "fluid", self.step),
                Operation("fluid-stability", "fluid", self.check_stability,
                          interval=self.config.stability_check_interval,
                          phase=self.config.stability_check_interval - 1)]

    def observables(self):
        return {
            "mean_velocity": Observable(self.mean_velocity_lattice, "velocity", "mean x-velocity of the fluid"),
            "max_velocity": Observable(self.max_speed_lattice, "velocity", "largest fluid speed"),
            "fluid_mass": Observable(lambda: self.total_mass_lattice() * self._density_lattice_factor(), "mass",
                                     "total fluid mass"),
            "body_force": Observable(lambda: float(self.body_force_lattice[0] * self._density_lattice_factor()),
                                     "force_density", "x body force density"),
        }

    def fields(self):
        u_si = lambda: self.units.from_lattice(np.transpose(self.moments()[1], (3, 2, 1, 0)), "velocity")  # noqa
        rho_si = lambda: self.units.from_lattice(  # noqa: E731
            np.transpose(self.moments()[0], (2, 1, 0)) * self._density_lattice_factor(), "density")
        return {
            "velocity": Field(u_si, "m/s", "fluid velocity [nx, ny, nz, 3]"),
            "density": Field(rho_si, "kg/m^3", "fluid density [nx, ny, nz]"),
            "solid": Field(lambda: self.geometry.solid.copy(), "", "solid nodes (bool) [nx, ny, nz]"),
        }

    def derived(self):
        u_max = self.max_speed_lattice()
        nu_si = self.config.viscosity / self.config.density
        L = self.geometry.characteristic_length
        out = {
            "relaxation_time": self.tau,
            "relaxation_time_plus": 1.0 / self.omega_plus,
            "relaxation_time_minus": 1.0 / self.omega_minus,
            "max_lattice_mach": max(self.max_mach_seen, u_max / math.sqrt(CS2),
                                    self.max_wall_speed / math.sqrt(CS2)),
            "reynolds_number": self.units.from_lattice(u_max, "velocity") * L / nu_si,
            "reynolds_length": L,
            "grid_shape": np.array(self.geometry.shape),
            "grid_spacing": self.units.grid_spacing,
            "time_step": self.units.time_step,
            "fluid_nodes": self.n_fluid,
            "precision": self.config.precision,
            "body_force": float(self.body_force_lattice[0] * self._density_lattice_factor()
                                * self.units.from_lattice(1.0, "force_density")),
            "mean_velocity": self.units.from_lattice(self.mean_velocity_lattice(), "velocity"),
        }
        out.update(self.collision.describe())
        for k, v in self.geometry.description.items():
            if k != "geometry":
                out[k] = v
        out["geometry"] = self.geometry.description.get("geometry", "")
        return out


def make_lbm(config: LBMConfig, context) -> LatticeBoltzmannSolver:
    geometry = context.component("geometry")
    collision = context.component("collision")
    return LatticeBoltzmannSolver(config, geometry, collision, context.units,
                                  path=lambda f: context.path("flow_solver", f))
