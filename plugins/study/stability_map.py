"""``squeezelab stability-map``: where the methods fail, measured by running them, against the guard.

Each *family* sweeps the parameters behind one of the guard's limits (core/stability.py) on the smallest
scene that shows the failure, runs every point for a fixed number of steps with the run-time checks on,
and records what happened next to what the guard predicted without running:

* ``lb``: LB relaxation time towards 1/2 (the time step at water's viscosity) against the lattice Mach
  number (the mean velocity of a driven channel with a constriction), fluid only;
* ``integrator``: the stiffest mode of a membrane against the explicit integrator (omega dt, from the
  time step at fixed moduli and vertex mass), with the stretching, bending or volume modulus dominant,
  the cell alone (no fluid) with a small random perturbation;
* ``friction``: the friction coupling's zeta dt N_w / (rho dx^3) (fluid side, fluid_coupling.scale)
  against the relaxation time, a capsule in shear;
* ``friction-exponential`` (not in ``--quick``): the same with the exponential friction exchange, up to
  10^4 x Eq. 19 (its effective beta saturates below 1);
* ``friction-mass``: zeta dt / m (membrane side, the vertex mass) on the same capsule;
* ``mesh-grid``: the membrane's mean edge length against the grid spacing (vertex count at dx = 1 um),
  the same capsule with no volume modulus: a mesh coarse against the grid lets the fluid through;
* ``contact-morse``, ``contact-wall`` (not in ``--quick``): the Morse depth epsilon and the wall
  strength a on the study's squeeze with a 500-vertex cell, one whole passage at a fixed body force;
* ``odd-even`` (not in ``--quick``): the friction scale against tau and the slit width (5 and 7 nodes) on
  the same squeeze at V1's body force, where a node-to-node velocity mode grows (fluid.max_odd_even), for
  the friction reading u(t) and the two-step mean.

Outcomes: ``stable`` (every step ran, every check passed), ``blew up`` (NaN/Inf, a vertex faster than the
membrane's max_vertex_speed, the lattice velocity beyond fluid.max_mach) or ``lost physics`` (a volume
drift beyond max_volume_drift, a vertex in a wall, the nucleus outside the cell, an edge stretched past
max_edge_stretch). The guard *passes* a point when none of its error-level limits fails; it *warns* when it
passes it with a warning on the family's own quantity (the odd-even family's slit limit, a warning because
the mode's onset depends on more than that number).

Output: ``DIR/stability_map.csv`` (one row per point) and ``DIR/stability_map.png`` (one panel per family:
the guard's number on x, the swept partner on y; colour = outcome, filled = passed by the guard, the
guard's threshold dashed; a warned point has a thin edge). The counts that matter are printed: unstable
points the guard passes without a warning (must be 0) and stable points it refuses.
"""
from __future__ import annotations

import copy
import csv
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import attrs
import numpy as np

from core import console
from core.errors import BLEW_UP, LOST_PHYSICS
from core.runner import INTERRUPTED_EXIT_CODES as INTERRUPTED  # a stopped run stops the sweep
from core.scene import set_path

from flowsolvers.lattice import lattice_viscosity
from plugins import SCENE_DIR as SCENES
OUTCOMES = ("stable", LOST_PHYSICS, BLEW_UP)
INTERRUPTED_OUTCOME = "interrupted"
COLOURS = {"stable": "tab:green", "lost physics": "tab:orange", "blew up": "tab:red", "invalid": "0.5"}


@attrs.frozen(kw_only=True)
class Point:
    """One run of the map: a whole scene (SI), how long to run it, where it sits on the family's y axis."""

    family: str
    label: str
    scene: dict
    steps: int = 0
    """Steps to run; 0: the scene's own protocol (a whole squeeze passage through ``Runner``)."""
    y: float = math.nan
    """The swept partner, when it is not a guard quantity (``Family.y``)."""
    perturb: float = 0.0
    """Random displacement of every vertex before the run, in grid spacings (seeded)."""


@attrs.frozen(kw_only=True)
class Family:
    name: str
    title: str
    x: str
    """The guard quantity plotted on x (a prefix of ``Limit.quantity``), or "edge/dx"."""
    y: str
    """The guard quantity on y, or the axis label of ``Point.y``."""
    y_from_guard: bool = False
    y_log: bool = True
    y_ticks: tuple = ()
    """(value, label) pairs for a categorical y axis."""
    points: list = attrs.field(factory=list)


def _scene(name: str) -> dict:
    return tomllib.loads((SCENES / f"{name}.toml").read_text())


def _with(scene: dict, changes: dict) -> dict:
    out = copy.deepcopy(scene)
    for path, value in changes.items():
        set_path(out, path, value)
    return out


# families ------------------------------------------------------------------------------------------

def _kinematic_viscosity(scene: dict) -> float:
    """nu = mu / rho (m^2/s) of a scene's fluid table, the solver's defaults where it gives none."""
    from flowsolvers.lbm import LBMConfig
    fluid, default = scene.get("fluid", {}), LBMConfig()
    return fluid.get("viscosity", default.viscosity) / fluid.get("density", default.density)


def _dt_for_tau(tau: float, scene: dict) -> float:
    """The time step at which the scene's fluid has the relaxation time ``tau`` on its grid."""
    from flowsolvers.lattice import time_step_for
    return time_step_for(tau - 0.5, _kinematic_viscosity(scene), scene["units"]["grid_spacing"])


def lb_family(quick: bool) -> Family:
    base = _with(_scene("channel"), {
        "geometry.length": 40e-6, "geometry.width": 11e-6, "geometry.depth": 11e-6,
        "geometry.constriction_length": 12e-6, "geometry.constriction_width": 4e-6,
        "fluid.driving": {"mode": "body_force"}, "run": None, "output": None})
    taus = (0.501, 0.505, 0.53) if quick else (0.5005, 0.501, 0.502, 0.505, 0.51, 0.53, 0.6)
    machs = (0.1, 0.3) if quick else (0.05, 0.1, 0.2, 0.3)
    # the guard's expected Mach is proportional to g dt at fixed viscosity: one probe build gives the factor
    probe_g, probe_dt = 1e8, 1e-8
    mach_per = _guard_value(_with(base, {"units.time_step": probe_dt, "fluid.driving.body_force": [probe_g, 0, 0]}),
                            "expected lattice Mach number") / (probe_g * probe_dt)
    depth = base["geometry"]["width"] / base["units"]["grid_spacing"]
    # long enough for the flow to develop: twice the viscous time (W/2)^2 / nu of the wide section
    steps = lambda tau: 4000 if quick else int(min(max(2 * (depth / 2) ** 2 / lattice_viscosity(tau), 4000), 200000))  # noqa: E731
    pts = [Point(family="lb", label=f"tau {tau:g}, Ma {ma:g}", steps=steps(tau),
                 scene=_with(base, {"units.time_step": _dt_for_tau(tau, base),
                                    "fluid.driving.body_force": [ma / (mach_per * _dt_for_tau(tau, base)), 0.0, 0.0]}))
           for tau in taus for ma in machs]
    return Family(name="lb", title="LB: relaxation time against the lattice Mach number (channel, fluid only)",
                  x="tau - 1/2", y="expected lattice Mach number", y_from_guard=True, points=pts)


def _membrane_alone(modulus: str) -> dict:
    """The study's cell, 500 vertices, alone with the explicit integrator; ``modulus`` is the stiff one."""
    cell = {"vertices": 500, "radius": 6e-6, "stretching": 1e-6, "local_area": 0.0, "global_area": 0.0,
            "bending": 1e-21, "volume": 0.0}
    cell.update({"stretching": {"stretching": 3.5e-3}, "bending": {"bending": 3e-16},
                 "volume": {"volume": 9e4, "local_area": 2e-4}}[modulus])
    return {"units": {"time_step": 1e-8},
            "components": {"membrane_model": "oif-neohookean", "integrator": "velocity-verlet"},
            "membrane_model": {"cell": cell, "max_edge_stretch": 1e9, "max_volume_drift": 1e9}}


def integrator_family(quick: bool) -> Family:
    mods = ("volume",) if quick else ("stretching", "bending", "volume")
    targets = (1.9, 2.1) if quick else (1.0, 1.6, 1.9, 1.98, 2.02, 2.1, 2.5)
    pts = []
    for i, mod in enumerate(mods):
        base = _membrane_alone(mod)
        w1 = _guard_value(base, "omega dt")                    # omega dt at 1e-8 s; it scales with dt
        for t in targets:
            pts.append(Point(family="integrator", label=f"{mod}, omega dt {t:g}", steps=1000, y=i, perturb=1e-4,
                             scene=_with(base, {"units.time_step": 1e-8 * t / w1})))
    return Family(name="integrator", title="explicit integrator: the membrane's stiffest mode (cell alone, 500 v)",
                  x="omega dt", y="dominant modulus", y_log=False, y_ticks=tuple(enumerate(mods)), points=pts)


def _capsule(tau: float, changes: dict) -> dict:
    """The shear validation capsule (500 v, a = 4 um) with the friction coupling and the explicit integrator,
    at lattice relaxation time ``tau`` (water)."""
    capsule = _scene("shear_capsule")
    base = _with(capsule, {
        "units.time_step": _dt_for_tau(tau, capsule), "components.fluid_coupling": "friction-ibm",
        "components.integrator": "velocity-verlet", "fluid_coupling.stencil": "delta4",
        "membrane_model.cell.volume": 9e4, "membrane_model.cell.bending": 3e-19,
        "membrane_model.max_volume_drift": 0.01, "run": None, "output": None})
    return _with(base, changes)


def friction_family(quick: bool) -> Family:
    """The fluid-side friction limit as it was measured: the friction reading u(t) (fluid_velocity =
    "current"); the full map adds the default two-step mean at tau 0.53 beside it."""
    taus = (0.53,) if quick else (0.51, 0.53, 0.56, 0.65, 0.8)
    scales = (3.0, 100.0) if quick else (1.0, 3.0, 10.0, 30.0, 100.0, 300.0)
    pts = [Point(family="friction", label=f"scale {s:g}, tau {tau:g}", steps=1500 if quick else 3000,
                 scene=_capsule(tau, {"fluid_coupling.scale": s, "fluid_coupling.fluid_velocity": "current"}))
           for tau in taus for s in scales]
    if not quick:
        pts += [Point(family="friction", label=f"scale {s:g}, tau 0.53, two-step", steps=3000,
                      scene=_capsule(0.53, {"fluid_coupling.scale": s}))
                for s in (10.0, 30.0, 100.0, 300.0)]
    return Family(name="friction", title="friction coupling, fluid side: zeta dt N_w / (rho dx^3) against tau "
                                         "(capsule in shear, 500 v)",
                  x="zeta dt N_w / (rho dx^3)", y="tau - 1/2", y_from_guard=True, points=pts)


def friction_exponential_family(quick: bool) -> Family:
    """The exponential friction exchange (fluid_coupling.exchange) on the same capsule, up to the no-slip
    limit: its effective zeta saturates at the reduced mass of vertex and fluid, so beta stays below
    m / (m + M) < 1 however large zeta is."""
    taus = (0.51, 0.53) if quick else (0.51, 0.53, 0.56, 0.8)
    scales = (100.0, 1e4) if quick else (10.0, 100.0, 1e3, 1e4)
    pts = [Point(family="friction-exponential", label=f"exponential, scale {s:g}, tau {tau:g}",
                 steps=1500 if quick else 3000,
                 scene=_capsule(tau, {"fluid_coupling.scale": s, "fluid_coupling.exchange": "exponential"}))
           for tau in taus for s in scales]
    return Family(name="friction-exponential",
                  title="exponential friction exchange, fluid side: effective beta against tau (capsule, 500 v)",
                  x="effective zeta dt N_w / (rho dx^3)", y="tau - 1/2", y_from_guard=True, points=pts)


def friction_mass_family(quick: bool) -> Family:
    masses = (1e-15, 1e-16) if quick else (1e-15, 3e-16, 2e-16, 1.5e-16, 1.35e-16, 1.2e-16, 1e-16, 7e-17)
    pts = [Point(family="friction-mass", label=f"vertex mass {m:g} kg", steps=1500 if quick else 3000, y=m,
                 scene=_capsule(0.8, {"fluid_coupling.scale": 1.0, "membrane_model.cell.vertex_mass": m}))
           for m in masses]
    return Family(name="friction-mass", title="friction coupling, membrane side: zeta dt / m (capsule, tau 0.8)",
                  x="zeta dt / m (cell)", y="vertex mass (kg)", points=pts)


def mesh_grid_family(quick: bool) -> Family:
    counts = (60, 500) if quick else (60, 100, 160, 250, 500, 1000, 2000, 4000, 8000)
    # zeta of Eq. 19 scales as 1/n (same friction per area); a fixed zeta (that of 500 vertices) does not
    zeta_500 = 2 * 9.32183325442699e-10
    pts = []
    for y, fixed in ((0, False), (1, True)):
        for n in counts:
            changes = {"membrane_model.cell.vertices": n, "fluid_coupling.scale": 2.0}
            if fixed:
                changes.update({"fluid_coupling.friction_coefficient": zeta_500, "fluid_coupling.scale": 1.0})
            pts.append(Point(family="mesh-grid", label=f"{n} vertices, {'fixed zeta' if fixed else 'Eq. 19'}",
                             steps=1500 if quick else 3000, y=y, scene=_capsule(0.8, changes)))
    return Family(name="mesh-grid", title="mesh spacing against grid spacing: mean edge length / dx "
                                          "(capsule in shear, dx 1 um, tau 0.8)",
                  x="edge/dx", y="friction", y_log=False, y_ticks=((0, "Eq. 19 (2 x)"), (1, "fixed zeta")),
                  points=pts)


def _squeeze_500() -> dict:
    """The study's squeeze with a 500-vertex cell, one passage at the scene's body force."""
    return _with(_scene("study_squeeze"), {"membrane_model.cell.vertices": 500, "protocol.target_velocity": 0.0,
                                           "output.mesh_interval": 0.0, "output.fields": False})


def morse_family(quick: bool) -> Family:
    base = _squeeze_500()
    pts = [Point(family="contact-morse", label=f"Morse epsilon {e:g} J", y=e,
                 scene=_with(base, {"contact.morse.epsilon": e})) for e in (1e-17, 1e-16, 3e-16, 1e-15, 1e-14, 1e-12)]
    return Family(name="contact-morse", title="cell-nucleus Morse depth (study squeeze, 500 v, one passage)",
                  x="closest expected distance / r_cut", y="Morse epsilon (J)", points=pts)


def wall_family(quick: bool) -> Family:
    base = _squeeze_500()
    pts = [Point(family="contact-wall", label=f"wall strength {a:g}", y=a,
                 scene=_with(base, {"contact.soft-sphere-wall.strength": a}))
           for a in (5e-27, 5e-26, 2e-25, 5e-25, 1e-24, 5e-24, 5e-22)]
    return Family(name="contact-wall", title="wall strength a of Eq. 26 (study squeeze, 500 v, one passage)",
                  x="largest wall force / expected pressing force", y="wall strength a (N m^2.2)", points=pts)


def odd_even_family(quick: bool) -> Family:
    """The period-2 mode in a few-node slit: the friction's beta against the fluid velocity it reads
    (fluid_coupling.fluid_velocity), the slit width and tau, the study's squeeze with a 500-vertex cell at
    V1's body force (the mode grew in V1 at 10 x Eq. 19 with u(t)). beta does not depend on the vertex
    count (zeta ~ sqrt(S) / n, N_w ~ n / S)."""
    base = _with(_squeeze_500(), {"fluid.driving.body_force": [0.6e8, 0.0, 0.0]})
    # below 7 x the 500-vertex cell loses its nucleus through the membrane at this force (3 and 5 x, every
    # width and tau: a failure of its own, outside this family), so the scales start at 7 x
    widths = {"W2": 0.4 * 12e-6, "W3": 0.5 * 12e-6}
    swept = (7.0, 10.0, 14.0, 20.0)
    rows = [("current", "W2", 0.53, swept), ("current", "W3", 0.53, swept),
            ("current", "W2", 0.56, swept), ("current", "W3", 0.56, swept),
            ("two-step", "W2", 0.53, (10.0, 20.0)), ("two-step", "W2", 0.56, (10.0, 20.0))]
    pts, ticks = [], []
    for y, (reading, wname, tau, scales) in enumerate(rows):
        tag = f"{'u(t)' if reading == 'current' else 'two-step'}, {wname}, tau {tau:g}"
        ticks.append((y, tag))
        for s in scales:
            pts.append(Point(family="odd-even", label=f"scale {s:g}, {tag}", y=y,
                             scene=_with(base, {"fluid_coupling.scale": s, "fluid_coupling.fluid_velocity": reading,
                                                "units.time_step": _dt_for_tau(tau, base),
                                                "geometry.constriction_width": widths[wname]})))
    return Family(name="odd-even", title="period-2 mode in the slit (W2 5 nodes, W3 7): friction against the "
                                         "velocity read, width and tau (study squeeze, 500 v, V1's force)",
                  x="zeta dt N_w / (rho dx^3)", y="fluid velocity read, slit, tau", y_log=False,
                  y_ticks=tuple(ticks), points=pts)


FAMILIES = {"lb": lb_family, "integrator": integrator_family, "friction": friction_family,
            "friction-exponential": friction_exponential_family,
            "friction-mass": friction_mass_family, "mesh-grid": mesh_grid_family, "contact-morse": morse_family,
            "contact-wall": wall_family, "odd-even": odd_even_family}
QUICK_FAMILIES = ("lb", "integrator", "friction", "friction-mass", "mesh-grid")


# running a point -------------------------------------------------------------------------------------

def _registry():
    from core.registry import default_registry
    return default_registry()


def _build(scene: dict):
    from core.scene import load_scene
    from core.simulation import Simulation
    reg = _registry()
    return Simulation(load_scene(scene, reg), reg)


def _match(limits, quantity: str):
    """The guard's limit whose quantity starts with ``quantity`` (the largest value if several)."""
    found = [lim for lim in limits if lim.quantity.startswith(quantity)]
    return max(found, key=lambda lim: lim.value) if found else None


def _guard_value(scene: dict, quantity: str) -> float:
    from core.stability import check_scene
    lim = _match(check_scene(_build(scene)), quantity)
    if lim is None:
        raise KeyError(f"the guard reports no {quantity!r} for this scene")
    return lim.value


def mean_edge_over_dx(sim) -> float:
    model = sim.components["membrane_model"]
    m = model.membranes[0]
    e = m.x[m.edges[:, 1]] - m.x[m.edges[:, 0]]
    return float(np.linalg.norm(e, axis=1).mean())       # lattice units: already in grid spacings


def run_point(p: Point, x: str, y: str | None) -> dict:
    """Build the point's scene, ask the guard, run it; the row of the map. A point with ``steps`` runs
    its Simulation that many steps; one without runs the scene's own protocol through ``Runner`` (the
    warm-up, the squeeze passage), whose output goes to a scratch file. The guard asks the very
    Simulation that is then run."""
    with tempfile.TemporaryDirectory() as scratch:
        return _run_point(p, x, y, Path(scratch) / "point.h5")


def _run_point(p: Point, x: str, y: str | None, scratch: Path) -> dict:
    from core.errors import SceneError, SimulationError
    from core.runner import Runner
    from core.scene import load_scene
    from core.simulation import Simulation
    from core.stability import check_scene, failed
    row = {"family": p.family, "label": p.label, "steps": p.steps, "x_quantity": x, "y_quantity": y or "",
           "x": math.nan, "x_limit": math.nan, "y": p.y, "y_limit": math.nan, "guard": "", "guard_fails": "",
           "guard_warns": "", "outcome": "", "message": "", "steps_run": 0, "wall_time_s": math.nan,
           "max_lattice_mach": math.nan}
    t0 = time.perf_counter()
    reg = _registry()
    runner = None
    try:
        scene = load_scene(p.scene, reg)
        if p.steps:
            sim = Simulation(scene, reg)
        else:
            runner = Runner(scene, reg, scratch, quiet=True)
            sim = runner.sim
    except SceneError as e:
        row.update(outcome="invalid", message=str(e))
        return row
    limits = check_scene(sim)
    bad = failed(limits)
    # a warning on the family's own quantity (the slit limit of the period-2 mode) flags the point too
    warned = any(lim.status == "WARN" and lim.quantity.startswith(x) for lim in limits)
    row["guard"] = "refuses" if bad else ("warns" if warned else "passes")
    row["guard_fails"] = ";".join(sorted({lim.path for lim in bad}))
    row["guard_warns"] = ";".join(sorted({lim.path for lim in limits if lim.status == "WARN"}))
    if x == "edge/dx":
        row["x"] = mean_edge_over_dx(sim)
    else:
        lim = _match(limits, x)
        if lim is not None:
            row.update(x=lim.value, x_limit=lim.limit)
    if y:
        lim = _match(limits, y)
        if lim is not None:
            row.update(y=lim.value, y_limit=lim.limit)
    with np.errstate(all="ignore"):
        try:
            if runner is not None:
                code = runner.execute()
                if code == 0:
                    row["outcome"] = "stable"
                elif code in INTERRUPTED:               # Ctrl-C / SIGTERM: the map stops (run_map)
                    row.update(outcome=INTERRUPTED_OUTCOME, message=f"interrupted (exit {code})")
                else:
                    import h5py
                    with h5py.File(scratch, "r") as h5:
                        msg = str(h5.attrs.get("failure", h5.attrs.get("message", "")))
                        outcome = str(h5.attrs.get("failure_outcome", LOST_PHYSICS))
                    row.update(outcome=outcome, message=msg)
                row["steps_run"] = int(sim.step)
            else:
                if p.perturb:
                    rng = np.random.default_rng(0)
                    for m in sim.components["membrane_model"].membranes:
                        m.x += p.perturb * rng.standard_normal(m.x.shape)
                row["steps_run"] = sim.run(steps=p.steps)
                row["outcome"] = "stable"
        except SimulationError as e:
            row.update(outcome=e.outcome, message=str(e), steps_run=sim.step)
    solver = sim.components.get("flow_solver")
    if runner is None and solver is not None and hasattr(solver, "max_mach_seen"):
        row["max_lattice_mach"] = solver.max_mach_seen          # what the run reached (checked every 100 steps)
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _task(args):
    return run_point(*args)


# the map ------------------------------------------------------------------------------------------

def run_map(families: dict[str, Family], jobs: int = 1, log=print) -> list[dict]:
    from core.pool import run_tasks
    tasks = [(p, f.x, f.y if f.y_from_guard else None) for f in families.values() for p in f.points]

    def report(r):
        log(f"[{r['family']}] {r['label']}: {r['outcome']}, guard {r['guard'] or '-'}"
            + (f" ({r['guard_fails']})" if r["guard_fails"] else "") + f", {r['wall_time_s']:.1f} s")

    return run_tasks(_task, tasks, jobs, on_result=report, stop=lambda r: r["outcome"] == INTERRUPTED_OUTCOME)


def counts(rows: list[dict]) -> dict:
    ran = [r for r in rows if r["outcome"] in OUTCOMES]
    unstable = [r for r in ran if r["outcome"] != "stable"]
    stable = [r for r in ran if r["outcome"] == "stable"]
    return {"points": len(ran), "unstable": len(unstable), "stable": len(stable),
            "unstable_passed": [r["label"] for r in unstable if r["guard"] == "passes"],
            "stable_refused": [r["label"] for r in stable if r["guard"] == "refuses"]}


CSV_KEYS = ("family", "label", "x_quantity", "x", "x_limit", "y_quantity", "y", "y_limit", "outcome", "guard",
            "guard_fails", "guard_warns", "steps", "steps_run", "max_lattice_mach", "wall_time_s", "message")


def write_csv(rows: list[dict], path: Path) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_KEYS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)
    return path


def write_png(rows: list[dict], families: dict[str, Family], path: Path) -> Path:
    from plugins.study.plot import _figure, _save
    fams = [f for f in families.values() if any(r["family"] == f.name for r in rows)]
    ncol = 2 if len(fams) > 1 else 1
    nrow = math.ceil(len(fams) / ncol)
    fig = _figure(figsize=(6 * ncol, 3.8 * nrow), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol)).ravel()
    for ax, fam in zip(axes, fams):
        rs = [r for r in rows if r["family"] == fam.name and r["outcome"] in COLOURS and math.isfinite(r["x"])]
        for outcome, colour in COLOURS.items():
            for guard, filled, edge in (("passes", True, 1.5), ("warns", True, 0.5), ("refuses", False, 1.5)):
                sel = [r for r in rs if r["outcome"] == outcome and r["guard"] == guard]
                if sel:
                    ax.scatter([r["x"] for r in sel], [r["y"] for r in sel], s=45, zorder=3,
                               facecolors=colour if filled else "none", edgecolors="k" if guard == "warns" else colour,
                               linewidths=edge,
                               label=f"{outcome}, guard {guard}")
        lim = sorted((r["y"], r["x_limit"]) for r in rs if math.isfinite(r["x_limit"]))
        if lim:
            ys, xs = zip(*lim)
            if len(set(xs)) == 1:
                ax.axvline(xs[0], color="k", ls="--", lw=1)
            else:
                ax.plot(xs, ys, "k--", lw=1)
        ylim = sorted({r["y_limit"] for r in rs if math.isfinite(r["y_limit"])})
        for v in ylim[:1]:
            ax.axhline(v, color="k", ls=":", lw=1)
        xs = [r["x"] for r in rs if r["x"] > 0]
        if xs and max(xs) / min(xs) > 20:
            ax.set_xscale("log")
        if fam.y_log and all(r["y"] > 0 for r in rs) and rs:
            ax.set_yscale("log")
        if fam.y_ticks:
            ax.set_yticks([v for v, _ in fam.y_ticks], [t for _, t in fam.y_ticks])
            ax.set_ylim(-0.6, len(fam.y_ticks) - 0.4)
        ax.set_xlabel("mean edge length / grid spacing" if fam.x == "edge/dx" else fam.x.rstrip(" ("))
        ax.set_ylabel(fam.y)
        ax.set_title(fam.title, fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6, loc="best")
    for ax in axes[len(fams):]:
        ax.axis("off")
    c = counts(rows)
    fig.suptitle(f"stability map: {c['points']} runs, {c['unstable']} unstable ({len(c['unstable_passed'])} passed "
                 f"by the guard), {c['stable']} stable ({len(c['stable_refused'])} refused)\nfilled: the guard "
                 f"passes it, open: the guard refuses it; dashed/dotted: the guard's threshold", fontsize=9)
    return _save(fig, path)


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="fewer points and steps, no squeeze passages "
                                                         f"(families {', '.join(QUICK_FAMILIES)})")
    p.add_argument("--families", default=None, help="comma-separated subset of: " + ", ".join(FAMILIES))
    p.add_argument("--jobs", type=int, default=1, help="points run in parallel on local processes")
    p.add_argument("-o", "--output", default="stability", help="output folder (default ./stability)")


def run(args) -> int:
    from core.cli import jobs_option, names_option
    jobs_option(args.jobs)
    names = names_option("--families", args.families, QUICK_FAMILIES if args.quick else FAMILIES, FAMILIES)
    from core.cli import output_folder
    out_dir = output_folder("-o", args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log = console.info
    families = {n: FAMILIES[n](args.quick) for n in names}
    try:
        rows = run_map(families, args.jobs, log)
    except KeyboardInterrupt:
        print("interrupted: no map written (the map is written once every point has run)", file=sys.stderr)
        return 130
    csv_path = write_csv(rows, out_dir / "stability_map.csv")
    png = write_png(rows, families, out_dir / "stability_map.png")
    c = counts(rows)
    print(json.dumps({k: v for k, v in c.items()}, indent=1))
    print(f"{c['points']} runs: {c['unstable']} unstable, {len(c['unstable_passed'])} of them passed by the guard; "
          f"{c['stable']} stable, {len(c['stable_refused'])} of them refused")
    print(f"wrote {csv_path}, {png} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 1 if c["unstable_passed"] else 0
