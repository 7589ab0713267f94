"""The fluid inside a membrane with its own viscosity: a cytoplasm (and a nucleoplasm) more viscous than the
buffer.

The study takes the fluid inside the cell to be the buffer (Sec. II: rho_1 = rho_2, mu_1 = mu_2) and names the
difference as a limitation of its model (Sec. VI). Here a membrane's ``inner_viscosity`` gives the lattice nodes
it encloses the relaxation rates of that viscosity: before every fluid step the nodes inside each closed mesh
are found along lattice lines in x (``paint_inside``: the crossings of a line with the triangles, filled between
pairs) and the solver's per-node rates (``LatticeBoltzmannSolver.request_rate_fields``) are set, the buffer's
outside, the cell's inside the cell, the nucleus's inside the nucleus where it has its own (else it holds the
cytoplasm). The viscosity jumps at the membrane from node to node: a sharp indicator field, not the
smoothed one some LB-IBM capsule codes use.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from core.simulation import Operation
from core.stability import Limit

LINE_OFFSET = (1.234567e-6, 2.345678e-6)
"""Where the test lines lie against the nodes, (y, z) in lattice units: a vanishing shift, so that a line never
passes exactly through a mesh vertex or along an edge that a mesh placed on the grid can have (a sphere's pole
on a node line); a node then counts as inside where the line just beside it does."""


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def paint_inside(x, triangles, rates, wp, wm, painted):
    """Set the rates [2, a0 = z, a1 = y, a2 = x] to (wp, wm) on every node inside the closed mesh (x [n, 3] in
    lattice coordinates, node k at k; triangles [nt, 3]), and list the flat indices of those nodes in
    ``painted`` (as long as the lattice has nodes); returns their number, or -1 where a position is not finite
    or the mesh spans more than the lattice along an axis (a blow-up; nothing is set then).

    For each line (z_i, y_j) through the mesh's box, the x where it crosses a triangle (barycentric in the
    (y, z) projection) are collected, sorted, and the nodes between the 1st and 2nd, 3rd and 4th, ... are set.
    A line with an odd count (a crossing lost to rounding at a shared edge) sets only its complete pairs.
    The indices wrap periodically, as the lattice does."""
    n0, n1, n2 = rates.shape[1], rates.shape[2], rates.shape[3]
    ey, ez = LINE_OFFSET
    xlo, xhi, ylo, yhi, zlo, zhi = np.inf, -np.inf, np.inf, -np.inf, np.inf, -np.inf
    for v in range(x.shape[0]):
        if not (math.isfinite(x[v, 0]) and math.isfinite(x[v, 1]) and math.isfinite(x[v, 2])):
            return -1
        xlo = min(xlo, x[v, 0])
        xhi = max(xhi, x[v, 0])
        ylo = min(ylo, x[v, 1])
        yhi = max(yhi, x[v, 1])
        zlo = min(zlo, x[v, 2])
        zhi = max(zhi, x[v, 2])
    if xhi - xlo > n2 or yhi - ylo > n1 or zhi - zlo > n0:
        return -1                             # wider than the lattice: vertices flung away (a blow-up)
    j0 = int(math.ceil(ylo - ey))
    i0 = int(math.ceil(zlo - ez))
    nj = int(math.floor(yhi - ey)) - j0 + 1
    ni = int(math.floor(zhi - ez)) - i0 + 1
    if nj <= 0 or ni <= 0:
        return 0
    count = np.zeros(ni * nj + 1, np.int64)
    for sweep in range(2):
        if sweep == 1:
            for L in range(ni * nj):          # prefix sums: line L's crossings at start[L] .. start[L + 1]
                count[L + 1] += count[L]
            xs = np.empty(count[ni * nj], np.float64)
            fill = count[:ni * nj].copy()
        for t in range(triangles.shape[0]):
            a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
            ya, za, yb, zb, yc, zc = x[a, 1], x[a, 2], x[b, 1], x[b, 2], x[c, 1], x[c, 2]
            det = (yb - ya) * (zc - za) - (yc - ya) * (zb - za)
            if det == 0.0:
                continue
            jlo = int(math.ceil(min(ya, yb, yc) - ey))
            jhi = int(math.floor(max(ya, yb, yc) - ey))
            ilo = int(math.ceil(min(za, zb, zc) - ez))
            ihi = int(math.floor(max(za, zb, zc) - ez))
            for i in range(ilo, ihi + 1):
                pz = i + ez
                for j in range(jlo, jhi + 1):
                    py = j + ey
                    l1 = ((py - ya) * (zc - za) - (yc - ya) * (pz - za)) / det
                    l2 = ((yb - ya) * (pz - za) - (py - ya) * (zb - za)) / det
                    l0 = 1.0 - l1 - l2
                    if l0 < 0.0 or l1 < 0.0 or l2 < 0.0:
                        continue
                    L = (i - i0) * nj + (j - j0)
                    if sweep == 0:
                        count[L + 1] += 1
                    else:
                        xs[fill[L]] = l0 * x[a, 0] + l1 * x[b, 0] + l2 * x[c, 0]
                        fill[L] += 1
    r = rates.reshape(2, n0 * n1 * n2)
    painted_count = 0
    for L in range(ni * nj):
        lo, hi = count[L], count[L + 1]
        for p in range(lo + 1, hi):           # insertion sort: a line crosses a closed mesh a few times
            v = xs[p]
            q = p - 1
            while q >= lo and xs[q] > v:
                xs[q + 1] = xs[q]
                q -= 1
            xs[q + 1] = v
        row = (((i0 + L // nj) % n0) * n1 + (j0 + L % nj) % n1) * n2
        for p in range(lo, hi - 1, 2):
            k0 = int(math.ceil(xs[p]))
            for k in range(k0, int(math.floor(xs[p + 1])) + 1):
                o = row + k % n2
                # listed once: a node already holding these rates (met twice, or set before) is not listed again
                if painted_count < painted.shape[0]:
                    if r[0, o] != wp or r[1, o] != wm:
                        painted[painted_count] = o
                        painted_count += 1
                r[0, o] = wp
                r[1, o] = wm
    return painted_count


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def reset_nodes(rates, painted, count, wp, wm):
    """Set the rates to (wp, wm) on the nodes of the flat indices painted[:count]."""
    r = rates.reshape(2, rates.shape[1] * rates.shape[2] * rates.shape[3])
    for p in range(count):
        r[0, painted[p]] = wp
        r[1, painted[p]] = wm


class InnerFluid:
    """Keeps the solver's per-node rates on the membranes' inner viscosities, once per step (``update``)."""

    def __init__(self, solver, inner: list[tuple[object, float, str]]):
        self.solver = solver
        self.rates = solver.request_rate_fields()
        self.buffer = (solver.dtype(solver.omega_plus), solver.dtype(solver.omega_minus))
        self.inner = [(m, visc, path) + tuple(solver.dtype(r) for r in solver.rates_for_viscosity(visc, path))
                      for m, visc, path in inner]
        """(membrane, viscosity SI, its TOML path, omega+, omega-), painted in this order (cell, then nucleus)."""
        nodes = self.rates[0].size
        self._painted = {m.name: np.zeros(nodes, np.int64) for m, *_ in self.inner}
        """The flat indices of the nodes each membrane set at the last update (reset before the next)."""
        self.painted = {m.name: 0 for m, *_ in self.inner}
        """Nodes each membrane set at the last update: those inside it whose rates were not already its own."""
        self.update()

    @staticmethod
    def wanted(model_config) -> bool:
        """Whether a [membrane_model] table gives a membrane an ``inner_viscosity`` (``build`` then makes an inner
        fluid, which asks the solver for per-node rates), read from the table alone."""
        import attrs
        if model_config is None or not attrs.has(type(model_config)):
            return False
        return any(getattr(getattr(model_config, f.name), "inner_viscosity", None) is not None
                   for f in attrs.fields(type(model_config)))

    @classmethod
    def build(cls, solver, model, context):
        """The inner fluid of the membranes that give an ``inner_viscosity`` (None: the buffer everywhere)."""
        inner = [(m, m.config.inner_viscosity, context.path("membrane_model", f"{m.name}.inner_viscosity"))
                 for m in model.membranes if getattr(m.config, "inner_viscosity", None) is not None]
        return cls(solver, inner) if inner else None

    def update(self, sim=None):
        """Buffer rates on the nodes the membranes set last time, then each membrane's on the nodes inside it,
        the cell's first (a nucleus with its own viscosity then sets its own inside)."""
        for m, *_ in self.inner:
            reset_nodes(self.rates, self._painted[m.name], self.painted[m.name], *self.buffer)
            self.painted[m.name] = 0
        for m, _visc, _path, wp, wm in self.inner:
            n = int(paint_inside(m.x, m.triangles, self.rates, wp, wm, self._painted[m.name]))
            if n < 0:
                return                        # a blow-up: the membranes' own check reports it
            self.painted[m.name] = n

    def operations(self):
        return [Operation("inner-viscosity", "coupling", self.update)]

    def derived(self) -> dict:
        out = {}
        for m, visc, _path, wp, _wm in self.inner:
            out[f"{m.name}_inner_viscosity"] = visc
            out[f"{m.name}_inner_relaxation_time"] = 1.0 / float(wp)
            out[f"{m.name}_inner_nodes"] = self.painted[m.name]
        return out

    def stability_limits(self) -> list[Limit]:
        """The LB limits on the inner relaxation times (flowsolvers.lbm.LatticeBoltzmannSolver.stability_limits):
        tau - 1/2 >= MIN_TAU_MARGIN (a lower viscosity than the buffer's), and for a higher one with TRT
        tau- - 1/2 = Lambda / (tau - 1/2) >= MIN_TAU_MINUS_MARGIN, with BGK tau < MAX_BGK_TAU."""
        from flowsolvers.lbm import MAX_BGK_TAU, MIN_TAU_MARGIN, MIN_TAU_MINUS_MARGIN
        out = []

        def add(path, value, limit, quantity, lower, text, fix):
            ok = value >= limit if lower else value < limit
            words = ("at least", "below") if lower else ("below", "above")
            out.append(Limit(path=path, value=float(value), limit=float(limit), quantity=quantity,
                             safe=f"{'>=' if lower else '<'} {limit:g}", ok=bool(ok),
                             message=f"{text}, {words[0] if ok else words[1]} {limit:g}: to be safe, {fix}"))

        for m, visc, path, wp, wm in self.inner:
            tau_p, tau_m = 1.0 / float(wp), 1.0 / float(wm)
            own = f"the {m.name}'s inner viscosity {visc:.3g} Pa s gives tau = {tau_p:.5g}"
            low = self.solver.viscosity * MIN_TAU_MARGIN / (self.solver.tau - 0.5)
            add(path, tau_p - 0.5, MIN_TAU_MARGIN, "tau - 1/2", True, f"{own}, tau - 1/2 = {tau_p - 0.5:.3g}",
                f"keep it at or above {low:.3g} Pa s at this time step and grid")
            if wp != wm:
                add(path, tau_m - 0.5, MIN_TAU_MINUS_MARGIN, "tau- - 1/2", True,
                    f"{own} and the TRT tau- - 1/2 = {tau_m - 0.5:.3g}",
                    "lower it, lower units.time_step or raise collision.magic_parameter")
            else:
                add(path, tau_p, MAX_BGK_TAU, "tau (BGK)", False, f"{own} (BGK)",
                    "lower it, lower units.time_step or use collision = 'trt'")
        return out
