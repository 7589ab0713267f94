"""Signed distance to the walls as numba kernels: planar walls plus polygons extruded along z.

A geometry describes its walls as a ``WallShape``: planes ``(axis, offset, sign)`` with distance
``sign * (p[axis] - offset)``, and closed polygons in the x-y plane (solid inside), periodic in x with
``period``. The distance is the minimum over all of them, positive in the fluid (SI, m). Gradients are
central differences of the same function, so the wall force points along -grad U exactly where the
distance is smooth.
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _distance(px, py, pz, planes, segments, period):
    d = math.inf
    p = (px, py, pz)
    for k in range(planes.shape[0]):
        dk = planes[k, 2] * (p[int(planes[k, 0])] - planes[k, 1])
        if dk < d:
            d = dk
    if segments.shape[0] == 0:
        return d
    x = px % period if period > 0.0 else px
    # polygons: segments (ax, ay, bx, by, polygon index), consecutive per polygon
    poly = -1.0
    dp = math.inf
    inside = False
    for s in range(segments.shape[0]):
        if segments[s, 4] != poly:
            if poly >= 0.0:
                val = -dp if inside else dp
                if val < d:
                    d = val
            poly = segments[s, 4]
            dp = math.inf
            inside = False
        ax, ay, bx, by = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
        ex, ey = bx - ax, by - ay
        ll = ex * ex + ey * ey
        t = ((x - ax) * ex + (py - ay) * ey) / ll if ll > 0.0 else 0.0
        t = min(1.0, max(0.0, t))
        qx, qy = ax + t * ex - x, ay + t * ey - py
        dd = math.sqrt(qx * qx + qy * qy)
        if dd < dp:
            dp = dd
        if (ay > py) != (by > py):
            if x < ex * (py - ay) / (ey + 1e-300) + ax:
                inside = not inside
    val = -dp if inside else dp
    if val < d:
        d = val
    return d


@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def signed_distances(points, planes, segments, period, out):
    for i in numba.prange(points.shape[0]):
        out[i] = _distance(points[i, 0], points[i, 1], points[i, 2], planes, segments, period)


@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def add_wall_repulsion(x, origin, dx, planes, segments, period, strength, exponent, cutoff, floor, h,
                       force_scale, force):
    """Eq. 26 of the study: U = a d^-n for d < r_cut, d the distance of a vertex to the nearest wall; the
    force n a d^-(n+1) along grad d is added to ``force`` (times ``force_scale``: SI -> lattice); closer
    than ``floor`` the force keeps its value at the floor. ``x`` in lattice coordinates, origin/dx/cutoff/
    floor/h in m. Returns the smallest distance seen (m)."""
    dist = np.empty(x.shape[0])
    for i in numba.prange(x.shape[0]):
        px = origin[0] + dx * x[i, 0]
        py = origin[1] + dx * x[i, 1]
        pz = origin[2] + dx * x[i, 2]
        d = _distance(px, py, pz, planes, segments, period)
        dist[i] = d
        if d >= cutoff:
            continue
        gx = (_distance(px + h, py, pz, planes, segments, period)
              - _distance(px - h, py, pz, planes, segments, period)) / (2 * h)
        gy = (_distance(px, py + h, pz, planes, segments, period)
              - _distance(px, py - h, pz, planes, segments, period)) / (2 * h)
        gz = (_distance(px, py, pz + h, planes, segments, period)
              - _distance(px, py, pz - h, planes, segments, period)) / (2 * h)
        r = max(d, floor)
        mag = force_scale * exponent * strength * r ** (-exponent - 1.0)
        force[i, 0] += mag * gx
        force[i, 1] += mag * gy
        force[i, 2] += mag * gz
    return dist.min()


class WallShape:
    """The walls of a geometry for the kernels above (see the module docstring)."""

    def __init__(self, planes=(), polygons=(), period: float = 0.0):
        self.planes = np.asarray(planes, dtype=np.float64).reshape(-1, 3)
        segs = []
        for k, poly in enumerate(polygons):
            n = len(poly)
            for j in range(n):
                (ax, ay), (bx, by) = poly[j], poly[(j + 1) % n]
                segs.append((ax, ay, bx, by, float(k)))
        self.segments = np.asarray(segs, dtype=np.float64).reshape(-1, 5)
        self.period = float(period)

    def signed_distance(self, points) -> np.ndarray:
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
        out = np.empty(p.shape[0])
        signed_distances(p, self.planes, self.segments, self.period, out)
        return out
