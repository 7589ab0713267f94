"""docs/pc3_rear.py's geometry: the volume and the centroid of the enclosed volume of a closed mesh, and which
points it encloses, against a box whose values are exact."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "docs"))
from pc3_rear import inside_cell, slit_flow, volume_and_centroid  # noqa: E402


def box(lo, hi):
    """The closed, outward-oriented triangle mesh of the box [lo, hi] (12 triangles)."""
    corners = np.array([[(hi if (i >> k) & 1 else lo)[k] for k in range(3)] for i in range(8)], float)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tri = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return corners, np.array(tri, np.int64)


def test_a_box_has_its_volume_and_centroid():
    lo, hi = np.array([1.0, -2.0, 0.5]), np.array([4.0, 3.0, 1.5])
    x, tri = box(lo, hi)
    volume, centroid = volume_and_centroid(x, tri)
    assert volume == pytest.approx(np.prod(hi - lo), rel=1e-12)          # 3 x 5 x 1
    assert centroid == pytest.approx(0.5 * (lo + hi), abs=1e-12)
    # the volume's centroid, not the vertices' mean: a box with extra vertices on one face keeps its centroid
    x2 = np.vstack([x, [[4.0, 0.5, 1.0]]])                              # the face centre of x = 4
    tri2 = np.array([t for t in tri.tolist() if not all(x[v, 0] == 4.0 for v in t)]
                    + [[8, a, b] for a, b in ((1, 3), (3, 7), (7, 5), (5, 1))], np.int64)
    v2, c2 = volume_and_centroid(x2, tri2)
    assert v2 == pytest.approx(volume, rel=1e-12) and c2 == pytest.approx(centroid, abs=1e-12)
    assert x2.mean(axis=0)[0] != pytest.approx(centroid[0])


def test_inside_cell_and_the_slit_flow():
    x, tri = box(np.zeros(3), np.ones(3))
    pts = np.array([[0.5, 0.5, 0.5], [0.1, 0.9, 0.2], [1.5, 0.5, 0.5], [0.5, -0.2, 0.5]])
    assert inside_cell(pts, x, tri).tolist() == [True, True, False, False]
    # a linear pressure c_s^2 (rho - rho_ref) along x and a uniform velocity: the drop between the slit's first
    # and last planes of nodes, and the velocity in its middle
    nx, dx, cs2 = 20, 1.0, 1.0 / 3.0
    xn = (np.arange(nx) + 0.5) * dx
    rho = np.broadcast_to((1.0 - 0.01 * xn)[:, None, None], (nx, 3, 4)).copy()
    u = np.zeros((nx, 3, 4, 3))
    u[..., 0] = 0.2
    fluid = np.ones((nx, 3, 4), bool)
    drop, mean = slit_flow(rho, u, fluid, xn, 5.0, 15.0, dx, cs2)
    assert drop == pytest.approx(cs2 * 0.01 * 9.0) and mean == pytest.approx(0.2)
