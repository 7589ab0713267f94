"""Fluid-membrane couplings: the study's friction IBM (Eq. 18-19) and a classical Peskin IBM."""
from __future__ import annotations

import math

import attrs
import numpy as np

from core.errors import SceneError
from core.scene import one_of, optional_positive, positive, quantity
from core.simulation import Observable, Operation
from core.threads import partitions
from core.stability import Limit, upper_limit
from flowsolvers.inner_fluid import InnerFluid
from plugins.couplings import kernels as K


@attrs.frozen(kw_only=True)
class FrictionConfig:
    """Friction coefficient zeta of Eq. 18, by Eq. 19 unless given."""

    friction_coefficient: float | None = quantity(None, "friction", "zeta (kg/s); default: Eq. 19",
                                                  check=optional_positive)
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
    fluid_velocity: str = quantity(
        "two-step", None, "the fluid velocity the friction reads: 'two-step', the mean (u(t) + u(t - dt)) / 2 of "
        "the last two steps, centred at t - dt/2 like the vertex's half-step velocity and blind to a mode that "
        "flips sign every step; 'current', u(t) as the study's platform reads it, which lets a node-to-node "
        "mode grow in a few-node slit (fluid.max_odd_even); 'after-force', u(t) + F(t) / (2 rho), the velocity the "
        "fluid has once the last step's force (coupling and body force) has acted in full: the state the "
        "exponential exchange's two-body step starts from (the half-force velocity u(t) shows half of it); "
        "measured: with the exponential exchange at 1000 x Eq. 19 the study case blew up 100 steps after the "
        "release (a node-to-node mode, 19 m/s), where the two-step mean ran through",
        check=one_of("two-step", "current", "after-force"))
    exchange: str = quantity(
        "explicit", None, "how one step's friction impulse is taken: 'explicit', zeta (u - v) dt (Eq. 18 stepped "
        "forward, the study's; limited by zeta dt / m and, on the fluid side, by zeta dt N_w / (rho dx^3)); "
        "'exponential', the exact one-step solution for the vertex (with the forces on it) and the fluid mass "
        "its stencil reads, coupled by Eq. 18 (kernels.exponential_friction). In that model it never overshoots, "
        "and as zeta grows vertex and fluid reach their common velocity within each step and share the "
        "vertex's forces by their masses; in the LB the fluid's velocity read lags by half a step or more, "
        "so some slip remains (docs/validation.md, 'A membrane that does not leak')",
        check=one_of("explicit", "exponential"))
    stencil: str = quantity("trilinear", None,
                            "'trilinear' (the study's linear interpolation, 2 nodes per axis) or 'delta4' "
                            "(Peskin's 4-point delta, smoother: see docs/validation.md)",
                            check=one_of("trilinear", "delta4"))
    near_walls: str = quantity(
        "full", None, "a stencil that reaches solid nodes: 'full' (the default; the study does not say how its "
        "stencil met the walls) reads the velocity 0 there and loses the force spread onto them to the wall; "
        "'fluid-only' drops those nodes and renormalises the "
        "weights on the fluid nodes to sum to 1, so the vertex reads a mean of the fluid next to it and the "
        "fluid gets the whole reaction of its friction (docs/validation.md, 'The stencil next to a wall')",
        check=one_of("full", "fluid-only"))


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
        mu = self.solver.viscosity
        zeta_si = cfg.scale * (cfg.friction_coefficient or friction_coefficient(cfg, cell.n, area_si, mu))
        self.zeta_si = zeta_si
        self.zeta = units.to_lattice(zeta_si, "friction")
        self.exponential = cfg.exchange == "exponential"
        for m in self.model.membranes if not self.exponential else ():
            # at zeta dt / m >= 2 the explicit friction update v <- (1 - zeta dt / m) v grows without bound
            # whatever the rest of the scene; the guard (stability_limits) refuses 0.6 and above, where the
            # membrane loses its volume, but --force may run up to 2
            if self.zeta / m.mass >= 2.0:
                raise SceneError(context.path("fluid_coupling", "friction_coefficient"), zeta_si,
                                 f"gives zeta dt / m = {self.zeta / m.mass:.3g} for the {m.name}; the explicit "
                                 "friction update is unstable at 2 and above and the guard asks for less than 0.6: "
                                 "raise vertex_mass or lower units.time_step")
        self.u_field = self.solver.request_velocity_field()
        self.two_step = cfg.fluid_velocity == "two-step"
        self.after_force = cfg.fluid_velocity == "after-force"
        self._u_previous = None
        """u(t - dt) for the two-step mean (None until the first exchange)."""
        self.u = np.empty_like(self.u_field) if self.two_step or self.after_force else self.u_field
        """The fluid velocity the friction reads (see FrictionConfig.fluid_velocity)."""
        if self.after_force:
            self.solver.request_applied_force()
        self.field = self.solver.request_force_field()
        self.scale = self.solver.force_field_scale
        self.stencil = cfg.stencil
        self.delta4 = cfg.stencil == "delta4"
        self.fluid = (np.ascontiguousarray(self.solver.fluid_mask, dtype=np.float64).reshape(-1)
                      if cfg.near_walls == "fluid-only" else None)
        """The flat fluid mask the kernels renormalise the stencils over (None: the full stencil)."""
        self.exchange_coefficients = {m.name: np.column_stack([np.full(m.n, self.zeta), np.zeros(m.n)])
                                      for m in self.model.membranes}
        """Per vertex (zeta_i, g_i), what the kernels take (kernels module docstring): (zeta, 0) for the explicit
        exchange; the exponential exchange's, refreshed every step (kernels.exponential_friction)."""
        self._weight_sum = (np.zeros(self.field.shape[1:], dtype=np.float64) if self.exponential else None)
        self._buffers = None
        self._flux_cache = None
        self.cfg = cfg
        self.path = context.path("fluid_coupling")
        self.units = units
        self.inner_fluid = InnerFluid.build(self.solver, self.model, context)
        """The membranes' inner viscosities (None: the buffer everywhere, the study's)."""

    def effective_friction(self):
        """The exponential exchange's per-vertex coefficients (kernels.exponential_friction)."""
        s = self._weight_sum
        s[...] = 0.0
        for m in self.model.membranes:
            K.spread_stencil_weights(s, m.x, self.delta4, self.fluid)
        rho = self.solver.density_lattice
        for m in self.model.membranes:
            K.exponential_friction(s, m.x, self.delta4, self.zeta, m.mass, rho, self.exchange_coefficients[m.name],
                                   self.fluid)

    def exchange(self, sim=None):
        if self.two_step:
            if self._u_previous is None:
                self._u_previous = self.u_field.copy()
            K.two_step_mean(self.u_field, self._u_previous, self.u)
        elif self.after_force:
            fb = self.solver.body_force_lattice
            K.after_force_velocity(self.u_field, self.solver.force_applied, self.solver.density_field,
                                   self.solver.fluid_mask, fb[0], fb[1], fb[2], self.u)
        if self.exponential:
            self.effective_friction()
        zv = self.exchange_coefficients
        if self.stencil == "trilinear":
            for m in self.model.membranes:
                K.friction_trilinear(self.u, m.x, m.v, zv[m.name], m.f, self.field, self.scale, self.fluid)
            return
        threads = partitions()          # the pool, not the threads running now: results never depend on those
        if threads == 1 and self.field.dtype == np.float64:
            for m in self.model.membranes:
                K.friction_delta4(self.u, m.x, m.v, zv[m.name], m.f, self.field, self.scale, self.fluid)
            return
        # the spreading goes into float64 buffers even for a float32 field: the scattered float32 stores
        # cost more than one pass that adds the buffers into the field (the study's case, float32, kernel
        # alone: 0.47 -> 0.37 ms per step on two threads)
        if self._buffers is None or self._buffers.shape[0] != threads:
            self._buffers = np.zeros((threads, 3, self.field[0].size), dtype=np.float64)
        ms = self.model.membranes
        if len(ms) == 2:                 # cell and nucleus: one pass, the buffers cleared and summed once
            a, b = ms
            K.friction_delta4_parallel_pair(self.u, a.x, a.v, a.f, zv[a.name], b.x, b.v, b.f, zv[b.name], self.field,
                                            self.scale, self._buffers, self.fluid)
            return
        for m in ms:
            K.friction_delta4_parallel(self.u, m.x, m.v, zv[m.name], m.f, self.field, self.scale, self._buffers,
                                       self.fluid)

    def operations(self):
        return [Operation("friction-coupling", "coupling", self.exchange)] + _inner_operations(self.inner_fluid)

    # the membrane as a barrier -------------------------------------------------------------------
    def membrane_flux(self, membrane) -> tuple[float, float]:
        """(net, through) volume flux of fluid across ``membrane`` now (lattice units, kernels.membrane_flux):
        the slip u - v, u the fluid velocity interpolated with the coupling's stencil, through the membrane's
        area vectors. A membrane the fluid cannot cross has both 0; with the volume term holding the volume,
        net stays near 0 while through measures the fluid that passes in at one side and out at the other."""
        uv = np.empty_like(membrane.x)
        if self.delta4 and self.fluid is None:       # the friction pass's read by rows (3 x faster, half the compile)
            K.interpolate_delta4_rows(self.u_field, membrane.x, uv)
        else:
            K.interpolate(self.u_field, membrane.x, self.delta4, uv, self.fluid)
        return K.membrane_flux(uv, membrane.v, membrane.x, membrane.triangles)

    def _cell_flux(self) -> tuple[float, float]:
        """membrane_flux of the cell, computed once per state for the two observables that read it: the state is
        the flow solver's ``revision`` (every fluid step, rewind or rescaled flow) and the cell's first vertex (its
        position and velocity), what the flux reads. Before, the key had no fluid in it (the exchange count
        stood for it), so through a warm-up (fluid steps, no exchange, the cell still) both read the first sample's
        flux; a solver without ``revision`` is read every time."""
        cell = self.model.membranes[0]
        revision = getattr(self.solver, "revision", None)
        if revision is None:
            return self.membrane_flux(cell)
        key = (revision, cell.x[0, 0], cell.v[0, 0])
        if self._flux_cache is None or self._flux_cache[0] != key:
            self._flux_cache = (key, self.membrane_flux(cell))
        return self._flux_cache[1]

    def observables(self):
        cell = self.model.membranes[0]
        return {
            "membrane_leak_rate": Observable(lambda: self._cell_flux()[0], "volume_rate",
                                             f"net volume flux of fluid out of the {cell.name} through its "
                                             "membrane: the slip u - v integrated over the surface (> 0: out)"),
            "membrane_through_flow": Observable(lambda: self._cell_flux()[1], "volume_rate",
                                                f"fluid crossing the {cell.name}'s membrane in each direction: "
                                                "half the integral of |(u - v) . n| over the surface"),
        }

    def snapshot(self) -> dict:
        return {"u_previous": None if self._u_previous is None else self._u_previous.copy()}

    def restore(self, snap: dict):
        prev = snap.get("u_previous")
        self._u_previous = None if prev is None else np.array(prev, dtype=self.u_field.dtype)
        if self.inner_fluid is not None:
            self.inner_fluid.update()      # the restored membranes' rates (the membranes are restored first)

    # stability ---------------------------------------------------------------------------------
    def vertices_per_node(self) -> float:
        """Estimated largest sum over vertices of their stencil weights on one lattice node, N_w.

        A membrane with n vertices on the area S has sigma = n / S vertices per dx^2; spread with a kernel
        phi (the 1D stencil), the vertices' weights on a node at distance d from the membrane add up to
        sigma phi(d) (the kernel integrates to 1 over the plane), at most sigma phi(0): phi(0) = 1/2 for
        Peskin's 4-point delta, 1 for trilinear. The densest membrane counts (for the study's nucleus,
        sigma = 8.8 per um^2: N_w = 4.4; the node sum of its initial mesh is 4.9). A second membrane within
        the stencil's reach adds to it (the cell 1 um from the nucleus: phi(1) = 1/4 of its sigma); the
        guard's threshold lies below the measured ones by more than that (core/stability.py). With
        near_walls = 'fluid-only' the renormalised weights on the first fluid node next to a wall are larger
        (FLUID_ONLY_GAIN, taken where two walls meet), and N_w with them."""
        peak = DELTA_PEAK[self.stencil] * (FLUID_ONLY_GAIN[self.stencil] if self.fluid is not None else 1.0)
        return float(max(m.n / m.reference.area for m in self.model.membranes)) * peak

    def guard_friction(self, mass: float, nw: float, density: float) -> float:
        """The friction coefficient per step the guard reads (lattice units): zeta for the explicit exchange;
        for the exponential one, its effective zeta (kernels.two_body_exchange) on a node with the
        estimated N_w = ``vertices_per_node`` vertices, M = rho dx^3 / N_w. ``stability_limits`` holds it
        against the vertex-side limit and, on the fluid side, against the range where the exponential exchange
        was measured (docs/validation.md, "A membrane that does not leak")."""
        if not self.exponential:
            return self.zeta
        return K.two_body_exchange(self.zeta, mass, density / nw)[0]

    A_MAX = 0.6
    """Largest zeta dt / m the guard accepts (measured, see ``stability_limits``)."""

    def stability_limits(self) -> list[Limit]:
        """The explicit friction coupling's limits.

        * Vertex side, per membrane: a = zeta dt / m. The leapfrog with F = -K x - zeta v (v the stored
          half-step velocity) has the amplification matrix [[1 - w^2, 1 - a], [-w^2, 1 - a]] (w = omega dt
          of the membrane's stiffest mode), determinant 1 - a and trace 2 - a - w^2: stable iff a < 2 and
          w^2 < 4 - 2 a (a single damped spring blows up at exactly that omega dt, core/stability.py).
          The build refuses a >= 2. Below that the slip u - v relaxes with the factor 1 - a per step and
          overshoots from a = 1 on; before that the membrane already loses its physics: on a capsule in
          shear (``squeezelab stability-map``, family friction-mass) the volume drifted by more than 1 %
          at a = 0.78 and stayed within it at 0.62 and below. So the limit is a < min(A_MAX, 2 - w^2 / 2),
          A_MAX = 0.6.
        * Fluid side: the friction of all the vertices that spread onto one node, beta = zeta dt N_w /
          (rho dx^3) (``vertices_per_node``), is the fraction of the node's velocity difference to the
          vertices that the coupling removes per step. A lone node would tolerate beta < 2 (the
          explicit relaxation with the Guo half-force velocity); the LB fluid does far less, and its
          limit grows with tau - 1/2, i.e. with the viscosity that carries the momentum away. Measured with
          capsules of 200 to 1600 vertices in a periodic box (springs off, uniform flow; beta = zeta N_w
          collapses the vertex counts), and on the study's squeeze at 10 to 100 x Eq. 19: with the 4-point
          delta beta_c = 0.22 at tau = 0.51, 0.41-0.57 at 0.53, 0.79-1.07 at 0.56, 2.25 at 0.65, about 3 from
          0.8 on; with the trilinear stencil 8 to 15 times lower (0.036 at 0.51, 0.05 at 0.53, 0.18 at 0.8).
          The guard uses ``friction_beta_limit``, below every measured threshold.
        * The exponential exchange (``exchange = "exponential"``) is read with its effective zeta
          (``guard_friction``). It cannot overshoot on either side, and a = zeta_eff dt / m < M / (m + M),
          beta < m / (m + M). On the fluid side it was stable wherever it was run, at beta up to
          EXPONENTIAL_BETA_MEASURED, far above the explicit thresholds, so there the guard only warns beyond
          the measured range; the vertex-side limit above is kept (its 0.6 is the explicit exchange's
          volume-drift measurement)."""
        out = []
        u = self.units
        dt = u.time_step
        cfg = self.cfg
        field = "friction_coefficient" if cfg.friction_coefficient else "scale"
        nw = self.vertices_per_node()
        rho = self.solver.density_lattice
        for m in self.model.membranes:
            a = self.guard_friction(m.mass, nw, rho) / m.mass
            w = self.model.omega_dt(m)
            lim = min(self.A_MAX, 2.0 - 0.5 * w * w)
            out.append(upper_limit(
                f"{self.path}.{field}", a, lim,
                quantity=f"{'effective ' if self.exponential else ''}zeta dt / m ({m.name})",
                safe=f"zeta dt / m < min({self.A_MAX}, 2 - (omega dt)^2 / 2) = {lim:.3g}",
                message=(f"friction {self.zeta_si:.3g} kg/s at time step {dt:.3g} s and the {m.name}'s vertex mass "
                         f"{m.vertex_mass:.3g} kg gives {'an effective ' if self.exponential else ''}"
                         f"zeta dt / m = {a:.3g}, {'below' if a < lim else 'above'} {lim:.3g} (the explicit "
                         f"friction with the {m.name}'s stiffest mode at omega dt = {w:.3g}"
                         + ("; the exponential exchange keeps the explicit one's limit, unmeasured for it, and "
                            "its a is at most M / (m + M)" if self.exponential else "")
                         + f"): lower {self.path}.{field}, units.time_step or raise the vertex_mass")))
        tau = self.solver.tau
        beta = max(self.guard_friction(m.mass, nw, rho) for m in self.model.membranes) * nw / rho
        if self.exponential:
            measured = exponential_beta_measured(self.stencil, tau)
            out.append(upper_limit(
                f"{self.path}.{field}", beta, measured, severity="warning",
                quantity="effective zeta dt N_w / (rho dx^3)",
                safe=(f"< {measured:.4g}, the largest measured (delta4, tau = {tau:.3g}); < 1 by construction"
                      if measured > 0 else "measured with the 4-point delta only"),
                message=(f"the exponential exchange takes beta = {beta:.3g} of a node's fluid mass per time step "
                         f"(at most m / (m + M) < 1, M = rho dx^3 / N_w). It was measured stable with the 4-point "
                         f"delta only, up to 0.556 at tau 0.51-0.8 and 0.816 at tau 0.53 "
                         f"(EXPONENTIAL_BETA_MEASURED), and this scene is "
                         f"{'within' if beta < measured else 'outside'} that: to stay within it lower "
                         f"{self.path}.{field} or the vertex_mass (beta <= m / (m + M))"
                         + ("" if self.delta4 else ", or use stencil = 'delta4'"))))
        else:
            out.append(self._explicit_fluid_limit(beta, tau, nw, field))
        gap = self.solver.geometry.narrowest_gap
        if gap <= SLIT_NODES and not self.two_step:
            zeta_slit = self.zeta_si * BETA_SLIT / beta if beta > 0 else math.inf
            out.append(upper_limit(
                f"{self.path}.{field}", beta, BETA_SLIT, quantity="zeta dt N_w / (rho dx^3) in a slit",
                severity="warning", safe=f"< {BETA_SLIT} where the flow passes {gap} <= {SLIT_NODES} nodes",
                message=(f"the flow passes a gap of {gap} nodes; there a node-to-node (period-2) velocity mode "
                         f"grew once the membrane lined the walls at beta = 0.063 and above (measured, "
                         f"fluid_coupling.SLIT_ONSET), and this scene has beta = {beta:.3g}: the run-time check "
                         f"(fluid.max_odd_even) stops the run if it grows; to be clear of it lower "
                         f"{self.path}.{field} so that zeta < {zeta_slit:.3g} kg/s or refine the grid")))
        if self.inner_fluid is not None:
            out += self.inner_fluid.stability_limits()
        return out

    def _explicit_fluid_limit(self, beta: float, tau: float, nw: float, field: str) -> Limit:
        """The explicit exchange's fluid-side limit on beta (``friction_beta_limit``)."""
        beta_c = friction_beta_limit(self.stencil, tau)
        zeta_max = self.zeta_si * beta_c / beta if beta > 0 else math.inf
        other = "lower units.time_step" if beta_c >= BETA_CAP[self.stencil] else "raise fluid.viscosity"
        return upper_limit(
            f"{self.path}.{field}", beta, beta_c,
            quantity="zeta dt N_w / (rho dx^3)",
            safe=f"< {beta_c:.3g} ({self.stencil}, tau = {tau:.3g})",
            message=(f"friction {self.zeta_si:.3g} kg/s on about {nw:.2g} vertices per lattice node ({self.stencil} "
                     f"stencil) takes beta = {beta:.3g} of a node's fluid mass per time step, "
                     f"{'below' if beta < beta_c else 'above'} {beta_c:.3g}, "
                     f"beyond which the fluid next to the membrane blows up (tau = {tau:.3g}): lower "
                     f"{self.path}.{field} so that zeta < {zeta_max:.3g} kg/s, use fewer vertices"
                     + (", use stencil = 'delta4'" if self.stencil == "trilinear" else "") + f" or {other}"))

    def derived(self):
        cell = self.model.membranes[0]
        out = {"fluid_coupling": "friction-ibm", "coupling_stencil": self.stencil,
               "coupling_near_walls": self.cfg.near_walls,
               "friction_exchange": self.cfg.exchange,
               "friction_coefficient": self.zeta_si, "friction_dt_over_mass": self.zeta / cell.mass}
        if self.exponential:
            out["effective_friction_dt_over_mass"] = self.guard_friction(
                cell.mass, self.vertices_per_node(), self.solver.density_lattice) / cell.mass
        if self.inner_fluid is not None:
            out.update(self.inner_fluid.derived())
        return out


EXPONENTIAL_BETA_MEASURED = 0.8161
"""The largest effective beta at which the exponential exchange was run and measured stable, with the 4-point
delta: the study's squeeze at 100 to 10^4 x Eq. 19 (tau 0.53; beta 0.81600 as the guard estimates it at
10^3-10^4 x). The stability map's friction-exponential family (capsule in shear, tau 0.51-0.8, 10 to 10^4 x
Eq. 19, the two-step fluid velocity) was stable at all 16 points, with beta up to 0.556; the explicit
exchange blows up from 0.22 at tau 0.51."""
EXPONENTIAL_BETA_CAPSULE = 0.5561
"""The largest beta of the friction-exponential family (all stable), the measured range below tau 0.53."""


def exponential_beta_measured(stencil: str, tau: float) -> float:
    """The largest effective beta measured stable for the exponential exchange at this stencil and tau: 0 for
    the trilinear stencil (never measured: the guard warns), EXPONENTIAL_BETA_MEASURED from tau 0.53 on,
    EXPONENTIAL_BETA_CAPSULE below."""
    if stencil != "delta4":
        return 0.0
    return EXPONENTIAL_BETA_MEASURED if tau >= 0.53 - 1e-9 else EXPONENTIAL_BETA_CAPSULE

SLIT_NODES = 7
"""Gaps of this many fluid nodes or fewer get the slit limit (the mode was measured in 5- and 7-node slits)."""
BETA_SLIT = 0.05
"""The guard's warning on beta in a slit, below the smallest measured onset (SLIT_ONSET)."""
SLIT_ONSET = """Where the period-2 mode grew in a few-node slit (delta4, TRT), beta = zeta dt N_w / (rho dx^3):
* PC-3 validation, tau 0.53: stable at 2 x Eq. 19 (beta 0.021), grew at 6 x (0.063); tau 0.62: stable at
  2 x (0.084), grew at 3 x (0.126);
* study squeeze, tau 0.53: V1 (200 mm/s) grew at 10 x (0.155), not at 5 x (0.078); V2 (400 mm/s) passed at
  10 x (largest odd-even ratio 0.58);
* the stability map's odd-even family (500-vertex cell, V1's force, one passage): in W2 (5 nodes) it grew
  at every scale from 7 x (beta 0.11 at tau 0.53, 0.22 at 0.56); in W3 (7 nodes at 1 um) at 20 x (beta 0.31)
  at tau 0.53 and from 14 x (0.44) at tau 0.56, not at 7 x and 10 x.
The onset depends on more than beta (how long the membrane lines the walls, how close its vertices come),
so the slit limit is a warning below every onset and the run-time check decides. All of these read the
fluid velocity as u(t) (fluid_velocity = "current"); with the two-step mean the mode did not grow in V1 at
10 x (largest odd-even ratio 0.55, that of the flow without a cell), so the warning is given for "current"
only."""

DELTA_PEAK = {"trilinear": 1.0, "delta4": 0.5}
"""phi(0) of the 1D stencil: the largest weight a membrane's vertices add up to on a node, per vertex/dx^2."""
FLUID_ONLY_GAIN = {"delta4": (0.8536 / 0.5) * 1.066, "trilinear": 1.0}
"""How much the fluid-only stencil raises the node sum N_w (against the bulk's phi(0) per vertex/dx^2) on a
fluid node next to a wall, for a membrane lining that wall where a second wall meets it. 4-point delta: on
the wall's normal axis a vertex on the halfway wall plane puts phi(0.5) + phi(1.5) = 0.5 on the fluid nodes,
0.8536 of it renormalised onto the first (bulk peak phi(0) = 0.5); along the membrane, the renormalised
weights integrated over the vertices' positions give the second fluid node from the other wall 1.066
instead of 1 (computed with peskin_phi4). Trilinear: 1.0 on both axes (the renormalised weight on the first
fluid node is at most 1, its bulk peak, and its integral along the membrane 1)."""


def friction_beta_limit(stencil: str, tau: float) -> float:
    """The guard's threshold on beta = zeta dt N_w / (rho dx^3) (see FrictionIBM.stability_limits), below every
    threshold measured at tau = 0.51-1.1 (core/stability.py): 4-point delta min(12 (tau - 1/2), 2.5),
    trilinear min(0.025 + 0.5 (tau - 1/2), 0.15), 10 to 45 % below them. In the linear part beta / limit does
    not depend on the time step (both grow with it): zeta N_w / (mu dx) < 36 for the 4-point delta."""
    x = tau - 0.5
    if stencil == "delta4":
        return min(12.0 * x, BETA_CAP["delta4"])
    return min(0.025 + 0.5 * x, BETA_CAP["trilinear"])


BETA_CAP = {"delta4": 2.5, "trilinear": 0.15}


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
        self.inner_fluid = InnerFluid.build(self.solver, self.model, context)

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
                Operation("peskin-advect", "integration", self.advect)] + _inner_operations(self.inner_fluid)

    def derived(self):
        return {"fluid_coupling": "peskin-ibm"} | (self.inner_fluid.derived() if self.inner_fluid else {})

    def snapshot(self) -> dict:
        return {}

    def restore(self, snap: dict):
        if self.inner_fluid is not None:
            self.inner_fluid.update()      # the restored membranes' rates (the membranes are restored first)

    def stability_limits(self) -> list[Limit]:
        return self.inner_fluid.stability_limits() if self.inner_fluid else []


def _inner_operations(inner) -> list[Operation]:
    return inner.operations() if inner is not None else []


def make_friction(cfg, context):
    return FrictionIBM(cfg, context)


def make_peskin(cfg, context):
    return PeskinIBM(cfg, context)
