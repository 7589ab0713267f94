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

from core.errors import BLEW_UP, FieldError, SceneError, SimulationError
from core.scene import finite, in_range, one_of, positive, quantity
from core.simulation import Field, Observable, Operation
from core.stability import Limit
from flowsolvers import kernels
from flowsolvers.diagnostics import field_sums, odd_even_amplitude
from flowsolvers.lattice import CS2, lattice_viscosity, relaxation_time, time_step_for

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
    streaming: str = quantity(
        "aa", None, "'aa' (the in-place AA pattern: one population array, half the memory of 'two-array', the same "
                    "numbers bit for bit (tested, tests/unit/test_aa_streaming.py), 10-15 % faster in the study "
                    "case) or 'two-array' (pull from one array into a second)",
        check=one_of("two-array", "aa"))
    max_mach: float = quantity(0.35, None, "stop the run when |u|/c_s exceeds this (lattice Mach number)",
                               check=in_range(0.0, 1.0, lo_open=True), mid_run=True)
    stability_check_interval: int = quantity(100, None, "steps between two blow-up checks", check=positive)
    max_odd_even: float = quantity(
        1.0, None, "stop the run when the velocity's node-to-node zig-zag (a period-2 mode, which the couplings' "
                   "stencils cannot see) exceeds this times the fluid's rms speed and has grown over the last "
                   "odd_even_growth_checks checks; the study's channel flow stays at 0.010 (0.55 at the slit's "
                   "corners with the measure before 23 December 2026, which counted single extrema: "
                   "flowsolvers.diagnostics), the V1 passage's mode reached 12", check=positive, mid_run=True)
    odd_even_growth_checks: int = quantity(
        3, None, "checks (stability_check_interval apart) over which the zig-zag must have grown at each one "
                 "before max_odd_even stops the run: a decaying transient (a contact's impulsive start) is let "
                 "through", check=positive, mid_run=True)
    driving: DrivingConfig = attrs.field(factory=DrivingConfig, metadata={"doc": "driving of the flow"})


class LatticeBoltzmannSolver:
    """D3Q19 LBM with a swappable collision model; the fluid of every scene."""

    def __init__(self, config: LBMConfig, geometry, collision, units, path=lambda f: f"fluid.{f}"):
        self.config = config
        self._toml_path = path
        self.geometry = geometry
        self.collision = collision
        self.units = units
        self.dtype = DTYPES[config.precision]
        nu = config.viscosity / config.density
        self.tau = relaxation_time(units, nu)
        if self.tau <= 0.5 + 1e-4:
            raise SceneError(path("viscosity"), config.viscosity,
                             f"with {path('density')} = {config.density:g} kg/m^3 (kinematic viscosity {nu:.3g} "
                             f"m^2/s) gives the lattice relaxation time tau = {self.tau:.6f}, which must exceed 1/2: "
                             "raise units.time_step or lower units.grid_spacing (or check the viscosity and density, "
                             "SI: Pa s and kg/m^3)")
        self.omega_plus, self.omega_minus = collision.relaxation_rates(self.tau)
        if not (0.0 < self.omega_plus < 2.0):
            raise SceneError(path("viscosity"), config.viscosity,
                             f"gives omega+ = {self.omega_plus:.4f} outside the stable range (0, 2)")
        if not (0.0 < self.omega_minus < 2.0):      # set by the collision model's own parameters
            name = collision.describe().get("collision", type(collision).__name__)
            raise SceneError("collision", name, f"gives omega- = {self.omega_minus:.4f} (tau- = "
                             f"{1.0 / self.omega_minus if self.omega_minus else float('inf'):.4g}) at tau = "
                             f"{self.tau:.4g}, outside the stable range (0, 2): check the [collision] table")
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
        """The population storage: the two-array kernel's current array, or the AA array (``populations``
        gives the canonical populations in either case)."""
        self.parity = 0
        """AA pattern: 0 when ``f`` is canonical (after an even number of steps), 1 between."""
        if config.streaming == "aa":
            self.f_next = None
            self.kernel = kernels.InPlaceStreamCollide(config.precision, solid.shape)
        else:
            self.f_next = np.zeros(shape, self.dtype)
            self.kernel = kernels.StreamCollide(config.precision, solid.shape)
        self.rate_fields = None
        """Per-node relaxation rates (omega+, omega-) [2, z, y, x] where the viscosity varies in space (a
        cytoplasm, flowsolvers.inner_fluid); None: the scene's uniform viscosity everywhere."""
        self.force_field = None
        """Per-node force density the couplings add into for the next step (lattice units)."""
        self.force_applied = None
        """Force field of the last step (lattice units), for the moments' half-force correction where the
        kernel does not write the velocity (no coupling asked for it) and for a coupling that asks for it
        (``request_applied_force``); otherwise the moments are the kernel's own and it is not kept."""
        self._keep_applied = False
        self.velocity_field = None
        self.density_field = None
        self.steps = 0
        self.revision = 0
        """Changes whenever the flow does (every step, initialize, scale_flow, restore) and is never restored:
        a value cached under it belongs to this flow (``steps`` repeats after a rewind, and stays still while
        scale_flow changes the flow)."""
        self._fields_step = -1
        """The step whose moments the kernel wrote into velocity_field and density_field (-1: none, or
        the fields were set from the populations by initialize or scale_flow)."""
        self._moments_step = -1
        self._odd_even = None
        """(step, odd_even()) measured on the moments of that step; dropped when they are recomputed."""
        self._sums = None
        """(step, field_sums()) of the moments of that step, dropped alike: the mean velocity, largest speed and
        mass that a series sample and a check of one step read."""
        self._rho = np.ones(solid.shape)
        self._u = np.zeros((3,) + solid.shape)
        d = config.driving
        if d.mode == "body_force":
            self.body_force_lattice = np.asarray(units.to_lattice(np.asarray(d.body_force), "force_density")
                                                 / self.density_lattice, float)
        else:
            self.body_force_lattice = np.array([self._initial_force_guess(d.mean_velocity), 0.0, 0.0])
        self.max_mach_seen = 0.0
        self.max_odd_even_seen = 0.0
        """Largest odd-even ratio (node-to-node zig-zag / rms speed) met by check_stability."""
        self.odd_even_recent: list[float] = []
        """The zig-zags of the last odd_even_growth_checks + 1 checks (lattice units)."""

    # ------------------------------------------------------------------------------------------
    @property
    def density_lattice(self) -> float:
        """The fluid's density in lattice units (the populations are normalised to 1: this converts them)."""
        return self.units.to_lattice(self.config.density, "density")

    def _initial_force_guess(self, mean_velocity: float) -> float:
        """Plane-Poiseuille estimate f = 12 nu U / h^2 (lattice units), h the characteristic length."""
        u = self.units.to_lattice(mean_velocity, "velocity")
        h = self.geometry.characteristic_length / self.units.grid_spacing
        return 12.0 * self.nu_lattice * u / h**2

    @property
    def nu_lattice(self) -> float:
        """Lattice kinematic viscosity (tau - 1/2) c_s^2."""
        return lattice_viscosity(self.tau)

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
        self.parity = 0
        if self.force_applied is not None:
            self.force_applied[...] = 0.0     # an equilibrium set by hand: no step's force in its moments
        self._refresh_fields()

    def _refresh_fields(self):
        """The populations changed outside a step (initialize, scale_flow): the moments are read from them
        again, and the fields a coupling interpolates from are set to those moments at once (not only by the
        next step's kernel), so nothing reads the flow from before the change."""
        self._moments_step = -1
        self._fields_step = -1
        self.revision += 1
        if self.velocity_field is not None:
            rho, u = self.moments()
            self.velocity_field[...] = u
            self.density_field[...] = rho

    def populations(self) -> np.ndarray:
        """The post-collision populations f*_i - w_i [q, z, y, x] (lattice units) in slot i of each node,
        whatever the streaming pattern: the storage itself where it is canonical (do not write to it), else a
        gathered copy."""
        if self.parity == 0:
            return self.f
        out = np.empty_like(self.f)
        kernels.aa_canonical(self.f, out)
        return out

    @property
    def population_bytes(self) -> int:
        """Memory of the population arrays (bytes): 19 per node in one array (AA) or two."""
        return self.f.nbytes * (1 if self.f_next is None else 2)

    def snapshot(self) -> dict:
        """A copy of the solver's state (for keeping the last good state of a run, and checkpoints)."""
        f = self.populations()
        snap = {"f": f.copy() if f is self.f else f, "steps": self.steps, "body_force": self.body_force_lattice.copy(),
                "max_mach_seen": self.max_mach_seen, "max_odd_even_seen": self.max_odd_even_seen,
                "odd_even_recent": list(self.odd_even_recent),
                "fields_current": int(self._fields_step == self.steps)}
        for name in _COUPLING_FIELDS:
            arr = getattr(self, name)
            if arr is not None:
                snap[name] = arr.copy()
        return snap

    def restore(self, snap: dict):
        self.f[...] = snap["f"]
        self.parity = 0
        self.steps = snap["steps"]
        self.body_force_lattice = snap["body_force"].copy()
        # the largest Mach number is over the whole run: a rewind does not lower it, a resumed run gets it back
        self.max_mach_seen = max(self.max_mach_seen, snap.get("max_mach_seen", 0.0))
        self.max_odd_even_seen = max(self.max_odd_even_seen, snap.get("max_odd_even_seen", 0.0))
        self.odd_even_recent = list(snap.get("odd_even_recent", []))
        for name in _COUPLING_FIELDS:
            if name in snap and getattr(self, name) is not None:
                getattr(self, name)[...] = snap[name]
        # a snapshot of the code before fields_current holds the kernel's fields of its step (written every step)
        current = int(snap.get("fields_current", 1)) and "velocity_field" in snap and self.velocity_field is not None
        self._fields_step = self.steps if current else -1
        self._moments_step = -1
        self.revision += 1

    @property
    def density(self) -> float:
        """Fluid density (SI, kg/m^3)."""
        return self.config.density

    @property
    def viscosity(self) -> float:
        """Dynamic viscosity (SI, Pa s)."""
        return self.config.viscosity

    def request_velocity_field(self) -> np.ndarray:
        """Fluid velocity [3, z, y, x] (lattice units, with the half-force correction), refreshed by every
        step from then on (the kernel writes it while colliding); couplings interpolate from it."""
        if self.velocity_field is None:
            self.velocity_field = np.zeros((3,) + self.solid.shape, self.dtype)
            self.density_field = np.ones(self.solid.shape, self.dtype)
            rho, u = self.moments()
            self.velocity_field[...] = u
            self.density_field[...] = rho
            self._fields_step = self.steps
        return self.velocity_field

    @property
    def force_field_scale(self) -> float:
        """Factor from a lattice force density to the force field's units (the kernel normalises rho to 1)."""
        return 1.0 / self.density_lattice

    def rates_for_viscosity(self, viscosity: float, path: str) -> tuple[float, float]:
        """(omega+, omega-) of the collision model for a dynamic viscosity (SI) at the fluid's density;
        SceneError naming ``path`` where they leave the stable range."""
        tau = relaxation_time(self.units, viscosity / self.config.density)
        if tau <= 0.5 + 1e-4:
            low = self.config.viscosity * 1e-4 / (self.tau - 0.5)
            raise SceneError(path, viscosity, f"gives the lattice relaxation time tau = {tau:.6f}, which must "
                                              f"exceed 1/2 + 1e-4: above {low:.3g} Pa s at this time step and grid")
        wp, wm = self.collision.relaxation_rates(tau)
        if not (0.0 < wp < 2.0 and 0.0 < wm < 2.0):
            raise SceneError(path, viscosity, f"gives omega+ = {wp:.4g}, omega- = {wm:.4g} (tau = {tau:.4g}), "
                                              "outside the stable range (0, 2)")
        return wp, wm

    def request_rate_fields(self) -> np.ndarray:
        """Per-node relaxation rates [2, z, y, x] (omega+, omega-), set to the scene's uniform rates; from then on
        the stream-collide kernel reads them node by node (a viscosity that varies in space; the caller writes
        them before each step). Numbers equal the uniform kernel's to rounding where the fields are uniform
        (tests/unit/test_inner_fluid.py)."""
        if self.rate_fields is None:
            self.rate_fields = np.empty((2,) + self.solid.shape, self.dtype)
            self.rate_fields[0] = self.omega_plus
            self.rate_fields[1] = self.omega_minus
            shape = self.solid.shape
            if self.config.streaming == "aa":
                self.kernel = kernels.InPlaceStreamCollide(self.config.precision, shape, variable_rates=True)
            else:
                self.kernel = kernels.StreamCollide(self.config.precision, shape, variable_rates=True)
        return self.rate_fields

    def viscosity_field(self) -> np.ndarray:
        """Dynamic viscosity per node [z, y, x] (SI, Pa s): the scene's everywhere unless rate fields are set."""
        if self.rate_fields is None:
            return np.full(self.solid.shape, self.config.viscosity)
        nu = lattice_viscosity(1.0 / self.rate_fields[0].astype(np.float64))
        return self.units.from_lattice(nu, "kinematic_viscosity") * self.config.density

    def request_force_field(self) -> np.ndarray:
        """Per-node force density [3, z, y, x] (lattice units) that couplings add into; zeroed after each step."""
        if self.force_field is None:
            self.force_field = np.zeros((3,) + self.solid.shape, self.dtype)
        return self.force_field

    def request_applied_force(self) -> np.ndarray:
        """The force field of the last step [3, z, y, x] (lattice units), kept from then on (a copy per step)."""
        self.request_force_field()
        self._keep_applied = True
        if self.force_applied is None:
            self.force_applied = np.zeros_like(self.force_field)
        return self.force_applied

    # ------------------------------------------------------------------------------------------
    def step(self, sim=None):
        """One LB step: bounce-back pre-pass, fused stream-collide, swap (two-array) or parity flip (AA).

        AA at parity 1 holds f*_opp(i)(x) in slot i of the solid node s = x - c_i and the local step reads
        f_i(x) from slot opp(i) of x: the same links run with source and destination exchanged."""
        dst, src, term = self.links
        if self.parity:                       # only AA is ever at parity 1
            dst, src = src, dst
        kernels.apply_bounce_back(self.f, dst, src, term)
        fb = self.body_force_lattice.astype(self.dtype)
        rates = ((self.rate_fields[0], self.rate_fields[1]) if self.rate_fields is not None
                 else (self.dtype(self.omega_plus), self.dtype(self.omega_minus)))
        args = (self.fluid_mask, *rates, fb[0], fb[1], fb[2], self.force_field, self.density_field,
                self.velocity_field)
        if self.f_next is None:
            self.parity = self.kernel(self.f, self.parity, *args)
        else:
            self.kernel(self.f, self.f_next, *args)
            self.f, self.f_next = self.f_next, self.f
        if self.force_field is not None:
            # the field (a stable array that couplings hold on to) accumulates the next step's force from
            # zero; the force of this step is kept where a coupling asked for it, or where the moments need
            # it because the kernel does not write the velocity
            if self._keep_applied or self.velocity_field is None:
                if self.force_applied is None:
                    self.force_applied = np.zeros_like(self.force_field)
                np.copyto(self.force_applied, self.force_field)
            else:
                self.force_applied = None         # not this step's: the moments use the kernel's
            self.force_field[...] = 0.0
        self.steps += 1
        self.revision += 1
        if self.velocity_field is not None:
            self._fields_step = self.steps

    def moments(self):
        """(rho, u) in lattice units, internal axes, float64: the kernel's own of the last step where it wrote
        them (a coupling asked for the velocity field; the same values up to rounding, flowsolvers.kernels.
        fluid_moments), else computed from the stored populations. On demand, once per step."""
        if self._moments_step != self.steps:
            if self._fields_step == self.steps:
                np.copyto(self._rho, self.density_field)
                np.copyto(self._u, self.velocity_field)
            else:
                # no force of the last step here unless one is kept: this is the state before any coupled
                # step, or just after initialize or scale_flow, where the last step's force is not that of
                # these populations
                fb = self.body_force_lattice
                kernels.fluid_moments(self.f, ~self.solid, fb[0], fb[1], fb[2], self.force_applied, self._rho,
                                      self._u, self.parity)
            self._moments_step = self.steps
            self._odd_even = None
            self._sums = None
        return self._rho, self._u

    def _field_sums(self) -> tuple[float, float, float]:
        """(sum of u_x, largest |u|^2, fluid mass) of the moments now (flowsolvers.diagnostics.field_sums),
        once per step."""
        rho, u = self.moments()                # recomputing the moments drops the cached sums
        if self._sums is None or self._sums[0] != self.steps:
            n = self.solid.size
            self._sums = (self.steps, field_sums(rho.reshape(n), u.reshape(3, n), self.solid.reshape(n)))
        return self._sums[1]

    def mean_velocity_lattice(self) -> float:
        """Mean x-velocity over the fluid nodes (lattice units)."""
        return float(self._field_sums()[0] / self.n_fluid)

    def max_speed_lattice(self) -> float:
        """The largest |u| over the lattice (lattice units): the root of the largest |u|^2, the same number as the
        largest root (the root is monotonic and correctly rounded) without a root per node."""
        return math.sqrt(float(self._field_sums()[1]))

    def total_mass_lattice(self) -> float:
        return float(self._field_sums()[2])

    def odd_even(self) -> dict:
        """The node-to-node (period-2) velocity mode now (flowsolvers.diagnostics.odd_even_amplitude): its
        zig-zag and the fluid's rms speed (lattice units), their ratio, and where it is largest. Computed once
        per step (the check and a series sample of the same step share it)."""
        u = self.moments()[1]                  # recomputing the moments drops the cached measure
        if self._odd_even is not None and self._odd_even[0] == self.steps:
            return self._odd_even[1]
        zz, rms, c, a, k, j, i = odd_even_amplitude(u, self.solid)
        ratio = zz / rms if rms > 0 else 0.0
        g = self.geometry
        where = tuple(g.origin[d] + g.spacing * n for d, n in enumerate((i, j, k)))
        out = {"zigzag": zz, "rms": rms, "ratio": ratio, "component": "xyz"[c], "axis": "xyz"[a], "where": where}
        self._odd_even = (self.steps, out)
        return out

    def check_stability(self, sim=None):
        """Stop with a clear message on NaN/Inf, a lattice Mach number above ``max_mach``, or a node-to-node
        velocity mode above ``max_odd_even`` times the rms speed (``odd_even``). The step named is the run's
        (``sim.step``, the failed_at_step of the output), not the solver's count, which re-warm-ups add to."""
        step = sim.step if sim is not None else self.steps
        speed = self.max_speed_lattice()
        mach = speed / math.sqrt(CS2)
        if not math.isfinite(mach):
            raise SimulationError(f"the flow blew up (NaN/Inf in the velocity) by step {step}: "
                                  f"tau = {self.tau:.4f}; lower the driving or raise the viscosity", BLEW_UP)
        self.max_mach_seen = max(self.max_mach_seen, mach)
        if mach > self.config.max_mach:
            raise SimulationError(
                f"lattice Mach number {mach:.3f} > fluid.max_mach = {self.config.max_mach} at step "
                f"{step} (|u| = {self.units.from_lattice(speed, 'velocity'):.4g} m/s): the flow is "
                "too fast for the lattice; lower the driving or units.time_step", BLEW_UP)
        oe = self.odd_even()
        self.max_odd_even_seen = max(self.max_odd_even_seen, oe["ratio"])
        n = self.config.odd_even_growth_checks
        recent = (self.odd_even_recent + [oe["zigzag"]])[-(n + 1):]
        self.odd_even_recent = recent
        growing = len(recent) == n + 1 and all(b > a for a, b in zip(recent, recent[1:]))
        if oe["ratio"] > self.config.max_odd_even and growing:
            v = self.units.from_lattice
            x, y, z = (1e6 * w for w in oe["where"])
            raise SimulationError(
                f"a node-to-node (period-2) velocity mode at step {step}: u_{oe['component']} zig-zags by "
                f"{v(oe['zigzag'], 'velocity'):.3g} m/s from node to node along {oe['axis']} at ({x:.1f}, {y:.1f}, "
                f"{z:.1f}) um, {oe['ratio']:.3g} x the fluid's rms speed {v(oe['rms'], 'velocity'):.3g} m/s "
                f"({self._toml_path('max_odd_even')} = {self.config.max_odd_even:g}), growing over the last {n} "
                f"checks. A 4-point delta cannot see it, so the vertices stay calm while it grows. In a few-node "
                "slit a friction coupling that reads u(t) feeds it: read the two-step mean "
                "(fluid_coupling.fluid_velocity = 'two-step') or lower fluid_coupling.scale (`squeezelab check` "
                "gives its limit in a slit)", BLEW_UP)

    # ------------------------------------------------------------------------------------------
    @property
    def body_force(self) -> float:
        """The driving body force along x now (SI, N/m^3): the scene's, or where velocity targeting or the
        mean-velocity driving changed it, the force reached."""
        return float(self.body_force_lattice[0] * self.density_lattice
                     * self.units.from_lattice(1.0, "force_density"))

    def scale_flow(self, factor: float):
        """Multiply the body force and the flow by ``factor``: the populations are stored as deviations
        from w_i, so density deviation, velocity and stress all scale with them. For Stokes flow (Re << 1)
        the result is the steady flow of the scaled force, so a re-warm-up after a force change is short."""
        self.body_force_lattice = self.body_force_lattice * factor
        self.f *= self.f.dtype.type(factor)
        if self.force_applied is not None:    # the kept force of the last step: scaled with the flow it made
            self.force_applied *= self.force_applied.dtype.type(factor)
        self._refresh_fields()          # the moments (and what is measured on them) of this step changed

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

        predicate.state = state       # what a checkpoint keeps of a steadiness check in progress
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
            "odd_even_velocity": Observable(lambda: self.odd_even()["zigzag"], "velocity",
                                            "largest node-to-node zig-zag of the fluid velocity (a period-2 mode)"),
            "fluid_mass": Observable(lambda: self.total_mass_lattice() * self.density_lattice, "mass",
                                     "total fluid mass"),
            "body_force": Observable(lambda: float(self.body_force_lattice[0] * self.density_lattice),
                                     "force_density", "x body force density"),
        }

    def fields(self):
        u_si = lambda: self.units.from_lattice(np.transpose(self.moments()[1], (3, 2, 1, 0)), "velocity")  # noqa
        rho_si = lambda: self.units.from_lattice(  # noqa: E731
            np.transpose(self.moments()[0], (2, 1, 0)) * self.density_lattice, "density")
        grid = {"origin": tuple(np.asarray(self.geometry.origin, float)), "spacing": self.geometry.spacing}
        extra = {}
        if self.rate_fields is not None:
            extra["viscosity"] = Field(lambda: np.transpose(self.viscosity_field(), (2, 1, 0)), "Pa s",
                                       "dynamic viscosity [nx, ny, nz] (the buffer's, and inside the membranes "
                                       "their inner_viscosity)", **grid)
        return {
            "velocity": Field(u_si, "m/s", "fluid velocity [nx, ny, nz, 3]", **grid),
            "density": Field(rho_si, "kg/m^3", "fluid density [nx, ny, nz]", **grid),
            "solid": Field(lambda: self.geometry.solid.copy(), "", "solid nodes (bool) [nx, ny, nz]", **grid),
        } | extra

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
            "max_odd_even_ratio": max(self.max_odd_even_seen, self.odd_even()["ratio"]),
            "reynolds_length": L,
            "grid_shape": np.array(self.geometry.shape),
            "grid_spacing": self.units.grid_spacing,
            "time_step": self.units.time_step,
            "fluid_nodes": self.n_fluid,
            "precision": self.config.precision,
            "streaming": self.config.streaming,
            "population_memory": self.population_bytes,
            "body_force": self.body_force,
            "mean_velocity": self.units.from_lattice(self.mean_velocity_lattice(), "velocity"),
        }
        out.update(self.collision.describe())
        for k, v in self.geometry.description.items():
            if k != "geometry":
                out[k] = v
        out["geometry"] = self.geometry.description.get("geometry", "")
        return out

    def summary(self) -> list[str]:
        """What ``squeezelab run`` says of the fluid at the end (core.protocols.Component)."""
        d = self.derived()
        return [f"tau = {d['relaxation_time']:.4f}, mean velocity {d['mean_velocity']:.4g} m/s, "
                f"Re = {d['reynolds_number']:.3g}, max lattice Mach {d['max_lattice_mach']:.3g}"]


    # ------------------------------------------------------------------------------------------
    def expected_flow(self) -> dict:
        """Quick estimate of the steady flow from the driving and the geometry (lattice units): the peak
        speed (moving walls add their largest speed), where it is, and the pressure variation along the
        channel (``lubrication_estimate``)."""
        d = self.config.driving
        if d.mode == "body_force":
            est = lubrication_estimate(self.solid, body_force=float(self.body_force_lattice[0]), nu=self.nu_lattice)
        else:
            est = lubrication_estimate(self.solid, nu=self.nu_lattice, mean_velocity=abs(float(
                self.units.to_lattice(d.mean_velocity, "velocity"))))
        est["peak"] += self.max_wall_speed
        return est

    def expected_peak_velocity(self) -> tuple[float, str]:
        """(peak speed in lattice units, where) of ``expected_flow``."""
        est = self.expected_flow()
        return est["peak"], est["where"]

    def stability_limits(self) -> list[Limit]:
        """The LB method's limits, from the relaxation times and the expected steady flow
        (``expected_flow``); thresholds measured in core/stability.py:

        * ``units.time_step``: tau - 1/2 >= ``MIN_TAU_MARGIN``. The viscosity nu = (tau - 1/2)/3 is what
          damps the grid-scale modes; near 1/2 any flow blows up (a TRT channel at tau = 0.5005 and 0.501
          at an expected Mach number of 0.05, within 2e4 steps);
        * ``units.time_step``: with TRT, tau- - 1/2 = Lambda / (tau - 1/2) >= ``MIN_TAU_MINUS_MARGIN`` (at
          tau = 1000, tau- - 1/2 = 2e-4, a slab's flow came out 12 times too fast); with BGK, tau <
          ``MAX_BGK_TAU``: its bounce-back walls move with tau (the channel's peak speed 26 % high at tau = 2,
          87 % at 5; a slab blew up at 50);
        * ``fluid.driving``: the grid Reynolds number u_peak dx / nu < ``MAX_GRID_REYNOLDS``. This sets how
          close to 1/2 tau may come for a given flow, u dx / nu = 3 u_lattice / (tau - 1/2) (the channel
          blew up at 87 and above, TRT, and ran at 69 and below); it does not depend on the time step;
        * ``fluid.driving``: the lattice Mach number u_peak dt / (c_s dx) < ``MAX_EXPECTED_MACH``: the
          compressibility error grows as Ma^2 (at 0.2 the density varies by 9 % and the peak speed is 2.6 %
          off its low-Mach value at the same Reynolds number); the run-time check stops at fluid.max_mach;
        * ``fluid.driving``: the body force per step g dt / c_s < ``MAX_FORCE_PER_STEP`` (a TRT slab at
          tau = 50-200 blew up at 0.16 and ran at 0.11: at high viscosity a given speed needs a large force);
        * ``fluid.driving``: the density variation dp / (rho c_s^2) < ``MAX_DENSITY_VARIATION``, dp the
          pressure drop along the channel (the channel blew up at 1.1 and ran at 0.51)."""
        u = self.units
        dt, dx = u.time_step, u.grid_spacing
        nu_si = self.config.viscosity / self.config.density
        out = []

        def add(path, value, limit, quantity, text, fix, lower=False):
            ok = value >= limit if lower else value < limit
            rel = ("at least" if ok else "below") if lower else ("below" if ok else "above")
            out.append(Limit(path=path, value=float(value), limit=float(limit), quantity=quantity,
                             safe=f"{'>=' if lower else '<'} {limit:g}", ok=bool(ok),
                             message=f"{text}, {rel} {'the margin ' if lower else ''}{limit:g}: to be safe, {fix}"))

        tau_p, tau_m = 1.0 / self.omega_plus, 1.0 / self.omega_minus
        spec = f"viscosity {self.config.viscosity:.3g} Pa s, grid spacing {dx:.3g} m"
        dt_min = time_step_for(MIN_TAU_MARGIN, nu_si, dx)          # the time step of tau = 1/2 + margin
        add("units.time_step", tau_p - 0.5, MIN_TAU_MARGIN, "tau - 1/2",
            f"time step {dt:.3g} s gives the lattice relaxation time tau = {tau_p:.5g} ({spec}), tau - 1/2 = "
            f"{tau_p - 0.5:.3g}",
            f"keep units.time_step at or above {dt_min:.3g} s, lower units.grid_spacing or raise fluid.viscosity",
            lower=True)
        if self.omega_minus != self.omega_plus:
            add("units.time_step", tau_m - 0.5, MIN_TAU_MINUS_MARGIN, "tau- - 1/2",
                f"time step {dt:.3g} s gives the TRT relaxation time tau- = {tau_m:.5g} (tau = {tau_p:.4g}; {spec}), "
                f"tau- - 1/2 = {tau_m - 0.5:.3g}",
                "lower units.time_step or raise collision.magic_parameter (tau- - 1/2 = Lambda / (tau - 1/2))",
                lower=True)
        else:
            dt_max = time_step_for(MAX_BGK_TAU - 0.5, nu_si, dx)
            add("units.time_step", tau_p, MAX_BGK_TAU, "tau (BGK)",
                f"time step {dt:.3g} s gives the BGK relaxation time tau = {tau_p:.4g} ({spec}), whose bounce-back "
                "walls move with tau",
                f"keep units.time_step below {dt_max:.3g} s or use collision = 'trt'")
        est = self.expected_flow()
        peak = est["peak"]
        flow = f"the expected peak velocity {u.from_lattice(peak, 'velocity'):.3g} m/s ({est['where']})"
        re = peak / self.nu_lattice
        add(self._path("driving"), re, MAX_GRID_REYNOLDS, "grid Reynolds number u dx / nu",
            f"{flow} gives the grid Reynolds number u dx / nu = {re:.3g} ({spec}, tau = {tau_p:.4g})",
            (f"lower the driving {re / MAX_GRID_REYNOLDS:.2g}-fold, units.grid_spacing or raise fluid.viscosity"
             if re > MAX_GRID_REYNOLDS and math.isfinite(re) else "lower the driving, units.grid_spacing or raise "
             "fluid.viscosity" if math.isfinite(re) else "add walls or lower the driving"))
        mach = peak / math.sqrt(CS2)
        add(self._path("driving"), mach, MAX_EXPECTED_MACH, "expected lattice Mach number",
            f"{flow} is the lattice Mach number {mach:.3g} at time step {dt:.3g} s and grid spacing {dx:.3g} m",
            (f"lower the driving or units.time_step below {dt * MAX_EXPECTED_MACH / mach:.3g} s"
             if 0 < mach < math.inf else "add walls or lower the driving"))
        g = abs(est["body_force"])
        kick = g / math.sqrt(CS2)
        add(self._path("driving"), kick, MAX_FORCE_PER_STEP, "body force per step g dt / c_s",
            f"the driving accelerates the fluid by {u.from_lattice(g, 'velocity'):.3g} m/s per time step, "
            f"{kick:.3g} of the lattice sound speed (tau = {tau_p:.4g})",
            "lower the driving or units.time_step" + (f" below {dt * math.sqrt(MAX_FORCE_PER_STEP / kick):.3g} s "
                                                     "(it goes as dt^2)" if kick > 0 else ""))
        drho = est["pressure_range"] / CS2
        dp_si = u.from_lattice(est["pressure_range"] * self.density_lattice, "pressure")
        add(self._path("driving"), drho, MAX_DENSITY_VARIATION, "expected density variation dp / (rho c_s^2)",
            f"the expected pressure drop along the channel, {dp_si:.3g} Pa, makes the LB density vary by {drho:.3g} "
            f"of its mean (c_s = dx / (sqrt(3) dt) at time step {dt:.3g} s)",
            "lower the driving or units.time_step" + (f" below {dt * math.sqrt(MAX_DENSITY_VARIATION / drho):.3g} s "
                                                     "(it goes as dt^2)" if drho > 0 else ""))
        return out

    def _path(self, field: str) -> str:
        return self._toml_path(field)


MIN_TAU_MARGIN = 0.005
"""Smallest tau - 1/2 the guard accepts (calibrated: see core/stability.py)."""
MIN_TAU_MINUS_MARGIN = 0.001
"""Smallest TRT tau- - 1/2 the guard accepts (tau <= 188 at Lambda = 3/16; calibrated: core/stability.py)."""
MAX_BGK_TAU = 2.0
"""Largest BGK relaxation time the guard accepts (calibrated: core/stability.py)."""
MAX_FORCE_PER_STEP = 0.05
"""Largest velocity increment per step of the driving, g dt / c_s (calibrated: core/stability.py)."""
MAX_EXPECTED_MACH = 0.2
"""Largest lattice Mach number of the expected peak velocity the guard accepts (calibrated: see
core/stability.py). The run-time check (fluid.max_mach, 0.35) stops a run that gets faster than that."""
MAX_DENSITY_VARIATION = 0.2
"""Largest expected density variation dp / (rho c_s^2) the guard accepts (calibrated: see core/stability.py)."""
MAX_GRID_REYNOLDS = 40.0
"""Largest grid Reynolds number u_peak dx / nu of the expected flow the guard accepts (calibrated: see
core/stability.py)."""


def section_flow(fluid: np.ndarray) -> tuple[float, float]:
    """Unit Poiseuille flow through one cross-section: solves lap(phi) = -1 on the fluid nodes of the 2D
    mask ``fluid`` (periodic where there is no wall), with the walls halfway between a fluid and a solid
    node (a solid neighbour counts as -phi, the halfway bounce-back's image). Returns (sum of phi, max phi):
    with a driving acceleration g and viscosity nu, the flow rate is (g / nu) sum(phi) in nodes and the
    peak speed (g / nu) max(phi). A section without walls returns (inf, inf)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla
    fluid = np.asarray(fluid, bool)
    if fluid.all():
        return math.inf, math.inf
    a, b = fluid.shape
    n = int(fluid.sum())
    if n == 0:
        return 0.0, 0.0
    idx = -np.ones((a, b), np.int64)
    idx[fluid] = np.arange(n)
    I, J = np.nonzero(fluid)
    me = idx[I, J]
    rows, cols, vals = [me], [me], []
    diag = np.zeros(n)
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        nb = idx[(I + di) % a, (J + dj) % b]
        wall = nb < 0
        diag += np.where(wall, 2.0, 1.0)
        rows.append(me[~wall])
        cols.append(nb[~wall])
        vals.append(-np.ones(int((~wall).sum())))
    A = sp.csc_matrix((np.concatenate([diag] + vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    phi = sla.spsolve(A, np.ones(n))
    if not np.all(np.isfinite(phi)):      # a fluid region no wall touches: no steady flow
        return math.inf, math.inf
    return float(phi.sum()), float(phi.max())


def lubrication_estimate(solid: np.ndarray, body_force: float = 0.0, nu: float = 1.0,
                         mean_velocity: float | None = None) -> dict:
    """Steady x-flow (lattice units) through the voxel mask ``solid`` [z, y, x] (periodic in x) by
    lubrication theory: every cross-section carries the same flow rate Q as the Poiseuille flow of its own
    shape (``section_flow``), driven by the body force g plus the pressure gradient, whose integral over
    the periodic length vanishes: g - p'(x) = Q nu / q(x), q(x) the unit flow rate of section x, so
    g L = Q nu sum_x 1/q(x). With a target mean velocity U over the fluid nodes, Q = U n_fluid / L (and g
    follows). Exact for straight ducts and slabs; for a sudden constriction it leaves out the entrance
    losses (measured in core/stability.py).

    Returns {"peak": max_x Q phi_max(x) / q(x), "where": a few words, "pressure_range": max - min of p(x)
    (per unit density: the density varies by 3 x that, c_s^2 = 1/3), "body_force": g}."""
    nz, ny, nx = solid.shape
    cache: dict[bytes, tuple[float, float]] = {}
    q = np.empty(nx)
    pk = np.empty(nx)
    for i in range(nx):
        sec = ~solid[:, :, i]
        key = np.packbits(sec).tobytes()
        if key not in cache:
            cache[key] = section_flow(sec)
        q[i], pk[i] = cache[key]
    n_fluid = int((~solid).sum())
    if mean_velocity is None:
        if body_force == 0.0:
            return {"peak": 0.0, "where": "no driving", "pressure_range": 0.0, "body_force": 0.0}
        if not np.all(np.isfinite(q)):
            return {"peak": math.inf, "where": "a cross-section without walls: the flow accelerates without bound",
                    "pressure_range": 0.0, "body_force": body_force}
        g = abs(body_force)
        Q = g * nx / (nu * float(np.sum(1.0 / q)))
    else:
        Q = mean_velocity * n_fluid / nx
        if not np.all(np.isfinite(q)):     # plug flow through wall-less sections
            areas = np.array([float((~solid[:, :, i]).sum()) for i in range(nx)])
            return {"peak": float(Q / areas.min()), "where": "plug flow", "pressure_range": 0.0, "body_force": 0.0}
        g = Q * nu * float(np.sum(1.0 / q)) / nx
    ratio = pk / q
    i = int(np.argmax(ratio))
    p = np.cumsum(g - Q * nu / q)
    return {"peak": float(Q * ratio[i]), "pressure_range": float(p.max() - p.min()), "body_force": g,
            "where": f"Poiseuille estimate in the narrowest section, {int((~solid[:, :, i]).sum())} nodes"}


def stream_collide_types(dtype, coupled: bool, variable_rates: bool = False) -> tuple:
    """numba's types of the arguments ``step`` hands the stream-collide kernel (src, dst, fluid mask, the two
    rates, the body force, the force, density and velocity fields, the thread count, the copy tables):
    the fields are arrays once a coupling asked for them (``coupled``), else None. Shape-free: numba
    specialises on dtype, rank and layout only (tests/unit/test_compile_ahead_types.py holds it to ``step``'s
    call)."""
    from numba import typeof
    one = np.zeros((1, 1, 1), dtype)
    four = np.zeros((1, 1, 1, 1), dtype)
    rate = typeof(one) if variable_rates else typeof(dtype(1.0))
    field = (typeof(four), typeof(one), typeof(four)) if coupled else (typeof(None),) * 3
    return (typeof(four), typeof(four), typeof(one), rate, rate, *(typeof(dtype(0.0)),) * 3, *field,
            typeof(1), typeof(kernels.copy_tables("pull")))


def compile_kernel_ahead(config: LBMConfig, context) -> None:
    """Compile the stream-collide kernel a solver of this scene will call, from the scene alone: the grid from
    the geometry (numpy only, no kernel), the argument types from ``stream_collide_types`` (coupled when the
    scene has a fluid coupling), nothing run. For core/compile_ahead.py's helper, which does this while the
    run builds its scene (the bounce-back links, wall distances and containment come before the run's first
    step), so that the run loads the kernel instead of compiling it. Per-node rates where a membrane has an
    inner viscosity (flowsolvers.inner_fluid, which a fluid coupling builds). Both couplings ask for the
    force and the velocity field; a solver that calls other types compiles its own kernel as before."""
    from flowsolvers.inner_fluid import InnerFluid
    solid = context.component("geometry").solid
    shape = (solid.shape[2], solid.shape[1], solid.shape[0])     # the solver's [z, y, x]
    rates = (context.has("fluid_coupling") and context.has("membrane_model")      # the couplings build it
             and InnerFluid.wanted(context.scene.configs.get("membrane_model")))
    types = stream_collide_types(DTYPES[config.precision], context.has("fluid_coupling"), rates)
    for pattern in (("aa-shift", "aa-local") if config.streaming == "aa" else ("pull",)):
        kernels.StreamCollide(config.precision, shape, pattern=pattern,      # one kernel, if rolled
                              variable_rates=rates).kernel.compile(types)


def make_lbm(config: LBMConfig, context) -> LatticeBoltzmannSolver:
    geometry = context.component("geometry")
    collision = context.component("collision")
    return LatticeBoltzmannSolver(config, geometry, collision, context.units,
                                  path=lambda f: context.path("flow_solver", f))
