"""The centroid of a membrane's enclosed volume (membranes.forces.volume_centroid), against closed forms."""
import numpy as np
import pytest

from membranes import forces as F
from membranes.mesh import enclosed_volume, sphere


def volume_centroid(x, tri) -> np.ndarray:
    return np.array(F.volume_centroid(x, tri))


def bipyramid(h_top: float, h_bottom: float):
    """A triangular base in z = 0 (centred on the z axis) with apexes at z = +h_top and z = -h_bottom,
    triangles wound outwards."""
    base = [(np.cos(a), np.sin(a), 0.0) for a in (0.0, 2 * np.pi / 3, 4 * np.pi / 3)]
    x = np.array(base + [(0.0, 0.0, h_top), (0.0, 0.0, -h_bottom)])
    tri = np.array([(0, 1, 3), (1, 2, 3), (2, 0, 3), (1, 0, 4), (2, 1, 4), (0, 2, 4)])
    return x, tri


def test_a_tetrahedrons_volume_centroid_is_its_vertex_mean():
    x = np.array([(0.3, -0.2, 0.1), (2.0, 0.1, -0.4), (0.5, 1.7, 0.2), (0.8, 0.4, 1.9)])
    tri = np.array([(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)])
    assert enclosed_volume(x, tri) > 0
    assert volume_centroid(x, tri) == pytest.approx(x.mean(axis=0), abs=1e-14)


def test_an_unequal_bipyramid_has_its_volume_centroid_off_its_vertex_mean():
    """Each pyramid's centroid lies a quarter of its height above its base, so the volume centroid is at
    z = (h1^2 - h2^2) / (4 (h1 + h2)) = (h1 - h2) / 4; the five vertices' mean is at (h1 - h2) / 5."""
    h1, h2 = 3.0, 0.5
    x, tri = bipyramid(h1, h2)
    assert enclosed_volume(x, tri) > 0
    assert volume_centroid(x, tri) == pytest.approx([0.0, 0.0, (h1 - h2) / 4], abs=1e-14)
    assert x.mean(axis=0)[2] == pytest.approx((h1 - h2) / 5)


def test_two_half_ellipsoids():
    """Half-ellipsoids of semi-axes (a, r, r) for x > 0 and (c, r, r) for x < 0: each centroid lies 3/8 of its
    semi-axis from the cut, so the whole one is at x = 3 (a^2 - c^2) / (8 (a + c)) = 3 (a - c) / 8. The
    mesh's inscribed polyhedron approaches it as its edges shrink (2000 vertices: within 1 %)."""
    a, c = 2.0, 0.6
    m = sphere(2000, radius=1.0)
    x = m.vertices.copy()
    x[:, 0] *= np.where(x[:, 0] > 0, a, c)
    got = volume_centroid(x, m.triangles)
    assert got[0] == pytest.approx(3 * (a - c) / 8, rel=0.01)
    assert abs(got[1]) < 1e-3 and abs(got[2]) < 1e-3
    # the vertex mean of the same mesh says otherwise: the streamwise stretch does not move it alike
    assert abs(x.mean(axis=0)[0] - got[0]) > 0.05


def test_a_moved_sphere_has_its_centroid_moved_and_a_flat_mesh_has_none():
    m = sphere(500, radius=3.0)
    shift = np.array([40.0, -7.0, 12.5])
    assert volume_centroid(m.vertices + shift, m.triangles) == pytest.approx(
        volume_centroid(m.vertices, m.triangles) + shift, abs=1e-12)
    assert np.abs(volume_centroid(m.vertices, m.triangles)).max() < 1e-3 * 3.0     # a near-round sphere's centre
    flat = m.vertices.copy()
    flat[:, 2] = 0.0                              # no volume enclosed: no centroid, not a number made up
    assert np.isnan(volume_centroid(flat, m.triangles)).all()
