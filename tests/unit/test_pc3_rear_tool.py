"""docs/pc3_rear.py's geometry: the volume and the centroid of the enclosed volume of a closed mesh, and which
points it encloses, against a box whose values are exact."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "docs"))
from pc3_rear import inside_cell, pressure, slit_flow, slit_walls, volume_and_centroid  # noqa: E402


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


def test_a_tetrahedron_has_its_volume_centroid_a_quarter_up():
    """Not a symmetric shape: the volume centroid (the mean of the four corners) lies at a quarter of the
    height, where the surface's area centroid and the vertices' mean along a face would not."""
    h = 3.0
    x = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, h]]) + [1.0, 2.0, -1.0]
    tri = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int64)
    volume, centroid = volume_and_centroid(x, tri)
    assert volume == pytest.approx(2.0 * 2.0 * h / 6.0, rel=1e-12)
    assert centroid == pytest.approx(x.mean(axis=0), abs=1e-12)
    assert centroid[2] - x[0, 2] == pytest.approx(h / 4.0, rel=1e-12)


def test_the_slit_walls_lie_half_a_spacing_beyond_the_last_fluid_nodes():
    solid = np.ones((6, 9, 5), bool)
    solid[:, 1:8, 1:4] = False                  # the channel: fluid y 1-7, z 1-3
    solid[2:4, 1:3, :] = solid[2:4, 6:8, :] = True   # the slit at x 2-3: fluid y 3-5
    origin, dx = np.array([0.5, 0.5, 0.5]), 1.0
    assert slit_walls(solid, origin, dx, 2) == (3.0, 6.0, 1.0, 4.0)
    assert slit_walls(solid, origin, dx, 0) == (1.0, 8.0, 1.0, 4.0)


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
    u[..., 0] = 0.01 * xn[:, None, None]              # a different velocity in every plane
    fluid = np.ones((nx, 3, 4), bool)
    drop, mean = slit_flow(pressure(rho, fluid, cs2), u, fluid, xn, 5.0, 15.0, dx)
    assert drop == pytest.approx(cs2 * 0.01 * 9.0)    # from the plane at x = 5.5 to the one at 14.5
    assert mean == pytest.approx(0.01 * 9.5)          # the middle plane: the nodes at 9.5 and 10.5 are as near
                                                      # to the slit's middle, 10; the first is taken
