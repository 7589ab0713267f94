"""The shear reporter's measure (plugins/reporters/shear.py, shear_plane_ellipse) on an analytic ellipsoid: every
capsule-in-shear validation reads its D and inclination through it."""
import math

import numpy as np
import pytest

from membranes.mesh import sphere
from plugins.reporters.shear import shear_plane_ellipse

SEMI_AXES = (1.3, 0.8, 1.0)
ANGLE = 0.4                         # rad, of the longest axis to x, in the x-y (shear) plane


def ellipsoid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A sphere mesh of n vertices stretched to SEMI_AXES, turned by ANGLE about z and moved off the origin."""
    m = sphere(n, 1.0)
    c, s = math.cos(ANGLE), math.sin(ANGLE)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.ascontiguousarray((m.vertices * SEMI_AXES) @ rot.T + [5.0, 6.0, 7.0]), m.triangles


def test_the_ellipse_of_an_ellipsoid_converges_at_second_order():
    """L and B tend to the semi-axes 1.3 and 0.8 with the error of an inscribed polyhedron, O(h^2): 4 x the
    vertices (h / 2) divides it by about 4. The inclination is the rotation, D = (L - B)/(L + B) = 0.5 / 2.1
    (the two errors nearly cancel in D)."""
    errors = []
    for n in (500, 2000, 8000):
        L, B, angle = shear_plane_ellipse(*ellipsoid(n))
        errors.append((abs(L - 1.3), abs(B - 0.8)))
        assert angle == pytest.approx(ANGLE, abs=1e-4)
        assert (L - B) / (L + B) == pytest.approx(0.5 / 2.1, abs=1e-4)
    for k in (0, 1):                    # the error's ratio from n to 4 n: 4 at second order (measured 3.9-4.5)
        for i in range(2):
            assert 3.2 < errors[i][k] / errors[i + 1][k] < 5.0
    assert errors[-1][0] < 5e-4 and errors[-1][1] < 5e-4


def test_the_inclination_is_folded_into_plus_minus_ninety_degrees():
    """An ellipse turned by angle and by angle + pi is the same ellipse: the measure gives the angle in
    (-pi/2, pi/2], the sign of the tilt kept."""
    x, tri = ellipsoid(500)
    centre = x.mean(axis=0)
    mirrored = (x - centre) * [1.0, -1.0, 1.0] + centre        # y -> -y: the tilt changes sign
    _, _, angle = shear_plane_ellipse(np.ascontiguousarray(mirrored), tri[:, ::-1].copy())
    assert angle == pytest.approx(-ANGLE, abs=1e-4)
