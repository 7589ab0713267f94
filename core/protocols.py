"""What each kind of component offers: the verbs the scheduler calls and the data other components read.

A component is any object a registered factory returns (``factory(config, context)``, core.registry); it
need not subclass anything of squeezelab. When a scene is built, each component is checked against the
protocol of its kind (``check_component``, called by core.simulation.BuildContext): a member it lacks is an
error naming the member, the kind and the provider, before anything runs. Components reach one another
through ``context.component(kind)`` and use only what that kind's protocol lists here.

Every kind may offer the optional verbs of ``Component``; the scheduler and the output call those it finds.
Lattice units inside (positions in grid spacings from the geometry's origin, time in steps), SI where a
member says so.
"""
from __future__ import annotations

import typing
from typing import Any, Callable, Protocol, Sequence

import numpy as np


class Component(Protocol):
    """The optional verbs of any component (none required; each is called where a component has it).

    * ``operations() -> list[core.simulation.Operation]``: what runs in the time step, by role.
    * ``observables() -> dict[str, Observable]``: scalars sampled into /series.
    * ``fields() -> dict[str, Field]``: grid fields written to /fluid.
    * ``derived() -> dict``: numbers and notes for the output's root attributes (``*_range``: a model ran
      outside its data; the run prints it).
    * ``summary() -> list[str]``: what ``squeezelab run`` says of the component's result at the end.
    * ``snapshot() -> tree`` / ``restore(tree)``: the state, for checkpoints, good states and rewinds.
    * ``meshes() -> dict`` / ``mesh_cell_data() -> dict``: membranes for /meshes and their per-triangle data.
    * ``datasets() -> dict[path, (array, unit, doc)]``: extra arrays (e.g. /loading/...).
    * ``stability_limits() -> list[core.stability.Limit]``: the pre-run guard's limits.
    * ``finish(sim)``: post-processing once the run is over (after the run protocol).
    """


class Geometry(Protocol):
    """kind ``geometry``: the solid nodes and walls of the lattice."""

    shape: tuple[int, int, int]
    """Nodes in x, y, z (walls included)."""
    solid: np.ndarray
    """[nx, ny, nz] bool."""
    wall_velocity: np.ndarray
    """[nx, ny, nz, 3] lattice velocity of moving walls (zeros for resting ones)."""
    origin: np.ndarray
    """SI position (m) of node (0, 0, 0)."""
    characteristic_length: float
    """SI length (m) the Reynolds number is built on."""
    walls: Sequence
    """The wall planes and polygons (flowsolvers.wall_distance), for the wall contact."""
    description: dict
    """Scalars for the output's attributes (``geometry`` = its name)."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (lattice units) of each point [n, 3] to the nearest wall, negative inside a wall."""


class Collision(Protocol):
    """kind ``collision``: the LB relaxation."""

    def relaxation_rates(self, tau: float) -> tuple[float, float]:
        """(omega+, omega-) for the relaxation time ``tau`` that the viscosity sets."""

    def describe(self) -> dict:
        """Scalars for the output's attributes (``collision`` = its name)."""


class FlowSolver(Protocol):
    """kind ``flow_solver``: the fluid, its forcing fields and its velocity. Optional: ``revision``, an integer
    that changes whenever the flow does and is never restored (the LB solver's), under which others may cache
    what they read from the flow (the friction coupling's membrane flux)."""

    units: Any
    """core.units.UnitSystem of the scene."""
    geometry: Geometry
    tau: float
    """Relaxation time (lattice units)."""
    density: float
    """Fluid density (SI, kg/m^3)."""
    viscosity: float
    """Dynamic viscosity (SI, Pa s)."""
    density_lattice: float
    """The fluid density in lattice units (converts the normalised populations' density)."""
    body_force_lattice: np.ndarray
    """[3] driving body force per unit (normalised) density, lattice units."""
    force_field_scale: float
    """Factor from a lattice force density to the units of the requested force field."""

    def request_force_field(self) -> np.ndarray:
        """The per-node force density [3, z, y, x] (lattice units) that couplings add into, applied and zeroed
        by each fluid step."""

    def request_velocity_field(self) -> np.ndarray:
        """The fluid velocity [3, z, y, x] (lattice units), refreshed by every fluid step from then on."""

    def steady_state(self, tolerance: float) -> Callable:
        """A stop check ``until(sim) -> bool``: the flow is steady to ``tolerance``."""

    body_force: float
    """The driving body force along x now (SI, N/m^3)."""

    def scale_flow(self, factor: float) -> None:
        """Multiply the driving force and the flow by ``factor`` (velocity targeting)."""


class Membrane(Protocol):
    """One membrane of a membrane model (lattice units)."""

    name: str
    """'cell' or 'nucleus' in the study's scenes."""
    x: np.ndarray
    """[n, 3] vertex positions."""
    v: np.ndarray
    """[n, 3] vertex velocities."""
    f: np.ndarray
    """[n, 3] vertex forces, zeroed at the start of each step and added to by every force operation."""
    mass: float
    """Vertex mass."""
    triangles: np.ndarray
    """[t, 3] vertex indices, counter-clockwise seen from outside."""
    edges: np.ndarray
    """[e, 2] vertex indices."""
    reference: Any
    """The relaxed shape (membranes.mesh.ReferenceGeometry: edge_length, triangle_area, area, volume, ...)."""
    vertex_mass: float
    """Vertex mass (SI, kg)."""
    radius: float
    """Radius of the relaxed shape (SI, m)."""
    shear_modulus: float
    """In-plane shear modulus of the network (SI, N/m; Eq. 12 of the study)."""


class MembraneModel(Protocol):
    """kind ``membrane_model``: the membranes and their internal forces."""

    membranes: Sequence[Membrane]
    origin: np.ndarray
    """SI position (m) of lattice position (0, 0, 0)."""

    def positions_si(self, m: Membrane) -> np.ndarray:
        """[n, 3] vertex positions of ``m`` in m."""

    def omega_dt(self, m: Membrane) -> float:
        """The explicit integrator's omega dt of the stiffest mode of ``m`` (the guard's limit)."""


class PoreMaximum(Protocol):
    """The pore state at the largest porosity so far (SI)."""

    porosity: float
    time: float
    pore_area_total: float
    """m^2."""
    pore_strain: float
    """Areal strain weighted by pore area."""
    membrane_strain: float
    """Mean areal strain of the membrane."""


class PoreModel(Protocol):
    """kind ``pore_model``: pores from the membrane's strain, their history and maximum."""

    membrane_name: str
    """The membrane (``Membrane.name``) the pores open in."""
    maximum: PoreMaximum | None
    """The state at the largest porosity so far (None before the first pore update)."""

    def history(self) -> dict[str, np.ndarray]:
        """Arrays (SI) over the pore updates: time, porosity, pore_area, pore_strain, membrane_strain."""


class LoadingModel(Component, Protocol):
    """kind ``loading_model``: drug uptake, computed in ``finish(sim)`` from the pore model."""

    def finish(self, sim) -> None: ...


class Integrator(Component, Protocol):
    """kind ``integrator``: moves the membranes (an ``operations()`` entry of role 'integration')."""

    def operations(self) -> list: ...


class FluidCoupling(Component, Protocol):
    """kind ``fluid_coupling``: exchanges forces between membranes and fluid (role 'coupling')."""

    def operations(self) -> list: ...


class Contact(Component, Protocol):
    """kind ``contact``: forces between membranes or with the walls (role 'forces')."""

    def operations(self) -> list: ...


class Reporter(Component, Protocol):
    """kind ``reporter``: observes (observables, derived, marks). It only reads the state: a reporter never
    steps, rewinds or rescales the simulation (that is a run protocol's)."""


class PassageReporter(Reporter, Protocol):
    """A reporter that follows a cell through a constriction (plugins/reporters/squeeze.py): what the squeeze-passage
    protocol reads."""

    interval: int
    """Steps between two of its samples (the passage's end is checked as often)."""

    def start_passage(self, sim) -> None:
        """Forget the crossings of a passage before (a new passage starts at the state now)."""

    def passed(self, margin: float = 0.0) -> bool:
        """The whole cell is past the constriction's end plus ``margin`` (lattice units)."""

    def average_velocity(self, reading: str = "transit") -> float:
        """Average cell velocity (m/s) in the passage so far; 0 until measured. ``reading``: "transit" (over
        the constriction) or "passage" (from the passage's start to the last sample)."""

    def where(self) -> str:
        """Where the cell is, in words with SI figures (for a message)."""


class RunProtocol(Component, Protocol):
    """kind ``protocol``: the stages of a whole run, in order (core.runner). ``fixed-run`` is the default.

    ``run(runner)`` runs them with the runner's verbs: ``runner.stage(label, steps=, duration=, until=,
    check_interval=, until_state=)`` (one stage of ``Simulation.run`` with progress, flushes and
    checkpoints), ``runner.warm_up(steady)``, ``runner.rewind(snapshot)``, ``runner.record(**attrs)``,
    ``runner.log(msg)``. A stage is named by its label; in a resumed run, the first stage run again must be
    the one the checkpoint was taken in (it goes on from its step), so ``run`` skips what ``position()``
    said was done. The components' ``finish`` runs after ``run`` returns."""

    phase: str
    """Where the run is: 'start' before the first stage, then the protocol's own names ('warm-up', 'main',
    ...); recorded in checkpoints."""

    def run(self, runner) -> dict | None:
        """Run the stages; returns attributes for the output's root (or None)."""

    def has_work(self) -> bool:
        """The scene asks for something to run (else ``squeezelab run`` refuses it)."""

    def plan(self) -> list[str]:
        """The stages in words, in order (``squeezelab run --dry-run``)."""

    def position(self):
        """Where the protocol stands (a tree: dicts, lists, arrays, scalars), for checkpoints."""

    def resume_at(self, position) -> None:
        """Go on from ``position`` (what ``position()`` gave when the checkpoint was taken)."""


PROTOCOLS: dict[str, type] = {
    "flow_solver": FlowSolver, "collision": Collision, "geometry": Geometry, "membrane_model": MembraneModel,
    "fluid_coupling": FluidCoupling, "contact": Contact, "integrator": Integrator, "pore_model": PoreModel,
    "loading_model": LoadingModel, "reporter": Reporter, "protocol": RunProtocol}
"""The protocol of each kind (core.registry.KINDS)."""

NESTED: dict[str, tuple[str, type]] = {"membrane_model": ("membranes", Membrane), "flow_solver": ("geometry", Geometry)}
"""Members whose items (or value) follow a protocol of their own."""


def required_members(protocol: type) -> list[str]:
    """The attributes and methods a protocol declares (its own and its bases', not ``Component``'s optional
    verbs), in declaration order."""
    names: list[str] = []
    for cls in reversed(protocol.__mro__):
        if cls in (object, Protocol, typing.Generic, Component) or not getattr(cls, "_is_protocol", False):
            continue
        for name in list(getattr(cls, "__annotations__", {})) + [k for k, v in vars(cls).items() if callable(v)]:
            if not name.startswith("_") and name not in names:
                names.append(name)
    return names


def missing_members(component, protocol: type) -> list[str]:
    return [name for name in required_members(protocol) if not hasattr(component, name)]


def check_component(kind: str, component, name: str, provider: str = "") -> None:
    """SceneError naming every member of ``kind``'s protocol that ``component`` (built for the scene's
    ``components.<kind> = name``) lacks; nested protocols (each membrane, the solver's geometry) too."""
    from core.errors import SceneError
    by = f" (provided by {provider})" if provider else ""
    state = [callable(getattr(component, m, None)) for m in ("snapshot", "restore")]
    if state[0] != state[1]:
        has, lacks = ("snapshot", "restore") if state[0] else ("restore", "snapshot")
        raise SceneError(f"components.{kind}", name,
                         f"the {kind} this builds{by}, a {type(component).__qualname__}, has {has}() but no "
                         f"{lacks}(): a component with a state offers both (a checkpoint, a resume and the "
                         "velocity targeting's rewind restore what snapshot() returned), or neither")
    protocol = PROTOCOLS.get(kind)
    if protocol is None:
        return
    missing = missing_members(component, protocol)
    if kind in NESTED and not missing:
        attr, inner = NESTED[kind]
        value = getattr(component, attr)
        many = isinstance(value, (list, tuple))
        for i, item in enumerate(value if many else [value]):
            missing += [f"{attr}[{i}].{m}" if many else f"{attr}.{m}" for m in missing_members(item, inner)]
    if missing:
        raise SceneError(f"components.{kind}", name,
                         f"the {kind} this builds{by}, a {type(component).__qualname__}, lacks " + ", ".join(missing)
                         + f": a {kind} offers " + ", ".join(required_members(protocol))
                         + f" (core.protocols.{protocol.__name__})")
