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
