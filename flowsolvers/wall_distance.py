"""Signed distance to the walls as numba kernels: planar walls plus polygons extruded along z.

A geometry describes its walls as a ``WallShape``: planes ``(axis, offset, sign)`` with distance
``sign * (p[axis] - offset)``, and closed polygons in the x-y plane extruded along z, or in the x-z plane
extruded along y (solid inside), periodic in x with ``period``. The distance is the minimum over all of them, positive in the fluid (SI, m). Gradients are
central differences of the same function (the wall contact, plugins/contacts/wall.py, takes them so), so the
wall force points along -grad U exactly where the distance is smooth.
"""
from __future__ import annotations

import math

import numba
import numpy as np


BOX_MARGIN = 1e-9
"""A polygon is skipped when the point lies outside its bounding box by more than the distance already found,
times 1 + BOX_MARGIN: its distance is at least the box's, so the minimum is the same number (the margin covers
the rounding of the two ways of computing it)."""


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def distance_to_walls_below(px, py, pz, planes, segments, boxes, period, bound):
    """min(bound, signed distance of the point (px, py, pz) to the walls) (planes, polygon segments, their
    bounding boxes, period as in WallShape). A polygon whose bounding box is farther than the nearest wall found
    so far, or than ``bound``, is not visited: it cannot be nearer (the point is outside it), so the result is
    the one over all segments."""
    d = bound
    p = (px, py, pz)
    for k in range(planes.shape[0]):
        dk = planes[k, 2] * (p[int(planes[k, 0])] - planes[k, 1])
        if dk < d:
            d = dk
    if segments.shape[0] == 0:
        return d
    x = px % period if period > 0.0 else px
    # polygons: boxes (x min, x max, q min, q max, first segment, end, plane), segments (ax, ay, bx, by, polygon
    # index, plane); plane 0: the second coordinate q is y (extruded along z), 1: it is z (extruded along y)
    for k in range(boxes.shape[0]):
        q = py if boxes[k, 6] == 0.0 else pz
        gx = max(boxes[k, 0] - x, x - boxes[k, 1], 0.0)
        gy = max(boxes[k, 2] - q, q - boxes[k, 3], 0.0)
        if (gx > 0.0 or gy > 0.0) and (d <= 0.0 or gx * gx + gy * gy > d * d * (1.0 + BOX_MARGIN)):
            continue
        dp = math.inf
        inside = False
        for s in range(int(boxes[k, 4]), int(boxes[k, 5])):
            ax, ay, bx, by = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
            ex, ey = bx - ax, by - ay
            ll = ex * ex + ey * ey
            t = ((x - ax) * ex + (q - ay) * ey) / ll if ll > 0.0 else 0.0
            t = min(1.0, max(0.0, t))
            qx, qy = ax + t * ex - x, ay + t * ey - q
            dd = math.sqrt(qx * qx + qy * qy)
            if dd < dp:
                dp = dd
            if (ay > q) != (by > q):
                if x < ex * (q - ay) / (ey + 1e-300) + ax:
                    inside = not inside
        val = -dp if inside else dp
        if val < d:
            d = val
    return d


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def distance_to_walls(px, py, pz, planes, segments, boxes, period):
    """Signed distance of the point (px, py, pz) to the walls (``distance_to_walls_below`` without a bound)."""
    return distance_to_walls_below(px, py, pz, planes, segments, boxes, period, math.inf)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def distance_to_walls_within(px, py, pz, planes, segments, boxes, period, bound):
    """``distance_to_walls_below`` as a call rather than inlined: the wall contact takes seven bounded distances
    per vertex, and seven inlined copies in its threaded loop took 23 s to compile instead of 1 s."""
    return distance_to_walls_below(px, py, pz, planes, segments, boxes, period, bound)


@numba.njit(cache=True, error_model="numpy", fastmath=True, parallel=True)
def signed_distances(points, planes, segments, boxes, period, out):
    for i in numba.prange(points.shape[0]):
        out[i] = distance_to_walls(points[i, 0], points[i, 1], points[i, 2], planes, segments, boxes, period)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def smallest_distance(x, origin, dx, planes, segments, boxes, period):
    """min over the points origin + dx x[i] (x in lattice coordinates) of ``distance_to_walls`` (the same number
    to the rounding of the positions, which are formed here): each point's distance is bounded by the nearest so
    far (``distance_to_walls_below``), so the polygons of a point that cannot be nearer are not visited. For the
    study's channel that is most vertices (the squeeze reporter's min_wall_distance: 118 us per sample for the
    study case's 2000 cell vertices over all of them, one thread)."""
    best = math.inf
    for i in range(x.shape[0]):
        best = distance_to_walls_below(origin[0] + dx * x[i, 0], origin[1] + dx * x[i, 1], origin[2] + dx * x[i, 2],
                                       planes, segments, boxes, period, best)
    return best


def smallest_wall_distance(geometry, points, origin=(0.0, 0.0, 0.0), spacing: float = 1.0) -> float:
    """The smallest signed distance (m) to the geometry's walls of the points origin + spacing x points
    (points [n, 3]; SI positions with the defaults): the pruned search of ``smallest_distance`` where the
    geometry has wall shapes, else the least of its ``signed_distance``. Negative: a point is inside a wall.
    (It is also the one distance kernel a run compiles before its first step: the membranes' start check and
    the series' min_wall_distance share it.)"""
    walls = getattr(geometry, "walls", None)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if walls is not None:
        return walls.smallest_distance(pts, origin, spacing)
    return float(np.min(geometry.signed_distance(np.asarray(origin, dtype=np.float64) + spacing * pts)))


class WallShape:
    """The walls of a geometry for the kernels above (see the module docstring)."""

    def __init__(self, planes=(), polygons=(), period: float = 0.0, polygons_xz=()):
        """``polygons``: closed [(x, y), ...] extruded along z; ``polygons_xz``: closed [(x, z), ...] extruded
        along y."""
        self.planes = np.asarray(planes, dtype=np.float64).reshape(-1, 3)
        segs, boxes = [], []
        for k, (poly, plane) in enumerate([(p, 0.0) for p in polygons] + [(p, 1.0) for p in polygons_xz]):
            n, first = len(poly), len(segs)
            for j in range(n):
                (ax, ay), (bx, by) = poly[j], poly[(j + 1) % n]
                segs.append((ax, ay, bx, by, float(k), plane))
            xs, qs = [v[0] for v in poly], [v[1] for v in poly]
            boxes.append((min(xs), max(xs), min(qs), max(qs), first, len(segs), plane))
        self.segments = np.asarray(segs, dtype=np.float64).reshape(-1, 6)
        self.boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
        """Per polygon: its bounding box (x min, x max, q min, q max), its segments [first, end) and its plane."""
        self.period = float(period)

    def smallest_distance(self, x, origin, dx: float) -> float:
        """The smallest signed distance (m) of the points origin + dx x (x [n, 3] in lattice coordinates)."""
        return float(smallest_distance(x, np.asarray(origin, dtype=np.float64), float(dx), self.planes, self.segments,
                                       self.boxes, self.period))

    def signed_distance(self, points) -> np.ndarray:
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
        out = np.empty(p.shape[0])
        signed_distances(p, self.planes, self.segments, self.boxes, self.period, out)
        return out
