"""Pre-run stability guard: every built component reports the numerical limits of its method.

A component may provide ``stability_limits()`` returning a list of ``Limit`` records; ``check_scene(sim)``
collects them from every built component of a ``Simulation`` (which builds the scene without running it).
``squeezelab check`` prints them, and ``squeezelab run`` refuses a scene with a failed limit (exit code
4) unless ``--force`` is given. core imports no physics package: the limits come from the components.

A limit compares a number of the method (``value``: omega dt, tau - 1/2, a Mach number ...) with its
threshold (``limit``; ``safe`` says which side is safe) and names the scene parameter a user would change
(``path``, its TOML path). ``severity`` is "error" (a failed limit refuses the run) or "warning" (WARN,
the run goes ahead: the estimate rests on a guess about the run, e.g. how hard two vertices are pressed).

The providers (derivations in their docstrings):

* flowsolvers/lbm.py: tau - 1/2, TRT tau- - 1/2, BGK tau; and from the expected steady flow (lubrication
  theory over the voxelised cross-sections): the grid Reynolds number u dx / nu, the lattice Mach number,
  the body force per step and the density variation along the channel;
* membranes/model.py: omega dt < 2 of each membrane's stiffest mode (largest eigenvalue of the assembled
  stiffness matrix at the reference shape) under the explicit velocity Verlet;
* plugins/coupling.py: zeta dt / m < min(1, 2 - (omega dt)^2 / 2) per membrane, and the friction of the
  vertices spread onto one lattice node against the node's fluid mass;
* plugins/wall.py, plugins/pair_contact.py: omega dt of the contact stiffness at the closest expected
  distance (warnings).

``squeezelab stability-map`` (plugins/stability_map.py) reruns the failure modes below as families of
runs, each point against the guard, and writes the map (CSV + PNG; README "Stability map"); its
``--quick`` form is a test (tests/system/test_stability_map.py: no unstable point passes the guard).

Measured when the limits were set (NUMBA_NUM_THREADS = 1; "blew up": NaN, a vertex faster than 0.5 dx per
step, or lattice Mach above fluid.max_mach within the run):

| case | set-up | stable | unstable | guard's limit |
|---|---|---|---|---|
| single spring | 2 vertices, leapfrog, linear spring | omega dt 1.9999 | 2.0001 (29 steps) | omega dt < 2 (exact) |
| damped spring | + friction on v(t - 1/2), zeta dt / m = a = 0.3, 0.5, 0.9 | omega dt 1.8440, 1.7323, 1.4837 | just above | sqrt(4 - 2a) = 1.8439, 1.7321, 1.4832 |
| membrane meshes | cell 2000 v, nucleus 1000 v, 200 v Table II; volume-, bending-dominated; no fluid | omega dt 1.9 | 2.1 (12-20 steps) | largest eigenvalue = the kernels' finite-difference one (rel. 1e-3) |
| cell alone, 500 v | scene with membrane_model + integrator only | omega dt 1.9, 1000 steps | 2.1 (26 steps) | omega dt < 2 |
| LB near tau = 1/2 | TRT channel 40 x 11 x 11, gap 4 nodes, from rest, 4e4 steps; Ma = estimated | tau 0.502 at Ma 0.03-0.05 (2e5 steps), 0.505 at 0.2, >= 0.51 at 0.3 | tau 0.5005 and 0.501 at every Ma >= 0.05; 0.502 at 0.1; 0.505 at 0.3 | tau - 1/2 >= 0.005 and u dx / nu < 40 (ran at <= 69, blew at >= 87) |
| LB near tau = 1/2, BGK | as above | 0.505 at 0.3 (2e5 steps) | 0.5005 at 0.1, 0.501 at 0.2, 0.502 at 0.3 | as above |
| LB accuracy | TRT channel at u dx / nu = 2 (same flow), Ma 0.02-0.3 | flow rate within 0.2 %; peak +0.5 / 2.6 / 6 % and density range 2.3 / 9 / 21 % at Ma 0.1 / 0.2 / 0.3 | - | Ma < 0.2 |
| LB high tau | TRT channel tau 5-50 | dp / (rho c_s^2) = 0.51 (estimated) | 1.1, 2.0 | density variation < 0.2 |
| LB high tau, no pressure drop | TRT slab tau 5-200 | g dt / c_s <= 0.11 | 0.16, 0.22 (49 steps) | g dt / c_s < 0.05 |
| LB high tau, BGK | slab and channel | tau 2: peak 26 % high; 5: 87 %; 10: 5x | tau 50 (g dt / c_s = 0.022) | BGK tau < 2 |
| LB high tau, TRT tau- | slab tau 200 (tau- - 1/2 = 9e-4) | low forcing | tau 1000 (2e-4): 12x off | tau- - 1/2 >= 0.001 |
| flow estimate | lubrication vs steady LB: slab, duct, channel (force / mean velocity) | within 0.6 %; channel +13 % / -3 % | - | - |
| friction, fluid side | capsule 200-1600 v in a periodic box, springs off, uniform flow; beta = zeta dt N_w / (rho dx^3) | delta4: 0.22 / 0.41-0.57 / 0.79-1.07 / 2.25 / 3.05 at tau 0.51 / 0.53 / 0.56 / 0.65 / 0.8; trilinear: 0.036 / 0.050 / 0.072 / 0.177 / 0.216 at 0.51 / 0.53 / 0.56 / 0.8 / 1.1 | 5-10 % above each (bisection) | delta4 min(12 (tau - 1/2), 2.5), trilinear min(0.025 + 0.5 (tau - 1/2), 0.15) |
| friction, study | study_squeeze, fluid_coupling.scale 10-100 (beta 0.16 per 10 x) | 10, 20, 30 x: whole passage | 40 x: nucleus volume drift at step 8679; 50 x: blew at ~600; 100 x: at 79 (also with 10 x the vertex mass: fluid side) | 10 x and 20 x pass, 30 x and up refused |
| wall contact | study passage; closest vertex-wall distance | 116 nm (scene), 15.9 nm (Eq. 26 values, 0.1 um cut-off) | - | expected closest 93 nm, 9.3 nm (pressing force 10 x driving pressure x area per vertex) |
| Morse contact | study passage; closest cell-nucleus pair | 0.93 um (eps 1e-15 J), 0.98 um (1e-14 J) | - | expected closest 0.51 um, 0.86 um |
| Morse hold (map) | study squeeze, 500-v cell, one passage | eps >= 1e-14 J (balance at 0.86 r_cut) | eps <= 1e-15 J (0.22 r_cut; held before the global-area force was halved): nucleus vertices out of the cell | balance distance >= 0.4 r_cut |
| odd-even mode (map) | study squeeze, 500-v cell, V1's force; slits of 5 and 7 nodes; friction reading u(t) | W3 (7 nodes) 7 x and 10 x; every point with the two-step mean (10 x, 20 x) | W2 (5 nodes) from 7 x (beta 0.11), W3 at 14-20 x: a node-to-node velocity mode (fluid.max_odd_even) | a warning for u(t) at beta > 0.05 in a slit of <= 7 nodes |
| wall hold (map) | as above, wall strength a | a >= 5e-24 (largest force / pressing 0.99) | a <= 1e-24 (0.20): a vertex in a wall | largest force / pressing force >= 0.5 |

Over the 180 scenes and variants above (99 ran, 81 blew up or failed) no unstable one passes the guard;
59 stable ones are refused, most of them the stable ends of the bisections (within 10 % of a blow-up)
and LB runs that ran but were inaccurate (BGK at high tau, Mach 0.2-0.3).
"""
from __future__ import annotations

import math

import attrs

SEVERITIES = ("error", "warning")


@attrs.frozen(kw_only=True)
class Limit:
    """One stability limit of a built component: ``value`` against ``limit``, ``ok`` whether it passes."""

    path: str
    """TOML path of the parameter to change, e.g. "units.time_step", "membrane_model.cell.stretching"."""
    value: float
    """The method's number for this scene (e.g. omega dt, tau - 1/2, the lattice Mach number)."""
    limit: float
    """The threshold (``safe`` says on which side the value must be)."""
    safe: str
    """The safe range in words, e.g. "omega dt < 2" or ">= 0.005"."""
    ok: bool
    message: str
    """One sentence: the parameter, its value, the safe range and a suggested change, SI units."""
    quantity: str = ""
    """Name of the dimensionless number, e.g. "omega dt", "lattice Mach number"."""
    severity: str = attrs.field(default="error", validator=attrs.validators.in_(SEVERITIES))
    component: str = ""
    """Which component reported it (filled in by check_scene when left empty)."""

    @property
    def status(self) -> str:
        """OK, WARN (a failed warning-level limit) or FAIL."""
        if self.ok:
            return "OK"
        return "WARN" if self.severity == "warning" else "FAIL"

    @property
    def fails(self) -> bool:
        return not self.ok and self.severity == "error"

    def as_dict(self) -> dict:
        d = attrs.asdict(self)
        d["status"] = self.status
        for k in ("value", "limit"):
            if not math.isfinite(d[k]):
                d[k] = str(d[k])
        return d


def upper_limit(path: str, value: float, limit: float, safe: str, message: str, **kw) -> Limit:
    """A limit that passes when ``value < limit`` (NaN fails)."""
    return Limit(path=path, value=float(value), limit=float(limit), safe=safe, ok=bool(value < limit),
                 message=message, **kw)


def check_scene(sim) -> list[Limit]:
    """The stability limits of every built component of ``sim`` (a core.simulation.Simulation), in the
    order the components were built, each labelled with its kind and name. Nothing is run."""
    out: list[Limit] = []
    chosen = getattr(sim.scene, "components", {})
    for kind, built in sim.components.items():
        comps = built if isinstance(built, list) else [built]
        names = chosen.get(kind, ())
        names = names if isinstance(names, tuple) else (names,)
        for i, comp in enumerate(comps):
            fn = getattr(comp, "stability_limits", None)
            if fn is None:
                continue
            label = f"{kind} {names[i]}" if i < len(names) else kind
            for lim in fn() or []:
                out.append(lim if lim.component else attrs.evolve(lim, component=label))
    return out


def failed(limits: list[Limit]) -> list[Limit]:
    """The error-level limits that do not pass."""
    return [lim for lim in limits if lim.fails]


def format_limits(limits: list[Limit]) -> str:
    """One line per limit: status, path, value against its safe range, then the message."""
    lines = []
    for lim in limits:
        lines.append(f"{lim.status:<4} {lim.path}: {lim.quantity or 'value'} = {lim.value:.4g} ({lim.safe})")
        if lim.status != "OK":
            lines.append(f"     {lim.message}")
    return "\n".join(lines)
