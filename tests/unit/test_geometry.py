"""The study's channel: dimensions, voxel mask and signed distance against the exact shape."""
import numpy as np
import pytest

from core.scene import load_scene
from core.simulation import BuildContext


def build_geometry(registry, units=None, **geometry):
    raw = {"components": {"geometry": "channel", "flow_solver": "lbm-d3q19"}, "geometry": geometry}
    if units:
        raw["units"] = units
    scene = load_scene(raw, registry)
    return BuildContext(scene, registry).component("geometry")


def test_default_channel_follows_eq1_and_table_i(registry):
    g = build_geometry(registry)
    assert g.shape == (65, 17, 17)            # L = 64.8 um -> 65 nodes; W = Z = 15 um + two wall layers
    assert g.description["effective_constriction_width"] == pytest.approx(5e-6)   # 4.8 um voxelised
    xs, xe = g.description["constriction_start"], g.description["constriction_end"]
    # sudden edges: the walls the fluid sees (voxels, halfway bounce-back): L_sq = 19.44 um -> 19 solid
    # columns, W_sq = 4.8 um -> 5 open rows; the signed distance uses these same walls
    assert xe - xs == pytest.approx(19e-6)
    assert 0.5 * (xs + xe) == pytest.approx(32.5e-6)   # centred; Table I: x_s, x_e = 22.5, 42.5 um
    # walls are solid, the constriction blocks the sides of the middle section only
    assert g.solid[:, 0, :].all() and g.solid[:, :, 0].all()
    mid = g.shape[0] // 2
    assert g.solid[mid, 1, 5] and not g.solid[mid, 8, 5] and not g.solid[2, 1, 5]


@pytest.mark.parametrize("dx, slit", [(6e-7, 3.6e-6), (6e-7, 4.8e-6), (1e-6, 6e-6), (4e-7, 3.6e-6),
                                       (4e-7, 6e-6), (4e-7, 4.8e-6), (3e-7, 3.6e-6), (5e-7, 6e-6)])
def test_the_studys_widths_are_voxelised_exactly_where_they_are_whole_nodes(registry, dx, slit):
    """W1/W2/W3 (0.3/0.4/0.5 D, Eq. 1) at the grids where they are a whole number of nodes come out as that
    many open rows, centred (the mask is symmetric about the channel's centre line): the channel takes the
    slit's node parity, one node wider or narrower than 15 um at most, and stays centred on the scene's centre
    line. Before, W1 at 0.6 um was 7 rows
    (4.2 um), W2 at 0.6 um 9 (5.4 um) and W3 at 1 um 7 (7.0 um); W1 at 0.4 um did not build (a row of nodes
    on the walls)."""
    g = build_geometry(registry, units={"grid_spacing": dx, "time_step": 1e-8 * (dx / 1e-6) ** 2},
                       constriction_width=slit)
    assert g.description["effective_constriction_width"] == pytest.approx(slit, rel=1e-9)
    assert abs(g.description["effective_width"] - 15e-6) <= dx * (1 + 1e-9)
    rows = g.solid[:, 1:-1, g.shape[2] // 2]                 # [x, y] solid, without the wall layers
    np.testing.assert_array_equal(rows, rows[:, ::-1])
    assert int(np.min(np.sum(~rows, axis=1))) == round(slit / dx)
    # centred where the scene's channel is (y = z = 7.5 um), so the study's cell sits on the slit's centre line:
    # the walls are as far from it on either side, and the fluid nodes lie symmetrically about it
    xm = 0.5 * (g.description["constriction_start"] + g.description["constriction_end"])
    up, down = g.signed_distance(np.array([[xm, 7.5e-6 + 1e-6, 7.5e-6], [xm, 7.5e-6 - 1e-6, 7.5e-6]]))
    assert up == pytest.approx(down, abs=1e-12) == pytest.approx(0.5 * slit - 1e-6, abs=1e-12)
    y, z = g.node_positions(1)[1:-1], g.node_positions(2)[1:-1]
    assert y.mean() == pytest.approx(7.5e-6, abs=1e-12) and z.mean() == pytest.approx(7.5e-6, abs=1e-12)


def test_signed_distance_is_exact_and_consistent_with_the_mask(registry):
    g = build_geometry(registry)
    W = 15e-6
    xs = g.description["constriction_start"]
    y_edge = 0.5 * (W + 5e-6)
    pts = np.array([[5e-6, 7.5e-6, 7.5e-6],           # wide section, centre: nearest wall 7.5 um
                    [32.5e-6, 7.5e-6, 7.5e-6],         # constriction centre: 2.4 um to its sides
                    [32.5e-6, 7.5e-6, 1e-6],           # near the bottom wall
                    [xs - 1e-6, y_edge + 1e-6, 7.5e-6],  # next to the step's corner
                    [32.5e-6, 12e-6, 7.5e-6]])         # inside the solid block
    d = g.signed_distance(pts)
    np.testing.assert_allclose(d[:4], [7.5e-6, 2.5e-6, 1e-6, 1e-6], rtol=1e-12)
    assert d[4] == pytest.approx(-(12e-6 - y_edge))
    # node centres in the interior: solid exactly where the distance is negative
    X = g.node_positions(0)[:, None, None]
    Y = g.node_positions(1)[None, :, None]
    Zc = g.node_positions(2)[None, None, :]
    P = np.stack(np.broadcast_arrays(X, Y, Zc), -1).reshape(-1, 3)
    d_nodes = g.signed_distance(P).reshape(g.shape)
    interior = (slice(None), slice(1, -1), slice(1, -1))
    assert np.array_equal(g.solid[interior], d_nodes[interior] < 0)


def test_tapered_edges_narrow_linearly(registry):
    g = build_geometry(registry, taper_length=6e-6)
    xs = g.description["constriction_start"]
    W, wsq = 15e-6, 4.8e-6
    for frac in (0.25, 0.5, 0.75):
        x = xs - 6e-6 * (1 - frac)                 # frac of the way along the taper
        half = 0.5 * W - frac * 0.5 * (W - wsq)    # half-width of the opening there
        gap = 0.3e-6                               # a point this far (vertically) below the sloped edge
        d = g.signed_distance(np.array([[x, 0.5 * W + half - gap, 7.5e-6]]))[0]
        slope = 0.5 * (W - wsq) / 6e-6
        assert d == pytest.approx(gap / np.sqrt(1 + slope**2), rel=1e-9)


def test_numba_wall_distance_equals_the_polygon_formula(registry):
    """The kernel behind the wall repulsion against the plain numpy polygon distance (tapered and sudden)."""
    from flowsolvers.geometry import _polygon_signed_distance
    for taper in (0.0, 3e-6):
        g = build_geometry(registry, constriction_width=4.8e-6, taper_length=taper)
        cfg = g.walls
        rng = np.random.default_rng(3)
        p = rng.uniform([-70e-6, -1e-6, -1e-6], [140e-6, 16e-6, 16e-6], (4000, 3))
        L = cfg.period
        upper = [tuple(s[:2]) for s in cfg.segments if s[4] == 0]
        lower = [tuple(s[:2]) for s in cfg.segments if s[4] == 1]
        px, py, pz = np.mod(p[:, 0], L), p[:, 1], p[:, 2]
        W, Z = cfg.planes[1, 1], cfg.planes[3, 1]
        ref = np.minimum.reduce([py, W - py, pz, Z - pz, _polygon_signed_distance(px, py, upper),
                                 _polygon_signed_distance(px, py, lower)])
        np.testing.assert_allclose(g.signed_distance(p), ref, atol=1e-12)


def test_a_square_constriction(registry):
    """constriction_depth narrows the constriction in z too (Park & Dimitrakopoulos' square constriction): the
    mask is square there, and the kernel's signed distance equals the exact distance to the union of the
    duct's walls and the four blocks (x-y polygons extruded along z, x-z polygons along y)."""
    from flowsolvers.geometry import _polygon_signed_distance
    g = build_geometry(registry, length=48e-6, width=20e-6, depth=20e-6, constriction_length=10e-6,
                       constriction_width=10e-6, constriction_depth=10e-6)
    assert g.description["effective_constriction_width"] == pytest.approx(10e-6)
    assert g.description["effective_constriction_depth"] == pytest.approx(10e-6)
    mid = g.shape[0] // 2
    open_yz = ~g.solid[mid, 1:-1, 1:-1]
    assert open_yz.sum() == 10 * 10 and open_yz[5:15, 5:15].all()      # centred 10 x 10 opening
    assert not g.solid[2, 1:-1, 1:-1].any()                             # the duct is open away from it
    w = g.walls
    polys = [[tuple(s[:2]) for s in w.segments if s[4] == k] for k in range(4)]
    assert all(len(p) > 2 for p in polys) and [s[5] for s in w.segments].count(1.0) == len(polys[2]) + len(polys[3])
    rng = np.random.default_rng(5)
    p = rng.uniform([0, -1e-6, -1e-6], [48e-6, 21e-6, 21e-6], (3000, 3))
    px, py, pz = np.mod(p[:, 0], w.period), p[:, 1], p[:, 2]
    W, Z = w.planes[1, 1], w.planes[3, 1]
    ref = np.minimum.reduce([py, W - py, pz, Z - pz, _polygon_signed_distance(px, py, polys[0]),
                             _polygon_signed_distance(px, py, polys[1]), _polygon_signed_distance(px, pz, polys[2]),
                             _polygon_signed_distance(px, pz, polys[3])])
    np.testing.assert_allclose(g.signed_distance(p), ref, atol=1e-12)
    # the nodes the fluid sees: positive distance in the fluid, negative in the blocks (away from the faces)
    ix, iy, iz = np.meshgrid(*[np.arange(n) for n in g.shape], indexing="ij")
    pts = np.stack([g.origin[k] + g.spacing * a for k, a in enumerate((ix, iy, iz))], -1).reshape(-1, 3)
    d = g.signed_distance(pts).reshape(g.shape)
    assert (d[~g.solid] > 0).all() and (d[g.solid] < 0).all()


@pytest.mark.parametrize("kind, table, axis", [("slab", {"length": 4e-6, "height": 16.3e-6, "depth": 4e-6}, 1),
                                               ("duct", {"length": 4e-6, "width": 16e-6, "depth": 12.3e-6}, 2)])
def test_the_wall_contact_sees_the_walls_the_fluid_sees(registry, capsys, kind, table, axis):
    """A plate gap (or duct side) that is not a whole number of spacings: the fluid's halfway bounce-back walls
    lie at 16 (12) nodes, and the wall contact's planes are now there too, said on stderr. They were at the
    16.3 (12.3) um asked for, 0.3 um inside the fluid's wall."""
    from core.scene import load_scene
    from core.simulation import Simulation
    scene = {"units": {"time_step": 1e-8, "grid_spacing": 1e-6},
             "components": {"flow_solver": "lbm-d3q19", "geometry": kind}, "geometry": table}
    g = Simulation(load_scene(scene, registry), registry).components["flow_solver"].geometry
    top = 16e-6 if axis == 1 else 12e-6                 # the fluid's wall: 16 (12) nodes of 1 um
    assert int((~g.solid[0]).sum(axis=axis - 1).max()) == round(top / 1e-6)
    point = np.array([[2e-6, 8e-6, 6e-6]])
    point[0, axis] = top - 0.1e-6
    assert g.signed_distance(point)[0] == pytest.approx(0.1e-6, rel=1e-9)
    assert g.walls.smallest_distance(np.ascontiguousarray(point), (0.0, 0.0, 0.0), 1.0) == pytest.approx(0.1e-6, rel=1e-9)
    assert "on the grid" in capsys.readouterr().err
