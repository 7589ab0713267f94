"""Repulsion between the vertices of two membranes (the nucleus kept inside the cell).

* ``morse`` (the study's Eq. 17, Table II) for r < r_cut; with r_cut = r_min (the default) it is purely
  repulsive and the force vanishes at the cut;
* ``soft-sphere-pair``: U = a r^-n for r < r_cut (the law of Eq. 26 between vertices).

The laws themselves are in laws.py.

Pairs are found with a cell list (numba): the second membrane's vertices are binned in cubes of side
r_cut, and each vertex of the first looks only at the 27 bins around it, so a step costs
O(N1 + N2), not O(N1 N2).
"""
from __future__ import annotations

import math

import attrs
import numba
import numpy as np

from core.errors import BLEW_UP, SceneError, SimulationError
from core.scene import positive, quantity
from core.simulation import Observable, Operation
from core.stability import Limit, upper_limit
from plugins.contacts.laws import MORSE, MorseLaw, SoftSphereLaw, pair_force
from plugins.contacts.wall import STUDY_A

MAX_BINS_PER_POINT = 64
"""A cell list has at most this many bins per point (plus MAX_BINS_FLOOR): a membrane spans a few of its
radii, so a state that needs more has blown up (vertices flung far apart between two integrity checks)."""
MAX_BINS_FLOOR = 1 << 20


@numba.njit(cache=True, error_model="numpy", fastmath=False)
def _box(x):
    """The lowest and the highest coordinate of the points x [N, 3] along each axis (two 3-tuples), and whether
    every coordinate is finite: one pass, where numpy's min and max of each column compiled in about 0.9 s.
    ``fastmath=False`` is explicit: a kernel called from a fastmath one (add_pair_repulsion) otherwise inherits
    fastmath, under which LLVM may take ``isfinite`` to be always true (measured: a NaN passed)."""
    lo0 = lo1 = lo2 = math.inf
    hi0 = hi1 = hi2 = -math.inf
    finite = True
    for i in range(x.shape[0]):
        a, b, c = x[i, 0], x[i, 1], x[i, 2]
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            finite = False
        if a < lo0:
            lo0 = a
        if a > hi0:
            hi0 = a
        if b < lo1:
            lo1 = b
        if b > hi1:
            hi1 = b
        if c < lo2:
            lo2 = c
        if c > hi2:
            hi2 = c
    return (lo0, lo1, lo2), (hi0, hi1, hi2), finite


@numba.njit(cache=True, error_model="numpy", fastmath=False)
def _fits(lo, hi, finite, n, h):
    """True when n points of box (lo, hi) (``_box``) fit a cell list of side h: finite, and at most
    MAX_BINS_PER_POINT n + MAX_BINS_FLOOR bins (``fastmath=False``: its isfinite test, as in ``_box``)."""
    if not finite:
        return False
    span = 1.0
    for d in range(3):
        ext = (hi[d] - lo[d]) / h + 3.0
        if not math.isfinite(ext):
            return False
        span *= ext
    return span <= MAX_BINS_PER_POINT * n + MAX_BINS_FLOOR


@numba.njit(cache=True, error_model="numpy")
def _bounded(x, h):
    """True when the points x fit a cell list of side h (``build_cell_list``'s bound), finite included (and
    at least one point)."""
    lo, hi, finite = _box(x)
    return _fits(lo, hi, finite, x.shape[0], h)


@numba.njit(cache=True, error_model="numpy")
def build_cell_list(x, h):
    """Bin the points x [N, 3] into cubes of side h: (origin, dims, start [nbins + 1], order [N], ok).

    Positions are checked before anything is allocated: with a non-finite coordinate or an extent that
    needs more than MAX_BINS_PER_POINT N + MAX_BINS_FLOOR bins, ok is False and the list is empty (dims 0),
    so no neighbour is found; the caller reports the blow-up."""
    lo = np.empty(3)
    dims = np.zeros(3, np.int64)
    xlo, xhi, finite = _box(x)
    if not _fits(xlo, xhi, finite, x.shape[0], h):
        return lo, dims, np.zeros(1, np.int64), np.empty(0, np.int64), False
    for d in range(3):
        lo[d] = xlo[d] - h
        dims[d] = int((xhi[d] + h - lo[d]) / h) + 1
    nb = dims[0] * dims[1] * dims[2]
    count = np.zeros(nb + 1, np.int64)
    bins = np.empty(x.shape[0], np.int64)
    for i in range(x.shape[0]):
        b0 = int((x[i, 0] - lo[0]) / h)
        b1 = int((x[i, 1] - lo[1]) / h)
        b2 = int((x[i, 2] - lo[2]) / h)
        b = (b0 * dims[1] + b1) * dims[2] + b2
        bins[i] = b
        count[b + 1] += 1
    for b in range(nb):
        count[b + 1] += count[b]
    fill = count[:-1].copy()
    order = np.empty(x.shape[0], np.int64)
    for i in range(x.shape[0]):
        order[fill[bins[i]]] = i
        fill[bins[i]] += 1
    return lo, dims, count, order, True


@numba.njit(cache=True, error_model="numpy", inline="always")
def neighbour_bins(px, py, pz, lo, dims, h, out):
    """The bins of a cell list (``build_cell_list``, side h) around the point p, the point's own and its
    26 neighbours that exist, into ``out`` [27]; returns how many."""
    c0 = int(math.floor((px - lo[0]) / h))
    c1 = int(math.floor((py - lo[1]) / h))
    c2 = int(math.floor((pz - lo[2]) / h))
    n = 0
    for a in range(max(c0 - 1, 0), min(c0 + 2, dims[0])):
        for b in range(max(c1 - 1, 0), min(c1 + 2, dims[1])):
            for c in range(max(c2 - 1, 0), min(c2 + 2, dims[2])):
                out[n] = (a * dims[1] + b) * dims[2] + c
                n += 1
    return n


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_pair_repulsion(xa, xb, law, c0, c1, c2, r_cut, fa, fb):
    """Add the pair forces between the points xa and xb (within r_cut) to fa and fb.

    Returns (number of pairs within r_cut, smallest distance found, or r_cut if none); (-1, nan) when
    the positions have blown up (``build_cell_list``: nothing is added)."""
    if not _bounded(xa, r_cut):
        return -1, math.nan
    lo, dims, start, order, ok = build_cell_list(xb, r_cut)
    if not ok:
        return -1, math.nan
    bins = np.empty(27, np.int64)
    pairs = 0
    rmin = r_cut
    # a point of xa farther than r_cut from the box of xb along an axis has no pair: skip it before its bins
    # (the study's cell about the nucleus: 220 of its 2000 vertices are looked up; the same pairs in the same
    # order). The box is widened by 1e-3 r_cut more, so that a distance rounded below r_cut is never skipped.
    blo, bhi = np.empty(3), np.empty(3)
    xlo, xhi, _ = _box(xb)
    for d in range(3):
        blo[d] = xlo[d] - 1.001 * r_cut
        bhi[d] = xhi[d] + 1.001 * r_cut
    for i in range(xa.shape[0]):
        if not (blo[0] < xa[i, 0] < bhi[0] and blo[1] < xa[i, 1] < bhi[1] and blo[2] < xa[i, 2] < bhi[2]):
            continue
        for k in range(neighbour_bins(xa[i, 0], xa[i, 1], xa[i, 2], lo, dims, r_cut, bins)):
            cell = bins[k]
            for s in range(start[cell], start[cell + 1]):
                j = order[s]
                dx = xa[i, 0] - xb[j, 0]
                dy = xa[i, 1] - xb[j, 1]
                dz = xa[i, 2] - xb[j, 2]
                r2 = dx * dx + dy * dy + dz * dz
                if r2 >= r_cut * r_cut:
                    continue
                r = math.sqrt(r2)
                pairs += 1
                rmin = min(rmin, r)
                f = pair_force(law, max(r, 1e-6 * r_cut), c0, c1, c2) / max(r, 1e-12)
                fa[i, 0] += f * dx
                fa[i, 1] += f * dy
                fa[i, 2] += f * dz
                fb[j, 0] -= f * dx
                fb[j, 1] -= f * dy
                fb[j, 2] -= f * dz
    return pairs, rmin


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def closest_point_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """The point q of triangle abc closest to p, as barycentric weights (wa, wb, wc), q = wa a + wb b + wc c.
    The plane's projection when it falls inside the triangle, else the closest point of the nearest edge."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    # projection onto the plane: solve the 2 x 2 normal equations for (v, w) of q = a + v ab + w ac
    d00 = abx * abx + aby * aby + abz * abz
    d01 = abx * acx + aby * acy + abz * acz
    d11 = acx * acx + acy * acy + acz * acz
    d20 = apx * abx + apy * aby + apz * abz
    d21 = apx * acx + apy * acy + apz * acz
    den = d00 * d11 - d01 * d01
    if den > 0.0:
        v = (d11 * d20 - d01 * d21) / den
        w = (d00 * d21 - d01 * d20) / den
        if v >= 0.0 and w >= 0.0 and v + w <= 1.0:
            return 1.0 - v - w, v, w
    # otherwise the nearest of the three edges (each clamped to its segment)
    best, wa, wb, wc = math.inf, 1.0, 0.0, 0.0
    for e in range(3):
        if e == 0:
            sx, sy, sz, tx, ty, tz = ax, ay, az, bx, by, bz
        elif e == 1:
            sx, sy, sz, tx, ty, tz = bx, by, bz, cx, cy, cz
        else:
            sx, sy, sz, tx, ty, tz = cx, cy, cz, ax, ay, az
        ex, ey, ez = tx - sx, ty - sy, tz - sz
        ll = ex * ex + ey * ey + ez * ez
        t = ((px - sx) * ex + (py - sy) * ey + (pz - sz) * ez) / ll if ll > 0.0 else 0.0
        t = min(1.0, max(0.0, t))
        qx, qy, qz = sx + t * ex - px, sy + t * ey - py, sz + t * ez - pz
        dd = qx * qx + qy * qy + qz * qz
        if dd < best:
            best = dd
            if e == 0:
                wa, wb, wc = 1.0 - t, t, 0.0
            elif e == 1:
                wa, wb, wc = 0.0, 1.0 - t, t
            else:
                wa, wb, wc = t, 0.0, 1.0 - t
    return wa, wb, wc


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _triangle_spheres(xs, tri):
    """Centroid [T, 3] and bounding radius [T] (largest centroid-vertex distance) of every triangle."""
    n = tri.shape[0]
    cen = np.empty((n, 3))
    rad = np.empty(n)
    for t in range(n):
        for d in range(3):
            cen[t, d] = (xs[tri[t, 0], d] + xs[tri[t, 1], d] + xs[tri[t, 2], d]) / 3.0
        r = 0.0
        for k in range(3):
            v = tri[t, k]
            r = max(r, math.sqrt((xs[v, 0] - cen[t, 0]) ** 2 + (xs[v, 1] - cen[t, 1]) ** 2
                                 + (xs[v, 2] - cen[t, 2]) ** 2))
        rad[t] = r
    return cen, rad


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def bin_triangles(xs, tri, r_cut):
    """The surface search's set-up: the triangles' bounding spheres (centroid, radius); those up to twice the
    mean radius (``small``) binned by centroid in a cell list of side h = r_cut + that radius, the larger ones
    (``big``) apart. Returns (cen, rad, small, big, h, lo, dims, start, order, ok), the last five
    ``build_cell_list``'s."""
    cen, rad = _triangle_spheres(xs, tri)
    big_r = 2.0 * rad.mean()
    small = np.nonzero(rad <= big_r)[0]
    big = np.nonzero(rad > big_r)[0]
    h = r_cut + big_r
    lo, dims, start, order, ok = build_cell_list(cen[small], h)
    return cen, rad, small, big, h, lo, dims, start, order, ok


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _closest_on(xs, tri, t, px, py, pz):
    ia, ib, ic = tri[t, 0], tri[t, 1], tri[t, 2]
    wa, wb, wc = closest_point_on_triangle(px, py, pz, xs[ia, 0], xs[ia, 1], xs[ia, 2], xs[ib, 0], xs[ib, 1],
                                           xs[ib, 2], xs[ic, 0], xs[ic, 1], xs[ic, 2])
    qx = wa * xs[ia, 0] + wb * xs[ib, 0] + wc * xs[ic, 0]
    qy = wa * xs[ia, 1] + wb * xs[ib, 1] + wc * xs[ic, 1]
    qz = wa * xs[ia, 2] + wb * xs[ib, 2] + wc * xs[ic, 2]
    return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2, wa, wb, wc


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def _nearer(xs, tri, cen, rad, r_cut, t, px, py, pz, best, bt, ba, bb, bc):
    """(squared distance, triangle, barycentric weights) of the nearer of the best so far and triangle t;
    t is skipped when p is beyond r_cut of its bounding sphere."""
    reach = r_cut + rad[t]
    if (px - cen[t, 0]) ** 2 + (py - cen[t, 1]) ** 2 + (pz - cen[t, 2]) ** 2 >= reach * reach:
        return best, bt, ba, bb, bc
    dd, wa, wb, wc = _closest_on(xs, tri, t, px, py, pz)
    if dd < best:
        return dd, t, wa, wb, wc
    return best, bt, ba, bb, bc


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def push_from_triangle(fp, i, fs, ia, ib, ic, ba, bb, bc, fx, fy, fz):
    """The force (fx, fy, fz) on vertex i of fp, and its reaction on the triangle (ia, ib, ic) of fs with the
    barycentric weights (ba, bb, bc) of the closest point (Newton's third law; fs may be fp)."""
    fp[i, 0] += fx
    fp[i, 1] += fy
    fp[i, 2] += fz
    for k, wk in ((ia, ba), (ib, bb), (ic, bc)):
        fs[k, 0] -= wk * fx
        fs[k, 1] -= wk * fy
        fs[k, 2] -= wk * fz


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_surface_repulsion(xs, tri, xp, law, c0, c1, c2, r_cut, fs, fp):
    """Repel each vertex p of xp from the closest point q of the surface (xs, tri) (outward-oriented
    triangles) when |p - q| < r_cut: the pair force F(|p - q|) on p, pointing to the inside of the surface,
    and its reaction on the triangle's three vertices with q's barycentric weights (Newton's third law).
    A vertex found outside the surface is pushed back in with the force at contact, F(0).

    Search: the triangles' bounding spheres. Those up to twice the mean radius are binned by centroid in
    cubes of r_cut + that radius (27 bins around p cover every one within reach); the few larger ones
    (stretched) are tested against every p. Returns (vertices within r_cut, smallest distance, or r_cut);
    (-1, nan) when the positions have blown up (``build_cell_list``: nothing is added)."""
    if not (_bounded(xs, r_cut) and _bounded(xp, r_cut)):
        return -1, math.nan
    cen, rad, small, big, h, lo, dims, start, order, ok = bin_triangles(xs, tri, r_cut)
    if not ok:
        return -1, math.nan
    bins = np.empty(27, np.int64)
    hits = 0
    rmin = r_cut
    for i in range(xp.shape[0]):
        px, py, pz = xp[i, 0], xp[i, 1], xp[i, 2]
        best, bt, ba, bb, bc = r_cut * r_cut, -1, 0.0, 0.0, 0.0
        for k in range(neighbour_bins(px, py, pz, lo, dims, h, bins)):
            for s in range(start[bins[k]], start[bins[k] + 1]):
                best, bt, ba, bb, bc = _nearer(xs, tri, cen, rad, r_cut, small[order[s]], px, py, pz,
                                               best, bt, ba, bb, bc)
        for t in big:
            best, bt, ba, bb, bc = _nearer(xs, tri, cen, rad, r_cut, t, px, py, pz, best, bt, ba, bb, bc)
        if bt < 0:
            continue
        ia, ib, ic = tri[bt, 0], tri[bt, 1], tri[bt, 2]
        qx = ba * xs[ia, 0] + bb * xs[ib, 0] + bc * xs[ic, 0]
        qy = ba * xs[ia, 1] + bb * xs[ib, 1] + bc * xs[ic, 1]
        qz = ba * xs[ia, 2] + bb * xs[ib, 2] + bc * xs[ic, 2]
        dx, dy, dz = px - qx, py - qy, pz - qz
        r = math.sqrt(best)
        # outward normal of the closest triangle: p on its inner side when (p - q) . n < 0
        e1x, e1y, e1z = xs[ib, 0] - xs[ia, 0], xs[ib, 1] - xs[ia, 1], xs[ib, 2] - xs[ia, 2]
        e2x, e2y, e2z = xs[ic, 0] - xs[ia, 0], xs[ic, 1] - xs[ia, 1], xs[ic, 2] - xs[ia, 2]
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        side = dx * nx + dy * ny + dz * nz
        if r > 1e-9 * r_cut:
            ux, uy, uz = dx / r, dy / r, dz / r
        else:
            ux, uy, uz = -nx / nn, -ny / nn, -nz / nn
        mag = pair_force(law, max(r, 1e-6 * r_cut), c0, c1, c2)
        if side > 0.0:                     # outside: back in, with the force at contact
            ux, uy, uz = -ux, -uy, -uz
            mag = pair_force(law, 1e-6 * r_cut, c0, c1, c2)
        hits += 1
        rmin = min(rmin, r)
        push_from_triangle(fp, i, fs, ia, ib, ic, ba, bb, bc, mag * ux, mag * uy, mag * uz)
    return hits, rmin


def blown_up_message(a, b, units, sim) -> str:
    """Why a contact stopped the run: the spans of the two membranes' positions, SI."""
    def span(m):
        ext = np.ptp(m.x, axis=0).max()
        return f"{units.from_lattice(ext, 'length'):.3g} m" if np.isfinite(ext) else "non-finite positions"
    step = f"at step {sim.step} " if sim is not None else ""
    return (f"the membranes blew up {step}between two integrity checks (membrane_model.check_interval): the "
            f"{a.name} spans {span(a)} and the {b.name} {span(b)}, beyond the contact's neighbour search; "
            f"`squeezelab check` names the limits the scene exceeds (e.g. fluid_coupling.scale, units.time_step)")


@attrs.frozen(kw_only=True)
class MorseConfig:
    """Eq. 17 with Table II's values (SI)."""

    epsilon: float = quantity(1e-14, "energy", "well depth eps (Table II: 1e-14 J)", check=positive)
    alpha: float = quantity(2e6, "inverse_length", "well width alpha (1/m); Table II's '2e-6 m^-1' is 2 [L]^-1",
                            check=positive)
    r_min: float = quantity(1e-6, "length", "equilibrium distance r_min (Table II: 1 um)", check=positive)
    r_cut: float = quantity(1e-6, "length", "cut-off (Table II: = r_min, purely repulsive)", check=positive)
    between: tuple[str, str] = quantity(("cell", "nucleus"), None, "the two membranes that repel")
    surface: bool = quantity(False, doc="repel the second membrane's vertices from the first's surface (the "
                                        "closest point of its triangles) instead of from its vertices: no gaps "
                                        "where the first membrane's edges stretch beyond r_cut")


@attrs.frozen(kw_only=True)
class SoftSpherePairConfig:
    strength: float = quantity(STUDY_A, "power_law_strength", "a of U = a r^-n (N m^(n+1)); default Eq. 26's 3.15e-26 N m^2.2",
                               check=positive)
    exponent: float = quantity(1.2, None, "n", check=positive)
    r_cut: float = quantity(3e-7, "length", "cut-off (m)", check=positive)
    between: tuple[str, str] = quantity(("cell", "nucleus"), None, "the two membranes that repel")


def named_membranes(model, names, path: str) -> list:
    """The model's membranes of these names, in order; SceneError naming ``path`` for a name it does not have."""
    by_name = {m.name: m for m in model.membranes}
    for n in names:
        if n not in by_name:
            raise SceneError(path, list(names), f"names the membrane {n!r}, which this scene does not have (it has: "
                             + ", ".join(by_name) + ")")
    return [by_name[n] for n in names]


class PairRepulsion:
    """A contact between the vertices of two membranes (role 'forces')."""

    def __init__(self, law, r_cut_si: float, between, context, name: str, surface: bool = False,
                 names_field: str = "between"):
        self.model = context.component("membrane_model")
        units = context.units
        self.a, self.b = named_membranes(self.model, between, context.path("contact", names_field))
        self.law = law
        """The force law in lattice units (laws.MorseLaw or laws.SoftSphereLaw), built once."""
        self.r_cut = units.to_lattice(r_cut_si, "length")
        self.name = name
        self.pairs = 0
        self.closest = math.inf
        self.units = units
        self.solver = context.component("flow_solver") if context.has("flow_solver") else None
        self.path = context.path("contact")
        self.surface = surface

    def add_forces(self, sim=None):
        law, (c0, c1, c2) = self.law.law, self.law.kernel_params()
        if self.surface:
            self.pairs, rmin = add_surface_repulsion(self.a.x, self.a.triangles, self.b.x, law, c0, c1, c2,
                                                     self.r_cut, self.a.f, self.b.f)
        else:
            self.pairs, rmin = add_pair_repulsion(self.a.x, self.b.x, law, c0, c1, c2, self.r_cut,
                                                  self.a.f, self.b.f)
        if self.pairs < 0:
            raise SimulationError(blown_up_message(self.a, self.b, self.units, sim), BLEW_UP)
        self.closest = rmin

    def snapshot(self) -> dict:
        return {"pairs": self.pairs, "closest": self.closest}

    def restore(self, snap: dict):
        self.pairs, self.closest = snap["pairs"], snap["closest"]

    def operations(self):
        return [Operation(f"contact-{self.name}", "forces", self.add_forces)]

    def observables(self):
        return {f"{self.name}_pairs": Observable(lambda: float(self.pairs), "dimensionless",
                                                 "vertex pairs within the cut-off in the last force pass (0 before the "
                                                 "first coupled step: a warm-up computes no contact forces)")}

    def stability_limits(self) -> list[Limit]:
        """omega dt of the pair contact at the closest expected distance (a warning).

        Two vertices pressed together with the force F (``plugins.contacts.wall.pressing_force``, the larger of the
        two membranes' areas per vertex) sit where the pair force equals F (the law's ``balance_distance``); there the
        pair's stiffness k = -dF/dr (the law's ``stiffness``) acts on the reduced mass, omega^2 = k (1/m_a + 1/m_b),
        and the explicit integrator needs omega dt < 2. One pair carrying the whole force is the stiffest
        case (several pairs sharing it sit farther apart, and k/F grows as the distance shrinks)."""
        from plugins.contacts.wall import pressing_force
        u = self.units
        F = max(pressing_force(self.model, self.solver, self.a), pressing_force(self.model, self.solver, self.b))
        r = self.law.balance_distance(F, self.r_cut)
        k = self.law.stiffness(r)
        w = math.sqrt(max(k, 0.0) * (1.0 / self.a.mass + 1.0 / self.b.mass))
        field = "epsilon" if self.law.law == MORSE else "strength"
        dt_max = u.time_step * 2.0 / w if w > 0 else math.inf
        hold = r / self.r_cut
        holds = Limit(
            path=f"{self.path}.{field}", value=hold, limit=HOLD_FRACTION, ok=bool(hold >= HOLD_FRACTION),
            safe=f">= {HOLD_FRACTION}", quantity=f"closest expected distance / r_cut ({self.name} contact)",
            message=(f"the {self.name} contact balances the expected pressing force {u.from_lattice(F, 'force'):.3g} N "
                     f"only at {r * u.grid_spacing:.3g} m, {hold:.2g} of its cut-off {self.r_cut * u.grid_spacing:.3g}"
                     f" m ({'its largest force is below it' if hold <= 2e-6 else 'deep inside its range'}): the "
                     f"{self.b.name} can slip between the {self.a.name}'s vertices; raise {self.path}.{field}"))
        return [holds, upper_limit(
            f"{self.path}.{field}", w, 2.0, quantity=f"omega dt ({self.name} contact)", severity="warning",
            safe="omega dt < 2 at the closest expected distance",
            message=(f"the {self.name} contact between the {self.a.name} and the {self.b.name} reaches the stiffness "
                     f"{u.from_lattice(k, 'surface_tension'):.3g} N/m at the closest expected distance "
                     f"{r * u.grid_spacing:.3g} m (where it balances {u.from_lattice(F, 'force'):.3g} N), omega dt "
                     f"= {w:.3g} at time step {u.time_step:.3g} s and vertex masses {self.a.vertex_mass:.3g}"
                     f" / {self.b.vertex_mass:.3g} kg, {'below' if w < 2 else 'above'} 2: "
                     f"lower {self.path}.{field} or "
                     f"units.time_step below {dt_max:.3g} s"))]


HOLD_FRACTION = 0.4
"""The contact must balance the expected pressing force farther out than this fraction of its cut-off.
Measured on the study's squeeze with a 500-vertex cell (``squeezelab stability-map``, family contact):
Morse epsilon 1e-16 J and below (the largest Morse force, at r = 0, below the pressing force) let
nucleus vertices out of the cell. 1e-15 J (balance at 0.22 r_cut) kept the nucleus in until December 2026;
with the global-area force halved to OIF's convention it lets it out too, and 1e-14 J (0.86 r_cut) keeps
it in: the limit went from 0.1 to 0.4."""


def make_morse(cfg: MorseConfig, context):
    u = context.units
    # alpha is an inverse length: alpha_lattice = alpha dx. A cut-off beyond r_min adds the attractive tail.
    law = MorseLaw(u.to_lattice(cfg.epsilon, "energy"), cfg.alpha * u.grid_spacing, u.to_lattice(cfg.r_min, "length"))
    return PairRepulsion(law, cfg.r_cut, cfg.between, context, "morse", surface=cfg.surface)


def make_soft_sphere_pair(cfg: SoftSpherePairConfig, context):
    law = SoftSphereLaw(context.units.strength_to_lattice(cfg.strength, cfg.exponent), cfg.exponent)
    return PairRepulsion(law, cfg.r_cut, cfg.between, context, "soft-sphere-pair")
