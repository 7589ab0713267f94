"""The scheduler: a Simulation owns the built components and runs their operations in a fixed order.

Components are built from the scene through the registry (a BuildContext builds each kind on demand,
so a scene builds only what it names and what those require). Each built component may offer
``operations()`` (what runs each step), ``observables()`` (scalars for the time series),
``fields()`` (grid fields for the output) and ``derived()`` (numbers for the output's attributes);
what each kind must offer is in core.protocols.

One time step is every due operation, in the order of ROLES below. ``run()`` repeats steps until a stop
condition (steps, simulated time, a predicate) holds; which steps make up a whole run (warm-up, passages,
rewinds) is the run protocol's, driven by core.runner.
"""
from __future__ import annotations

import time as _time
from typing import Callable

import attrs

from core.errors import SceneError, SimulationError
from core.protocols import check_component
from core.scene import Scene, table_of

ROLES = ("clear", "forces", "coupling", "fluid", "integration", "check", "damage", "reporter")
"""Order of the operations inside one time step (ESPResSo's order); within a role, the order the components
were built in (``squeezelab run --dry-run SCENE`` prints the whole list):

1. ``clear``       zero the vertex forces (each membrane model's ``zero-forces``)
2. ``forces``      membrane internal forces; contact forces (Morse, wall), added up
3. ``coupling``    interpolate fluid velocity at vertices, friction force on vertices, -F spread to fluid
4. ``fluid``       collide + stream with the force field (Guo forcing, bounce-back); the solver's blow-up check
5. ``integration`` move the vertices (Newton, Eq. 6 of the study)
6. ``check``       integrity checks of the new state (edges, volumes, vertex speed, the nucleus inside the cell):
                   a failure stops the run before anything is recorded from that state
7. ``damage``      areal strain -> porosity, every N steps
8. ``reporter``    record what was asked for (never changes state); the good state is kept here
"""


@attrs.frozen
class Operation:
    """One thing done every ``interval`` steps (at steps where (step - phase) % interval == 0)."""

    name: str
    role: str = attrs.field(validator=attrs.validators.in_(ROLES))
    action: Callable[["Simulation"], None]
    interval: int = attrs.field(default=1, validator=attrs.validators.ge(1))
    phase: int = 0

    def due(self, step: int) -> bool:
        return (step - self.phase) % self.interval == 0


@attrs.frozen
class Observable:
    """A scalar for the time series: ``value()`` in lattice units and its quantity (core.units)."""

    value: Callable[[], float]
    quantity: str
    doc: str = ""


@attrs.frozen
class Field:
    """A grid field for the output: ``value()`` in SI, shape [nx, ny, nz, ...], with its unit, and where its
    grid lies: ``origin`` (m) of node (0, 0, 0) and ``spacing`` (m) (written as /fluid's attributes and the
    XDMF sidecar's geometry)."""

    value: Callable
    unit: str
    doc: str = ""
    origin: tuple | None = None
    spacing: float | None = None


class BuildContext:
    """What a component factory sees: the scene, the units, and the other components by kind."""

    def __init__(self, scene: Scene, registry):
        self.scene = scene
        self.units = scene.units
        self.registry = registry
        self.built: dict[str, object] = {}
        self._building: list[str] = []
        self._current: dict[str, str] = {}

    def has(self, kind: str) -> bool:
        return kind in self.scene.components

    def component(self, kind: str):
        """The component of ``kind``, built on first request."""
        if kind in self.built:
            return self.built[kind]
        if kind not in self.scene.components:
            raise SceneError(f"components.{kind}", None, f"this scene needs a {kind}; name one in [components]")
        if kind in self._building:
            raise SceneError(f"components.{kind}", self.scene.components[kind],
                             "circular requirement: " + " -> ".join(self._building + [kind]))
        self._building.append(kind)
        try:
            chosen = self.scene.components[kind]
            if isinstance(chosen, tuple):
                built = []
                for name in chosen:
                    self._current[kind] = name
                    built.append(self._build(kind, name, self.scene.configs[kind][name]))
                self._current.pop(kind, None)
                self.built[kind] = built
            else:
                self.built[kind] = self._build(kind, chosen, self.scene.configs[kind])
        finally:
            self._building.pop()
        return self.built[kind]

    def _build(self, kind: str, name: str, config):
        """The component of (kind, name) from its factory, checked against its kind's protocol."""
        spec = self.registry.get(kind, name)
        component = spec.factory(config, self)
        check_component(kind, component, name, spec.provider)
        return component

    def path(self, kind: str, field: str | None = None) -> str:
        """TOML path of a kind's table (or one of its fields), for error messages; where the kind lists
        several components, the sub-table of the one being built."""
        t = table_of(kind)
        if kind in self._current:
            t = f"{t}.{self._current[kind]}"
        return f"{t}.{field}" if field else t


class Simulation:
    """Built components plus the ordered operations of a time step.

    Use ``Simulation.from_scene(scene)``; ``run()`` advances it.
    """

    def __init__(self, scene: Scene, registry):
        self.scene = scene
        self.units = scene.units
        self.registry = registry
        self.context = BuildContext(scene, registry)
        for kind in scene.components:
            self.context.component(kind)
        self.components = dict(self.context.built)
        """kind -> built component (a list where the scene lists several of a kind)."""
        self.step = 0
        self.wall_time = 0.0
        self.operations: list[Operation] = []
        self._listeners: dict[str, list[Callable]] = {}
        self.profile = False
        """When true, ``operation_time`` accumulates the wall time of each operation (``bench``)."""
        self.roles: tuple[str, ...] = ROLES
        """The roles of the run under way (``run``'s ``roles``; a warm-up runs the flow and the reporters only), for
        a reporter whose record means something only when the membranes move (the shear reporter's)."""
        self.operation_time: dict[str, float] = {}
        from core.threads import governor
        self.threads = governor()
        """core.threads.ThreadGovernor (None: a pool of one thread, or switched off): runs the kernels on the
        cores other processes leave free; the results do not depend on it (core.threads)."""
        for comp in self.all_components():
            for op in getattr(comp, "operations", lambda: [])():
                self.add_operation(op)

    @classmethod
    def from_scene(cls, scene: Scene, registry=None) -> "Simulation":
        from core.registry import default_registry
        return cls(scene, registry or default_registry())

    # ------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time in s."""
        return self.step * self.units.time_step

    def steps_for(self, seconds: float) -> int:
        """Number of time steps in ``seconds`` of simulated time (at least 1)."""
        return self.units.steps(seconds)

    def add_operation(self, op: Operation):
        self.operations.append(op)
        self.operations.sort(key=lambda o: ROLES.index(o.role))  # stable: insertion order within a role

    def describe(self) -> str:
        """The built components (kind, name, provider) and the ordered operations of one time step with their
        intervals: what ``squeezelab run --dry-run`` and ``run -v`` print."""
        lines = ["components:"]
        for kind, chosen in self.scene.components.items():
            for name in chosen if isinstance(chosen, tuple) else (chosen,):
                lines.append(f"  {kind:<15} {name:<20} [{self.registry.get(kind, name).provider}]")
        lines.append("one time step, in order (ROLES), dt = %.4g s:" % self.units.time_step)
        for i, op in enumerate(self.operations, 1):
            when = "every step" if op.interval == 1 else f"every {op.interval} steps" + (
                f" (steps {op.phase}, {op.phase + op.interval}, ...)" if op.phase else "")
            lines.append(f"  {i:>2}. {op.role:<12} {op.name:<28} {when}")
        return "\n".join(lines)

    def subscribe(self, event: str, callback: Callable):
        """Call ``callback(sim, **info)`` whenever a component calls ``notify(event, **info)``."""
        self._listeners.setdefault(event, []).append(callback)

    def notify(self, event: str, **info):
        """Tell the subscribers of ``event`` (e.g. "mark": a reporter reached a position worth a snapshot)."""
        for cb in self._listeners.get(event, []):
            cb(self, **info)

    def snapshot(self) -> dict:
        """The state of every component that has one (``snapshot()``/``restore()``), and the step."""
        return {"step": self.step,
                "components": {i: c.snapshot() for i, c in enumerate(self.all_components()) if hasattr(c, "snapshot")}}

    def restore(self, snap: dict):
        comps = self.all_components()
        for i, s in snap["components"].items():
            comps[i].restore(s)
        self.step = snap["step"]

    def keep_good_state(self, interval: int, keep: Callable | None = None):
        """Snapshot the state every ``interval`` steps, after that step's checks have passed (a reporter-role
        operation runs after every check). ``last_good`` is what a failed run falls back to. ``keep(sim)``, if
        given, is the operation instead: it sets ``last_good`` and what goes with it (core.runner keeps the
        run's position beside it, in one operation)."""
        self.last_good = self.snapshot()

        def keep_state(sim):
            sim.last_good = sim.snapshot()

        self.add_operation(Operation("keep-good-state", "reporter", keep or keep_state, interval=interval))

    def _named_components(self):
        """(kind, scene name, component) of every component, in the order of ``all_components``."""
        for kind, comp in self.components.items():
            many = comp if isinstance(comp, list) else [comp]
            names = self.scene.components.get(kind, ())
            names = list(names) if isinstance(names, tuple) else [names] * len(many)
            for j, c in enumerate(many):
                yield kind, (names[j] if j < len(names) else type(c).__name__), c

    def component_at(self, index: int) -> tuple[str, str, object]:
        """(kind, name, component) of ``all_components()[index]``, the numbering of ``snapshot``."""
        for i, named in enumerate(self._named_components()):
            if i == index:
                return named
        raise IndexError(index)

    def all_components(self) -> list:
        return [c for _, _, c in self._named_components()]

    def observables(self) -> dict[str, Observable]:
        out = {}
        for comp in self.all_components():
            out.update(getattr(comp, "observables", lambda: {})())
        return out

    def fields(self) -> dict[str, Field]:
        out = {}
        for comp in self.all_components():
            out.update(getattr(comp, "fields", lambda: {})())
        return out

    def derived(self) -> dict:
        out = {} if self.threads is None else self.threads.derived()
        for comp in self.all_components():
            out.update(getattr(comp, "derived", lambda: {})())
        return out

    # ------------------------------------------------------------------------------------------
    def run(self, steps: int | None = None, duration: float | None = None,
            until: Callable[["Simulation"], bool] | None = None, check_interval: int = 1,
            roles: tuple[str, ...] = ROLES, max_steps: int | None = None,
            on_progress: Callable[["Simulation", int, int | None], None] | None = None,
            after_step: Callable[["Simulation"], None] | None = None) -> int:
        """Advance the simulation; returns the number of steps taken.

        Stops at the first of: ``steps`` steps, ``duration`` seconds of simulated time, ``until(sim)``
        true (checked every ``check_interval`` steps). ``after_step(sim)`` runs at each step boundary the run
        goes on from (after the reporters and the stop check): where the runner flushes its checkpoints. ``roles`` restricts which operations run (the
        warm-up runs only ``fluid``). One step, in order::

            for op in operations (sorted by role: forces, coupling, fluid, integration, damage):
                if op.role in roles and op.due(step): op.action(sim)
            step += 1
            for op in reporters:
                if op.due(step): op.action(sim)

        Reporters run after the increment (as HOOMD's writers do), so what they record is labelled
        with the time of the state it belongs to, and the last step of a run gets recorded.
        """
        target = None
        if steps:
            target = int(steps)
        if duration:
            n = self.steps_for(duration)
            target = n if target is None else min(target, n)
        if max_steps is not None:
            target = max_steps if target is None else min(target, max_steps)
        if target is None and until is None:
            raise SceneError("run", None, "no stop condition: give steps, duration or a steadiness criterion")
        self.roles = tuple(roles)
        ops = [op for op in self.operations if op.role in roles and op.role != "reporter"]
        writers = [op for op in self.operations if op.role in roles and op.role == "reporter"]
        taken = 0
        governor = self.threads
        t0 = _time.perf_counter()
        if self.profile:       # the same loop, each operation timed (``bench``)
            clock, timing = _time.perf_counter, self.operation_time
            ops = [_timed(op, clock, timing) for op in ops]
            writers = [_timed(op, clock, timing) for op in writers]
        try:
            while target is None or taken < target:
                step = self.step
                for op in ops:
                    if op.due(step):
                        op.action(self)
                self.step += 1
                for op in writers:
                    if op.due(self.step):
                        op.action(self)
                taken += 1
                if governor is not None:
                    governor.poll()
                if on_progress is not None:
                    on_progress(self, taken, target)
                if until is not None and taken % check_interval == 0 and until(self):
                    break
                if after_step is not None:
                    after_step(self)
        finally:
            self.wall_time += _time.perf_counter() - t0
        return taken


def _timed(op: Operation, clock, timing: dict) -> Operation:
    """The operation with its action wrapped to add its wall time to ``timing[op.name]``."""
    def action(sim):
        t = clock()
        op.action(sim)
        timing[op.name] = timing.get(op.name, 0.0) + clock() - t
    return attrs.evolve(op, action=action)


__all__ = ["ROLES", "Operation", "Observable", "Field", "BuildContext", "Simulation", "SimulationError"]
