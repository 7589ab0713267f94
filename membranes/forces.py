"""Spring-network membrane forces (the study's Eq. 7-11), numba kernels over flat arrays.

All kernels *add* into ``force`` [N, 3]. The membrane model calls add_stretching, add_bending and the fused
add_area_and_volume; add_local_area, add_global_area and add_volume are the same terms one at a time,
the references the fused pass is tested against. Every term conserves linear momentum exactly (the forces of one
edge, triangle or wing sum to zero):

* stretching (Eq. 7): F_A = k_s kappa(lambda) (l - l0) n_AB, neo-Hookean kappa(lambda) =
  (lambda^0.5 + lambda^-2.5)/(lambda + lambda^-3); kappa = 1 gives linear springs;
* local area (Eq. 8): the centroid form used by later OIF work (Jancigova et al.), which conserves momentum:
  F_i = -k_al (dS/S0) S0 m_i / sum_j |m_j|^2, with m_i the vector from the triangle's centroid to vertex i
  (the published form with unit vectors w_A does not sum to zero on non-equilateral triangles);
* global area (Eq. 9): F = -AREA_CONVENTION grad E, E = k_ag (S - S0)^2 / (2 S0);

The two area terms (Eq. 8-9) share one convention, the study's platform's (ESPResSo 4.1.4's OIF): each
force is AREA_CONVENTION = 1/2 times the gradient of its quadratic energy E = k (S - S0)^2 / (2 S0). For
the local term this holds to first order in the strain and exactly in virtual work: under a uniform
dilation x -> (1 + s) x, sum_i F_i . x_i = -k_al (A - A0) for each triangle, where the exact gradient
would give -2 k_al (A - A0) A / A0. For the global term it holds exactly. So a sphere inflated by an
areal strain e feels the tension k e / 2 from each term (membranes.model.macroscopic_moduli: K has
k_al / 2 and k_ag / 2).
* bending (Eq. 10): F = -grad E, E = k_b/2 sum_edges (theta - theta0)^2 over the dihedral angles
  (the energy-consistent form of Eq. 10), except on sliver triangles (a tip closer to the hinge than 0.1
  times its length), whose gradient is bounded: unbounded, it flung single vertices through the wall;
* volume (Eq. 11): F = -grad E, E = k_v (V - V0)^2 / (2 V0); grad V = sum over triangles of
  (x_j x x_k)/6, i.e. Eq. 11's S n/3 per vertex.
"""
from __future__ import annotations

import math

import numba
import numpy as np


SLIVER = 0.1
"""Bending: tip heights below SLIVER x the hinge length count as that height (see _edges_and_wings)."""

AREA_CONVENTION = 0.5
"""The area forces (Eq. 8-9) are this times the gradient of E = k (S - S0)^2 / (2 S0): OIF's convention in
ESPResSo 4.1.4, the study's platform (its global-area force on a dilated sphere is half the exact gradient)."""


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


_ATAN_P = (-8.750608600031904122785e-01, -1.615753718733365076637e+01, -7.500855792314704667340e+01,
           -1.228866684490136173410e+02, -6.485021904942025371773e+01)
_ATAN_Q = (2.485846490142306297962e+01, 1.650270098316988542046e+02, 4.328810604912902668951e+02,
           4.853903996359136964868e+02, 1.945506571482613964425e+02)
"""atan(u) = u + u z P(z)/Q(z), z = u^2, |u| <= tan(pi/8): the rational approximation of Moshier's Cephes
library (atan.c; P of degree 4, Q monic of degree 5), relative error about 2e-16 there."""

TAN_PI_8 = 0.41421356237309504880

SEAM = 1e-12
"""``dihedral_change`` takes the two-angle form for angles within this of +-pi (rad): far above the rounding of
theta0 + d, so both forms put the angle on the same side of the seam."""


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def _atan_reduced(t):
    """atan(t) for |t| <= tan(pi/8): _ATAN_P/_ATAN_Q."""
    z = t * t
    p = (((_ATAN_P[0] * z + _ATAN_P[1]) * z + _ATAN_P[2]) * z + _ATAN_P[3]) * z + _ATAN_P[4]
    q = ((((z + _ATAN_Q[0]) * z + _ATAN_Q[1]) * z + _ATAN_Q[2]) * z + _ATAN_Q[3]) * z + _ATAN_Q[4]
    return t + t * z * p / q


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def dihedral_atan2(y, x):
    """atan2(y, x) in (-pi, pi] within 3 ulp of libm's, for the dihedral angle of Eq. 10: 10 ns against libm's
    31 ns alone on this machine (tests/unit/test_membrane_forces.py checks it against math.atan2). The ratio
    of the smaller to the larger of |y|, |x| lies in [0, 1]; above tan(pi/8) it is shifted by pi/4
    (atan t = pi/4 + atan((t - 1)/(t + 1))), then _ATAN_P/_ATAN_Q, then the octant. The sign of a zero is not
    read (atan2(-0, -1) gives +pi)."""
    ay, ax = abs(y), abs(x)
    swap = ay > ax
    if swap:
        t = ax / ay
    else:
        t = ay / ax if ax > 0.0 else 0.0
    base, tail = 0.0, 0.0
    if t > TAN_PI_8:
        t = (t - 1.0) / (t + 1.0)
        base, tail = 0.78539816339744830962, 3.061616997868383e-17    # pi/4 as a double, and the rest of it
    r = base + (_atan_reduced(t) + tail)
    if swap:
        r = 1.57079632679489661923 - r
    if x < 0.0:
        r = 3.14159265358979323846 - r
    return -r if y < 0.0 else r


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def dihedral_change(y, x, theta0, cos0, sin0):
    """theta - theta0 for the dihedral angle theta = atan2(y, x) of Eq. 10, with (cos0, sin0) those of theta0.
    Near the reference shape, (x, y) turned back by theta0 lies within pi/8 of the positive x axis, and the
    difference is one reduced arctangent of that turned vector (no octant search): the cell's bending pass
    229-246 -> 216-222 us on one thread. Otherwise, or where theta0 + the difference comes within SEAM of +-pi
    (where the two-angle form may take the angle on the other side of the seam), the difference of the two
    angles, as before, never wrapped (the two agree to rounding: 2e-15 rad in the tests). The near path is
    inlined; the far one calls ``dihedral_atan2``, which is not (inlined too, ``add_bending`` compiled in
    2.6-2.7 s instead of 1.6 s; with neither inlined it ran no faster than before)."""
    yr = y * cos0 - x * sin0
    xr = x * cos0 + y * sin0
    if xr > 0.0 and abs(yr) <= TAN_PI_8 * xr:
        d = _atan_reduced(yr / xr)
        if abs(theta0 + d) <= 3.14159265358979323846 - SEAM:
            return d
    return dihedral_atan2(y, x) - theta0


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def stretching_factor(l, l0, neo_hookean):
    """kappa(lambda) (l - l0) / l of Eq. 7, lambda = l / l0, with the neo-Hookean kappa(lambda) =
    (lambda^0.5 + lambda^-2.5)/(lambda + lambda^-3) written with numerator and denominator multiplied by
    lambda^3: sqrt(lambda) (lambda^3 + 1)/(lambda^4 + 1) (the same value to 7e-16), and its division merged with
    the one by l: one root and two divisions per edge instead of three (the cell's stretching pass 82-85 -> 70-73
    us on one thread; the merged denominator overflows beyond lambda ~ 1e61, a state the membrane check has long
    failed); kappa = 1 (linear springs) without ``neo_hookean``."""
    if not neo_hookean:
        return (l - l0) / l
    lam = l / l0
    l2 = lam * lam
    return math.sqrt(lam) * (l2 * lam + 1.0) * (l - l0) / ((l2 * l2 + 1.0) * l)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _stretching(x, edges, l0, ks, neo_hookean, force, lo, hi):
    for e in range(lo, hi):
        a, b = edges[e, 0], edges[e, 1]
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        l = math.sqrt(dx * dx + dy * dy + dz * dz)
        f = ks * stretching_factor(l, l0[e], neo_hookean)
        force[a, 0] += f * dx
        force[a, 1] += f * dy
        force[a, 2] += f * dz
        force[b, 0] -= f * dx
        force[b, 1] -= f * dy
        force[b, 2] -= f * dz


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_stretching(x, edges, l0, ks, neo_hookean, force):
    """Eq. 7 on every edge."""
    _stretching(x, edges, l0, ks, neo_hookean, force, 0, edges.shape[0])


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def surface_area(x, tri):
    return surface_and_volume(x, tri)[0]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def volume(x, tri):
    return surface_and_volume(x, tri)[1]


@numba.njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})    # no nnan: the guard below
def volume_centroid(x, tri):
    """The centroid (x, y, z) of the volume a closed mesh encloses: the sum over the triangles of the signed
    tetrahedra each makes with a point p (the vertex mean, for round-off), their volumes times their centroids
    (p + x_i + x_j + x_k) / 4, over the total. It is not the vertex mean, which counts where the vertices crowd
    (on the walls in the slit). NaN where the mesh encloses no positive volume. (Scalars and a tuple, the
    cross product written out: 0.4 s to compile, against 1.1 s with arrays and the inlined _cross.)"""
    n = x.shape[0]
    px = py = pz = 0.0
    for i in range(n):
        px += x[i, 0]
        py += x[i, 1]
        pz += x[i, 2]
    px /= n
    py /= n
    pz /= n
    total = 0.0
    mx = my = mz = 0.0
    for t in range(tri.shape[0]):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        ax, ay, az = x[i, 0] - px, x[i, 1] - py, x[i, 2] - pz
        bx, by, bz = x[j, 0] - px, x[j, 1] - py, x[j, 2] - pz
        cx, cy, cz = x[k, 0] - px, x[k, 1] - py, x[k, 2] - pz
        v6 = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)   # 6 x its volume
        total += v6
        mx += v6 * (ax + bx + cx)
        my += v6 * (ay + by + cy)
        mz += v6 * (az + bz + cz)
    if not total > 0.0:
        return math.nan, math.nan, math.nan
    s = 4.0 * total
    return px + mx / s, py + my / s, pz + mz / s


@numba.njit(cache=True, error_model="numpy")
def triangle_area(x, i, j, k):
    """Area of the triangle (i, j, k) of the positions ``x``: half the norm of its edges' cross product (exact
    arithmetic, no fastmath: the areal strain below and the pore model's read the same bits)."""
    ax = x[j, 0] - x[i, 0]
    ay = x[j, 1] - x[i, 1]
    az = x[j, 2] - x[i, 2]
    bx = x[k, 0] - x[i, 0]
    by = x[k, 1] - x[i, 1]
    bz = x[k, 2] - x[i, 2]
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)


@numba.njit(cache=True, error_model="numpy")
def areal_strain(x, tri, area0, out):
    """Per-triangle areal strain eps_A = (A - A0)/A0 into ``out`` (the strain of the study's Eq. 20-21; the
    pore model computes it with the same ``triangle_area``)."""
    for t in range(tri.shape[0]):
        out[t] = triangle_area(x, tri[t, 0], tri[t, 1], tri[t, 2]) / area0[t] - 1.0


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_bending(x, wings, theta0, turn0, kb, force):
    """Eq. 10 as F = -grad of k_b/2 (theta - theta0)^2 per wing (a, b, c, d): edge a-b, tips c and d.

    Gradient of the dihedral angle from the standard formula (e.g. Bridson et al. 2003): with
    e = b - a, n1 = (b - a) x (c - a), n2 = (a - b) x (d - b),
    dtheta/dc = -|e| n1/|n1|^2, dtheta/dd = -|e| n2/|n2|^2,
    dtheta/da = -((c - b).e/|e|) n1/|n1|^2 - ((d - b).e/|e|) n2/|n2|^2, and dtheta/db = -(sum of the others).
    ``turn0`` [E, 2]: cos and sin of ``theta0`` (ReferenceGeometry.dihedral_turn; ``dihedral_change``).
    """
    _edges_and_wings(x, wings, theta0, 0.0, False, theta0, turn0, kb, force, 0, wings.shape[0])  # no springs:
    # l0 is not read (theta0 stands in for its type)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _edges_and_wings(x, wings, l0, ks, neo_hookean, theta0, turn0, kb, force, lo, hi):
    """Stretching (Eq. 7) and bending (Eq. 10) of the edges lo..hi-1 in one pass: wing w is edge w of the mesh
    (``wings[:, :2]`` are the edges, membranes.mesh._topology), so both terms share the edge vector, its length
    and the loads and stores of a and b. The same forces as ``_stretching`` + the bending alone (``add_bending``,
    this pass with ks = 0) to rounding. The
    indices are unsigned: numba's select for a negative index is skipped (the study's cell, one thread, the
    two passes 310 -> 297 us). Both the threaded kernel and the one-thread path (``add_edges_and_wings``) call it."""
    for w in range(lo, hi):
        a, b = np.uint64(wings[w, 0]), np.uint64(wings[w, 1])
        ex, ey, ez = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        el = math.sqrt(ex * ex + ey * ey + ez * ez)
        fsx, fsy, fsz = 0.0, 0.0, 0.0
        if ks != 0.0:
            fs = ks * stretching_factor(el, l0[w], neo_hookean)
            fsx, fsy, fsz = fs * ex, fs * ey, fs * ez
        if kb == 0.0:
            force[a, 0] += fsx
            force[a, 1] += fsy
            force[a, 2] += fsz
            force[b, 0] -= fsx
            force[b, 1] -= fsy
            force[b, 2] -= fsz
            continue
        c, d = np.uint64(wings[w, 2]), np.uint64(wings[w, 3])
        n1x, n1y, n1z = _cross(ex, ey, ez, x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2])
        n2x, n2y, n2z = _cross(-ex, -ey, -ez, x[d, 0] - x[b, 0], x[d, 1] - x[b, 1], x[d, 2] - x[b, 2])
        crx, cry, crz = _cross(n1x, n1y, n1z, n2x, n2y, n2z)
        change = dihedral_change((crx * ex + cry * ey + crz * ez) / el, n1x * n2x + n1y * n2y + n1z * n2z,
                                 theta0[w], turn0[w, 0], turn0[w, 1])
        # |n|/|e| is the height of a tip above the edge: the gradient grows as 1/height. A sliver triangle
        # (height below SLIVER x |e|) would get an unbounded kick, so its height is floored there; the
        # forces of the wing still sum to zero.
        hmin = SLIVER * el * el
        n1sq = max(n1x * n1x + n1y * n1y + n1z * n1z, hmin * hmin)
        n2sq = max(n2x * n2x + n2y * n2y + n2z * n2z, hmin * hmin)
        gcx, gcy, gcz = -el * n1x / n1sq, -el * n1y / n1sq, -el * n1z / n1sq
        gdx, gdy, gdz = -el * n2x / n2sq, -el * n2y / n2sq, -el * n2z / n2sq
        t1 = ((x[c, 0] - x[b, 0]) * ex + (x[c, 1] - x[b, 1]) * ey + (x[c, 2] - x[b, 2]) * ez) / el
        t2 = ((x[d, 0] - x[b, 0]) * ex + (x[d, 1] - x[b, 1]) * ey + (x[d, 2] - x[b, 2]) * ez) / el
        gax = -(t1 * n1x / n1sq + t2 * n2x / n2sq)
        gay = -(t1 * n1y / n1sq + t2 * n2y / n2sq)
        gaz = -(t1 * n1z / n1sq + t2 * n2z / n2sq)
        fac = -kb * change
        force[a, 0] += fac * gax + fsx
        force[a, 1] += fac * gay + fsy
        force[a, 2] += fac * gaz + fsz
        force[c, 0] += fac * gcx
        force[c, 1] += fac * gcy
        force[c, 2] += fac * gcz
        force[d, 0] += fac * gdx
        force[d, 1] += fac * gdy
        force[d, 2] += fac * gdz
        force[b, 0] -= fac * (gax + gcx + gdx) + fsx
        force[b, 1] -= fac * (gay + gcy + gdy) + fsy
        force[b, 2] -= fac * (gaz + gcz + gdz) + fsz


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_edges_and_wings(x, wings, l0, ks, neo_hookean, theta0, turn0, kb, force):
    """Eq. 7 and Eq. 10 on every edge in one pass (``_edges_and_wings``; the one-thread path of the membrane
    model). ``wings[:, :2]`` must be the edges ``l0`` belongs to, as every ``Mesh`` has them."""
    _edges_and_wings(x, wings, l0, ks, neo_hookean, theta0, turn0, kb, force, np.int64(0), wings.shape[0])


@numba.njit(cache=True, error_model="numpy")        # no fastmath: it would assume the NaNs this looks for away
def integrity(x, v, edges, l0, max_stretch):
    """One pass for the membrane checks (MembraneModel.violations): (every position finite, the largest vertex
    speed (NaN if a velocity is not finite), the number of edges longer than ``max_stretch`` x their rest
    length ``l0``, the largest l / l0). Numpy took 1.4 ms per check of the study's cell and nucleus for this."""
    for i in range(x.shape[0]):
        if not (math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])):
            return False, math.nan, 0, math.nan
    s2 = 0.0
    for i in range(v.shape[0]):
        q = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
        if not math.isfinite(q):
            s2 = math.nan
            break
        s2 = max(s2, q)
    over = 0
    lam_max = 0.0
    for e in range(edges.shape[0]):
        a, b = edges[e, 0], edges[e, 1]
        dx, dy, dz = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        lam = math.sqrt(dx * dx + dy * dy + dz * dz) / l0[e]
        if lam > max_stretch:
            over += 1
        lam_max = max(lam_max, lam)
    return True, math.sqrt(s2), over, lam_max


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def surface_and_volume(x, tri):
    """Total area and enclosed volume in one pass. The range starts at an int64 zero, not the literal 0: numba
    would compile _area_and_six_volumes once more for a literal (0.5 s of a first run), beside the threaded
    kernel's int64 bounds."""
    s, v6 = _area_and_six_volumes(x, tri, np.int64(0), tri.shape[0])
    return s, v6 / 6.0


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _area_and_six_volumes(x, tri, lo, hi):
    """(area, 6 x the signed volume) of the triangles lo..hi-1: their sums over a closed mesh give S and 6 V."""
    s = 0.0
    v = 0.0
    for t in range(lo, hi):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        cx, cy, cz = _cross(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2],
                            x[k, 0] - x[i, 0], x[k, 1] - x[i, 1], x[k, 2] - x[i, 2])
        s += 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)
        # x_i . (x_j x x_k) = x_i . ((x_j - x_i) x (x_k - x_i))
        v += x[i, 0] * cx + x[i, 1] * cy + x[i, 2] * cz
    return s, v


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_area_and_volume(x, tri, area0, kal, s0, kag, v0, kv, force):
    """Local area (Eq. 8), global area (Eq. 9) and volume (Eq. 11) in one pass over the triangles.

    Same forces as add_local_area + add_global_area + add_volume; returns (S, V) before the move.
    """
    s, v = surface_and_volume(x, tri)
    cg = -AREA_CONVENTION * kag * (s - s0) / s0 * 0.5    # 0.5: grad A = 0.5 n x (opposite edge)
    cv = -kv * (v - v0) / v0 / 6.0
    _area_and_volume(x, tri, area0, kal, cg, cv, force, np.int64(0), tri.shape[0])
    return s, v


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _area_and_volume(x, tri, area0, kal, cg, cv, force, lo, hi):
    for t in range(lo, hi):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        ax, ay, az = x[i, 0], x[i, 1], x[i, 2]
        bx, by, bz = x[j, 0], x[j, 1], x[j, 2]
        qx, qy, qz = x[k, 0], x[k, 1], x[k, 2]
        nx, ny, nz = _cross(bx - ax, by - ay, bz - az, qx - ax, qy - ay, qz - az)
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        area = 0.5 * nn
        inv = 1.0 / nn
        ux, uy, uz = nx * inv, ny * inv, nz * inv
        # local area, centroid form
        gx = (ax + bx + qx) / 3.0
        gy = (ay + by + qy) / 3.0
        gz = (az + bz + qz) / 3.0
        m2 = ((ax - gx) ** 2 + (ay - gy) ** 2 + (az - gz) ** 2 + (bx - gx) ** 2 + (by - gy) ** 2
              + (bz - gz) ** 2 + (qx - gx) ** 2 + (qy - gy) ** 2 + (qz - gz) ** 2)
        cl = -kal * (area - area0[t]) / m2
        # per vertex: local + global (0.5 n x opposite edge) + volume (x_q x x_r / 6)
        for p, q, r in ((i, j, k), (j, k, i), (k, i, j)):
            ex, ey, ez = x[r, 0] - x[q, 0], x[r, 1] - x[q, 1], x[r, 2] - x[q, 2]
            ax2, ay2, az2 = _cross(ux, uy, uz, ex, ey, ez)
            vx, vy, vz = _cross(x[q, 0], x[q, 1], x[q, 2], x[r, 0], x[r, 1], x[r, 2])
            force[p, 0] += cl * (x[p, 0] - gx) + cg * ax2 + cv * vx
            force[p, 1] += cl * (x[p, 1] - gy) + cg * ay2 + cv * vy
            force[p, 2] += cl * (x[p, 2] - gz) + cg * az2 + cv * vz


@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def winding_numbers(points, x, tri, out):
    """Generalised winding number of each point with respect to the closed mesh (x, tri): 1 inside,
    0 outside (the sum of the triangles' signed solid angles, Van Oosterom & Strackee 1983, over 4 pi)."""
    for p in numba.prange(points.shape[0]):
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        total = 0.0
        for t in range(tri.shape[0]):
            ax, ay, az = x[tri[t, 0], 0] - px, x[tri[t, 0], 1] - py, x[tri[t, 0], 2] - pz
            bx, by, bz = x[tri[t, 1], 0] - px, x[tri[t, 1], 1] - py, x[tri[t, 1], 2] - pz
            cx, cy, cz = x[tri[t, 2], 0] - px, x[tri[t, 2], 1] - py, x[tri[t, 2], 2] - pz
            la = math.sqrt(ax * ax + ay * ay + az * az)
            lb = math.sqrt(bx * bx + by * by + bz * bz)
            lc = math.sqrt(cx * cx + cy * cy + cz * cz)
            kx, ky, kz = _cross(bx, by, bz, cx, cy, cz)
            det = ax * kx + ay * ky + az * kz
            den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb
                   + (bx * cx + by * cy + bz * cz) * la)
            total += 2.0 * math.atan2(det, den)
        out[p] = total / (4.0 * math.pi)


@numba.njit(cache=True, error_model="numpy")       # called, not inlined in numba's IR: 0.44 s less to compile
def _claims(x, p, q, r, py, pz):
    """Whether the point's projection (py, pz) lies on triangle (p, q, r)'s side of its edge p-q (r the third
    vertex). The edge function is computed with the edge's vertices in index order, so the two triangles that
    share the edge get the same number. A point on the edge's line (exactly: a ray through an edge or a vertex)
    is decided as if it were moved by (d, d^2) with d -> 0+, the same small move for every triangle (a
    symbolic perturbation), so it lies inside exactly one triangle of each sheet of the surface whatever
    the vertex numbering."""
    a, b = (p, q) if p < q else (q, p)
    dy, dz = x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    e = dy * (pz - x[a, 2]) - dz * (py - x[a, 1])
    if e == 0.0:                      # e is linear in the point: de/dpy = -dz, de/dpz = dy
        e = -dz if dz != 0.0 else dy
    s = dy * (x[r, 2] - x[a, 2]) - dz * (x[r, 1] - x[a, 1])
    return (e > 0.0) == (s > 0.0)


@numba.njit(cache=True, error_model="numpy")
def crossing_numbers(points, x, tri, out):
    """The winding number of each point with respect to the closed, outward-oriented mesh (x, tri), as the
    signed count of the mesh's crossings of the ray from the point along +x: +1 where the ray leaves through a
    triangle (normal's x > 0), -1 where it enters. For a closed mesh it is the integer ``winding_numbers``
    gives (1 inside, 0 outside, 2 where a fold covers a point twice), except for points on the surface (rays
    through an edge or a vertex are counted once: ``_claims``). The
    triangles are binned by their projections on the y-z plane, so a point tests the few whose projection
    can hold it: O(points + triangles) instead of O(points x triangles)."""
    nt = tri.shape[0]
    ylo, yhi, zlo, zhi = np.inf, -np.inf, np.inf, -np.inf
    for v in range(x.shape[0]):
        ylo, yhi = min(ylo, x[v, 1]), max(yhi, x[v, 1])
        zlo, zhi = min(zlo, x[v, 2]), max(zhi, x[v, 2])
    g = max(1, int(math.sqrt(nt) / 2.0))
    hy = (yhi - ylo) / g if yhi > ylo else 1.0
    hz = (zhi - zlo) / g if zhi > zlo else 1.0
    box = np.empty((nt, 4), np.int64)
    count = np.zeros(g * g + 1, np.int64)
    for t in range(nt):
        a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
        y0 = min(x[a, 1], x[b, 1], x[c, 1])
        y1 = max(x[a, 1], x[b, 1], x[c, 1])
        z0 = min(x[a, 2], x[b, 2], x[c, 2])
        z1 = max(x[a, 2], x[b, 2], x[c, 2])
        box[t, 0] = min(g - 1, int((y0 - ylo) / hy))
        box[t, 1] = min(g - 1, int((y1 - ylo) / hy))
        box[t, 2] = min(g - 1, int((z0 - zlo) / hz))
        box[t, 3] = min(g - 1, int((z1 - zlo) / hz))
        for i in range(box[t, 0], box[t, 1] + 1):
            for j in range(box[t, 2], box[t, 3] + 1):
                count[i * g + j + 1] += 1
    for k in range(g * g):
        count[k + 1] += count[k]
    fill = count[:-1].copy()
    members = np.empty(count[g * g], np.int64)
    for t in range(nt):
        for i in range(box[t, 0], box[t, 1] + 1):
            for j in range(box[t, 2], box[t, 3] + 1):
                members[fill[i * g + j]] = t
                fill[i * g + j] += 1
    for n in range(points.shape[0]):
        px, py, pz = points[n, 0], points[n, 1], points[n, 2]
        w = 0
        if ylo <= py <= yhi and zlo <= pz <= zhi:
            cell = min(g - 1, int((py - ylo) / hy)) * g + min(g - 1, int((pz - zlo) / hz))
            for m in range(count[cell], count[cell + 1]):
                t = members[m]
                a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
                if not (_claims(x, a, b, c, py, pz) and _claims(x, b, c, a, py, pz) and _claims(x, c, a, b, py, pz)):
                    continue
                nx, ny, nz = _cross(x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2],
                                    x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2])
                if nx == 0.0:
                    continue
                hit = x[a, 0] - (ny * (py - x[a, 1]) + nz * (pz - x[a, 2])) / nx
                if hit > px:
                    w += 1 if nx > 0.0 else -1
        out[n] = w


@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def add_internal_forces(x, edges, l0, ks, neo_hookean, tri, area0, kal, s0, kag, v0, kv, wings, theta0, turn0,
                        kb, force, buffers):
    """All of Eq. 7-11 on ``buffers.shape[0]`` threads: each thread adds a share of the edges, triangles
    and wings into its own buffer [N, 3]; the buffers are then summed into ``force``. Same forces as
    add_stretching + add_area_and_volume + add_bending (up to rounding).

    The threads first add the stretching and bending (``_edges_and_wings``: wing w is edge w, so ``edges`` is
    not read) and sum their share of the area and volume; the area and volume terms, which need the totals,
    follow. The totals' serial pass took 54 of the 400 us of the study's cell and nucleus on two threads."""
    nt = buffers.shape[0]
    ntri, nw = tri.shape[0], wings.shape[0]
    partial = np.empty((nt, 2))
    for t in numba.prange(nt):
        buf = buffers[t]
        buf[:, :] = 0.0
        partial[t, 0], partial[t, 1] = _area_and_six_volumes(x, tri, t * ntri // nt, (t + 1) * ntri // nt)
        if ks != 0.0 or kb != 0.0:
            _edges_and_wings(x, wings, l0, ks, neo_hookean, theta0, turn0, kb, buf, t * nw // nt, (t + 1) * nw // nt)
    s, v = 0.0, 0.0
    for t in range(nt):                 # in order: the totals never depend on which thread ran which share
        s += partial[t, 0]
        v += partial[t, 1]
    v /= 6.0
    cg = -AREA_CONVENTION * kag * (s - s0) / s0 * 0.5    # 0.5: grad A = 0.5 n x (opposite edge)
    cv = -kv * (v - v0) / v0 / 6.0
    for t in numba.prange(nt):
        _area_and_volume(x, tri, area0, kal, cg, cv, buffers[t], t * ntri // nt, (t + 1) * ntri // nt)
    for t in range(nt):                 # serial: a third threaded loop compiled 1.6-2.6 s longer
        buf = buffers[t]
        for i in range(x.shape[0]):
            force[i, 0] += buf[i, 0]
            force[i, 1] += buf[i, 1]
            force[i, 2] += buf[i, 2]


# --------------------------------------------------------------------------------------------------
# Continuum in-plane laws on each triangle (a constant-strain finite element), instead of edge springs.
#
# For a triangle with reference edge vectors e1, e2 and current edge vectors a, b (from its first vertex),
# the reference metric G = [[e1.e1, e1.e2], [e1.e2, e2.e2]] and the current one g (the same of a, b) give the
# invariants of the in-plane right Cauchy-Green tensor C = G^-1 g: S = tr(G^-1 g) = l1^2 + l2^2 and
# P = det g / det G = l1^2 l2^2 (l1, l2 the principal stretches). A strain energy per reference area W(S, P)
# gives the vertex forces -A0 dW/dx exactly (no discretisation error for a homogeneous deformation):
#   neo-Hookean  W = G_s/2 (S + 1/P - 3)                                  (Barthes-Biesel et al., JFM 460, 211, 2002)
#   Skalak       W = G_s/4 (I1^2 + 2 I1 - 2 I2 + C I2^2), I1 = S - 2, I2 = P - 1   (Skalak et al., Biophys. J. 13, 245, 1973)
# Their principal tensions in uniaxial tension are T1/G_s = (l1^3 - 1)/l1^1.5 (neo-Hookean) and
# (l1/l2) [l1^2 - 1 + C l2^2 (l1^2 l2^2 - 1)] (Skalak); tests/unit/test_membrane_laws.py checks both.

NEO_HOOKEAN, SKALAK = 0, 1
"""Ids of the in-plane laws of ``add_in_plane_law``."""


def inverse_reference_metric(x, tri) -> np.ndarray:
    """[t, 3] (h11, h12, h22) of G^-1 for every triangle of the reference positions ``x`` (see above)."""
    x = np.asarray(x, np.float64)
    e1 = x[tri[:, 1]] - x[tri[:, 0]]
    e2 = x[tri[:, 2]] - x[tri[:, 0]]
    g11, g12, g22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    det = g11 * g22 - g12 * g12
    return np.ascontiguousarray(np.stack([g22 / det, -g12 / det, g11 / det], axis=1))


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_in_plane_law(x, tri, h, area0, gs, c, law, force):
    """Vertex forces -A0 dW/dx of the in-plane law ``law`` (NEO_HOOKEAN or SKALAK, area-dilation parameter
    ``c``) with shear modulus ``gs`` on every triangle; ``h`` from inverse_reference_metric, ``area0`` the
    reference areas. Returns the strain energy."""
    energy = 0.0
    for t in range(tri.shape[0]):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        ax, ay, az = x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2]
        bx, by, bz = x[k, 0] - x[i, 0], x[k, 1] - x[i, 1], x[k, 2] - x[i, 2]
        g11 = ax * ax + ay * ay + az * az
        g12 = ax * bx + ay * by + az * bz
        g22 = bx * bx + by * by + bz * bz
        h11, h12, h22 = h[t, 0], h[t, 1], h[t, 2]
        deth = h11 * h22 - h12 * h12
        s = h11 * g11 + 2.0 * h12 * g12 + h22 * g22
        p = (g11 * g22 - g12 * g12) * deth
        if law == SKALAK:
            i1, i2 = s - 2.0, p - 1.0
            energy += area0[t] * 0.25 * gs * (i1 * i1 + 2.0 * i1 - 2.0 * i2 + c * i2 * i2)
            w_s = 0.5 * gs * (i1 + 1.0)
            w_p = 0.5 * gs * (c * i2 - 1.0)
        else:
            energy += area0[t] * 0.5 * gs * (s + 1.0 / p - 3.0)
            w_s = 0.5 * gs
            w_p = -0.5 * gs / (p * p)
        # dS/da = 2 (h11 a + h12 b), dS/db = 2 (h12 a + h22 b); dP/da = 2 det(h) (g22 a - g12 b),
        # dP/db = 2 det(h) (g11 b - g12 a)
        ca_a = -2.0 * area0[t] * (w_s * h11 + w_p * deth * g22)
        ca_b = -2.0 * area0[t] * (w_s * h12 - w_p * deth * g12)
        cb_a = -2.0 * area0[t] * (w_s * h12 - w_p * deth * g12)
        cb_b = -2.0 * area0[t] * (w_s * h22 + w_p * deth * g11)
        fax, fay, faz = ca_a * ax + ca_b * bx, ca_a * ay + ca_b * by, ca_a * az + ca_b * bz
        fbx, fby, fbz = cb_a * ax + cb_b * bx, cb_a * ay + cb_b * by, cb_a * az + cb_b * bz
        force[j, 0] += fax
        force[j, 1] += fay
        force[j, 2] += faz
        force[k, 0] += fbx
        force[k, 1] += fby
        force[k, 2] += fbz
        force[i, 0] -= fax + fbx
        force[i, 1] -= fay + fby
        force[i, 2] -= faz + fbz
    return energy
