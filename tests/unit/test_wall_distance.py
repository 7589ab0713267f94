"""The smallest wall distance of a set of points (flowsolvers.wall_distance.smallest_distance) is the minimum of
the full per-point distance: the points it skips can never be the nearest."""
import numpy as np
import pytest

from flowsolvers.wall_distance import WallShape

# a channel 96 x 21 x 21 um with a 5 um slit from 31 to 65 um (the PC-3 scene's shape), in m
SLIT = [(31e-6, 0.0), (65e-6, 0.0), (65e-6, 8e-6), (31e-6, 8e-6)]
WALLS = WallShape(planes=[(1, 0.0, 1.0), (1, 21e-6, -1.0), (2, 0.0, 1.0), (2, 21e-6, -1.0)],
                  polygons=[SLIT, [(x, 21e-6 - y) for x, y in SLIT]], period=96e-6)
ORIGIN = np.array([0.5e-6, 0.5e-6, 0.5e-6])
DX = 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("spread", ["cell", "into the walls"])
def test_smallest_distance_is_the_minimum_of_the_full_distances(seed, spread):
    rng = np.random.default_rng(seed)
    if spread == "cell":        # a cell-like cloud in the slit's entrance, all in the fluid
        x = np.column_stack([rng.uniform(22, 45, 3000), rng.uniform(8.2, 11.8, 3000), rng.uniform(0.3, 19.7, 3000)])
    else:                       # some points inside the slit's walls and beyond the periodic end
        x = np.column_stack([rng.uniform(-20, 140, 3000), rng.uniform(-1, 21, 3000), rng.uniform(-1, 21, 3000)])
    full = WALLS.signed_distance(ORIGIN + DX * x).min()
    # the kernel forms origin + dx x itself (fused multiply-add): equal to the rounding of the positions
    assert WALLS.smallest_distance(x, ORIGIN, DX) == pytest.approx(full, rel=1e-13, abs=1e-21)
    if spread == "into the walls":
        assert full < 0.0


def test_smallest_distance_of_no_point_is_infinite():
    assert WALLS.smallest_distance(np.empty((0, 3)), ORIGIN, DX) == np.inf


def test_smallest_wall_distance_of_a_geometry_with_or_without_wall_shapes():
    """flowsolvers.wall_distance.smallest_wall_distance: the walls' pruned search where the geometry has wall
    shapes, its signed_distance otherwise; both the least signed distance of the SI points."""
    import types

    from flowsolvers.wall_distance import smallest_wall_distance
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(20e-6, 70e-6, 500), rng.uniform(7e-6, 14e-6, 500), rng.uniform(0, 21e-6, 500)])
    full = WALLS.signed_distance(pts).min()
    with_shapes = types.SimpleNamespace(walls=WALLS, signed_distance=WALLS.signed_distance)
    without = types.SimpleNamespace(signed_distance=WALLS.signed_distance)        # a geometry of a plugin
    assert smallest_wall_distance(with_shapes, pts) == pytest.approx(full, rel=1e-13, abs=1e-21)
    assert smallest_wall_distance(without, pts) == full
    assert full < 0.0                      # some points lie inside the slit's walls
    x = (pts - ORIGIN) / DX                # lattice coordinates, as the reporter passes a membrane's
    assert smallest_wall_distance(with_shapes, x, ORIGIN, DX) == pytest.approx(full, rel=1e-12, abs=1e-20)
    assert smallest_wall_distance(without, x, ORIGIN, DX) == pytest.approx(full, rel=1e-12, abs=1e-20)


@pytest.mark.parametrize("parts", [1, 2, 3, 7])
def test_the_wall_repulsion_searches_below_its_cutoff_and_gets_the_full_searchs_numbers(parts):
    """plugins.contacts.wall.add_wall_repulsion searches each vertex's distance below max(r_cut, the smallest so
    far) in each of ``parts`` ranges: its forces and smallest distance are those of Eq. 26 on the full
    distance of every vertex (computed here from WallShape.signed_distance and central differences of it), for
    points in the fluid near the slit's walls and points inside them."""
    from plugins.contacts.wall import add_wall_repulsion
    rng = np.random.default_rng(parts)
    n_pts = 2000
    x = np.column_stack([rng.uniform(25, 70, n_pts), rng.uniform(7.0, 13.0, n_pts), rng.uniform(-0.6, 20.6, n_pts)])
    x[:40, 1] = rng.uniform(7.48, 7.62, 40)          # within 0.1 um of the slit's lower wall (y = 8 um)
    a, n, rc, floor, h = 3.15e-26, 1.2, 1e-7, 5e-8, 1e-9
    f = np.zeros_like(x)
    dmin = add_wall_repulsion(x, ORIGIN, DX, WALLS.planes, WALLS.segments, WALLS.boxes, WALLS.period, a, n, rc,
                              floor, h, 1.0, 0.0, f, parts)
    p = ORIGIN + DX * x
    d = WALLS.signed_distance(p)
    assert dmin == pytest.approx(d.min(), rel=1e-12, abs=1e-20)
    near = d < rc
    assert 10 < near.sum() < n_pts - 100                # some vertices feel the wall, most do not
    grad = np.stack([(WALLS.signed_distance(p + h * e) - WALLS.signed_distance(p - h * e)) / (2 * h)
                     for e in np.eye(3)], axis=1)
    mag = n * a * np.maximum(d, floor) ** (-n - 1)
    expected = np.where(near[:, None], mag[:, None] * grad, 0.0)
    assert np.all(f[~near] == 0.0)
    np.testing.assert_allclose(f[near], expected[near], rtol=1e-6, atol=1e-9 * mag[near].max())
