"""A membrane against itself: each vertex repelled from the membrane's own surface where a fold brings it
close (contact ``membrane-self``; a departure from the study, off unless a scene lists it).

Neither the study's model nor the default one has a contact between two parts of one membrane, and in the
PC-3 passage the cell's membrane passes through itself: its rear folds through its front at the slit exit,
and with the walls closer than the scene's 0.5 um the membrane folds through itself inside the slit
(docs/validation.md, "How the cell's volume sits in the slit"; docs/pc3_cross_section.py measures it).

Each vertex p is repelled from the closest point q of the membrane's triangles that have none of p's ring as
a vertex (p and the vertices up to ``excluded_rings`` edges away, 2 by default: the triangles around p and
around its nearest neighbours, which lie in p's own sheet), when |p - q| < r_cut. So a fold is felt once its
two sheets are more than about three edges apart along the membrane. The force is the soft-sphere law U = a r^-n of Eq. 26
less its value at the cut-off, so it rises from zero at r_cut (the wall contact's ``shifted`` form); it acts
along p - q, and its reaction goes to the triangle's three vertices with q's barycentric weights, so the
membrane's momentum is unchanged. Unlike the nucleus-cell surface contact it has no inside: two sheets of
one membrane may meet from either side, so it never pushes a vertex across a sheet, only away from it.
"""
from __future__ import annotations

import math

import attrs
import numba
import numpy as np
import scipy.sparse

from core.errors import BLEW_UP, SceneError, SimulationError
from core.scene import positive, quantity
from plugins.contacts.laws import SoftSphereLaw, pair_force
from plugins.contacts.pair import (PairRepulsion, _closest_on, bin_triangles, blown_up_message, neighbour_bins,
                                   push_from_triangle)


@attrs.frozen(kw_only=True)
class SelfContactConfig:
    """[contact.membrane-self]: the soft-sphere law between a membrane's vertices and its own triangles."""

    membrane: str = quantity("cell", None, "the membrane kept from passing through itself")
    strength: float = quantity(5e-24, "power_law_strength", "a of U = a r^-n (N m^(n+1)); default the PC-3 and study scenes' wall "
                                            "strength, 158 x Eq. 26", check=positive)
    exponent: float = quantity(1.2, None, "n (Eq. 26's 1.2)", check=positive)
    r_cut: float = quantity(2e-7, "length", "range (m): a vertex closer than this to a sheet of its own membrane "
                                            "beyond its ring is repelled", check=positive)
    excluded_rings: int = quantity(2, None, "a vertex ignores the triangles that have a vertex within this many "
                                            "edges of it (its ring); with 1 the next triangles of its own sheet lie "
                                            "one edge away, so r_cut must stay below the shortest edge's height",
                                   check=positive)


FLOOR = 0.1
"""Closer than this fraction of r_cut the force keeps its value there: (10^(n+1) - 1) F(r_cut), 157 F(r_cut)
for n = 1.2 (a bounded kick for a vertex that has come through)."""


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_self_repulsion(x, tri, ring_start, ring, law, c0, c1, c2, r_cut, force_at_cut, f):
    """Add the self-contact (module docstring) to the forces f of the membrane (x, tri): vertex p's ring is
    ring[ring_start[p]:ring_start[p + 1]]. Returns (vertices within r_cut, smallest distance or r_cut);
    (-1, nan) when the positions span too many cells to bin (flung apart; nothing is added). x must be finite.

    Search as ``pair.add_surface_repulsion``: the triangles' bounding spheres, those up to twice the mean
    radius binned by centroid in cubes of r_cut + that radius, the larger ones tested against every vertex."""
    # positions must be finite (the caller checks: a test inside this fastmath kernel may be folded away). No
    # bound on x / r_cut here (the two-membrane kernels check one): the cell list's side is r_cut plus the
    # triangles' radius, and build_cell_list refuses a flung state itself
    cen, rad, small, big, h, lo, dims, start, order, ok = bin_triangles(x, tri, r_cut)
    if not ok:
        return -1, math.nan
    bins = np.empty(27, np.int64)
    mark = np.full(x.shape[0], -1, np.int64)       # mark[v] == p: v is in p's ring
    hits = 0
    rmin = r_cut
    for p in range(x.shape[0]):
        for k in range(ring_start[p], ring_start[p + 1]):
            mark[ring[k]] = p
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        best, bt, ba, bb, bc = r_cut * r_cut, -1, 0.0, 0.0, 0.0
        nb = neighbour_bins(px, py, pz, lo, dims, h, bins)
        # the bins' triangles, then the large ones; written out rather than through a helper returning the
        # best so far (measured: 12.3 ms against 3.6 ms for the kernel on the study case's deformed cell, one thread)
        k, s, s_end = 0, 0, 0
        while True:
            if s == s_end:
                if k < nb:
                    s, s_end = start[bins[k]], start[bins[k] + 1]
                    k += 1
                    continue
                if k - nb >= big.shape[0]:
                    break
                t = big[k - nb]
                k += 1
            else:
                t = small[order[s]]
                s += 1
            if mark[tri[t, 0]] == p or mark[tri[t, 1]] == p or mark[tri[t, 2]] == p:
                continue
            reach = r_cut + rad[t]
            if (px - cen[t, 0]) ** 2 + (py - cen[t, 1]) ** 2 + (pz - cen[t, 2]) ** 2 >= reach * reach:
                continue
            dd, wa, wb, wc = _closest_on(x, tri, t, px, py, pz)
            if dd < best:
                best, bt, ba, bb, bc = dd, t, wa, wb, wc
        if bt < 0:
            continue
        ia, ib, ic = tri[bt, 0], tri[bt, 1], tri[bt, 2]
        dx = px - (ba * x[ia, 0] + bb * x[ib, 0] + bc * x[ic, 0])
        dy = py - (ba * x[ia, 1] + bb * x[ib, 1] + bc * x[ic, 1])
        dz = pz - (ba * x[ia, 2] + bb * x[ib, 2] + bc * x[ic, 2])
        r = math.sqrt(best)
        hits += 1
        rmin = min(rmin, r)
        if r <= 1e-9 * r_cut:
            continue                               # on the sheet: counted, but no direction to push along
        # closer than FLOOR r_cut the force keeps its value there (as the wall contact's min_distance)
        mag = pair_force(law, max(r, FLOOR * r_cut), c0, c1, c2) - force_at_cut
        push_from_triangle(f, p, f, ia, ib, ic, ba, bb, bc, mag * dx / r, mag * dy / r, mag * dz / r)
    return hits, rmin


def vertex_rings(n: int, edges: np.ndarray, rings: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(start [n + 1], members): each vertex and the vertices up to ``rings`` edges away, as compressed rows."""
    e = np.asarray(edges, dtype=np.int64)
    own = np.arange(n, dtype=np.int64)
    step = scipy.sparse.csr_matrix((np.ones(n + 2 * len(e)), (np.concatenate([own, e[:, 0], e[:, 1]]),
                                                              np.concatenate([own, e[:, 1], e[:, 0]]))), shape=(n, n))
    reach = step
    for _ in range(rings - 1):
        reach = reach @ step
    reach = reach.tocsr()
    reach.sort_indices()
    return reach.indptr.astype(np.int64), reach.indices.astype(np.int64)


class SelfRepulsion(PairRepulsion):
    """The contact of one membrane with itself (role 'forces'); the guard and the pair count are the pair
    contact's, with the membrane as both partners."""

    def __init__(self, cfg: SelfContactConfig, context):
        law = SoftSphereLaw(context.units.strength_to_lattice(cfg.strength, cfg.exponent), cfg.exponent)
        super().__init__(law, cfg.r_cut, (cfg.membrane, cfg.membrane), context, "membrane-self", names_field="membrane")
        self.ring_start, self.ring = vertex_rings(self.a.n, self.a.edges, cfg.excluded_rings)
        self.force_at_cut = law.force(self.r_cut)
        """The law's force at the cut-off (lattice units), which the contact subtracts: zero force there."""
        # in its starting shape no vertex may reach its own membrane beyond its ring: a range that does pushes
        # the membrane apart along itself (in-plane forces from the next ring of triangles), not a fold
        hits, rmin = add_self_repulsion(self.a.x, self.a.triangles, self.ring_start, self.ring, law.law,
                                        *law.kernel_params(), self.r_cut, self.force_at_cut, np.zeros_like(self.a.x))
        if hits:
            u = context.units
            raise SceneError(context.path("contact", "r_cut"), cfg.r_cut,
                             f"reaches the {cfg.membrane} membrane's own triangles beyond each vertex's ring in its "
                             f"starting shape ({hits} vertices, the closest at {u.from_lattice(rmin, 'length'):.3g} m): "
                             f"use less than that or raise excluded_rings (now {cfg.excluded_rings}): the range must be shorter "
                             f"than the distance to the triangles beyond the ring, about {cfg.excluded_rings} edges")

    def add_forces(self, sim=None):
        law, (c0, c1, c2) = self.law.law, self.law.kernel_params()
        if not np.isfinite(self.a.x).all():
            raise SimulationError(blown_up_message(self.a, self.a, self.units, sim), BLEW_UP)
        self.pairs, rmin = add_self_repulsion(self.a.x, self.a.triangles, self.ring_start, self.ring, law, c0, c1,
                                              c2, self.r_cut, self.force_at_cut, self.a.f)
        if self.pairs < 0:
            raise SimulationError(blown_up_message(self.a, self.a, self.units, sim), BLEW_UP)
        self.closest = rmin


def make_self_contact(cfg: SelfContactConfig, context):
    return SelfRepulsion(cfg, context)
