"""Cell-nucleus repulsion (Eq. 17): the force law, the cell list against all pairs, and the scene seam."""
import numpy as np
import pytest

from plugins.contacts import laws as L
from plugins.contacts import pair as P


def brute_force(xa, xb, law, params, r_cut):
    fa, fb = np.zeros_like(xa), np.zeros_like(xb)
    for i in range(len(xa)):
        for j in range(len(xb)):
            d = xa[i] - xb[j]
            r = np.linalg.norm(d)
            if r < r_cut:   # the kernel's regularisation: force capped below 1e-6 r_cut, none at r = 0
                f = L.pair_force(law, max(r, 1e-6 * r_cut), *params) / max(r, 1e-12)
                fa[i] += f * d
                fb[j] -= f * d
    return fa, fb


@pytest.mark.parametrize("law, params, r_cut", [(L.MORSE, (10.0, 2.0, 1.0), 1.0),
                                                (L.SOFT_SPHERE, (5e-4, 1.2, 0.0), 0.4)])
def test_cell_list_finds_exactly_the_pairs_of_the_all_pairs_loop(law, params, r_cut):
    rng = np.random.default_rng(0)
    xa = rng.uniform(0, 6, (300, 3))
    xb = rng.uniform(1, 5, (200, 3))
    fa, fb = np.zeros_like(xa), np.zeros_like(xb)
    pairs, rmin = P.add_pair_repulsion(xa, xb, law, *params, r_cut, fa, fb)
    ga, gb = brute_force(xa, xb, law, params, r_cut)
    np.testing.assert_allclose(fa, ga, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fb, gb, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fa.sum(0) + fb.sum(0), 0.0, atol=1e-10)      # action = reaction
    assert pairs > 0


def test_morse_force_is_minus_the_derivative_of_eq17_and_vanishes_at_r_min():
    eps, alpha, rmin = 10.0, 2.0, 1.0
    U = lambda r: eps * (np.exp(-2 * alpha * (r - rmin)) - 2 * np.exp(-alpha * (r - rmin)))  # noqa: E731
    for r in (0.3, 0.6, 0.9):
        h = 1e-6
        assert L.pair_force(L.MORSE, r, eps, alpha, rmin) == pytest.approx(-(U(r + h) - U(r - h)) / (2 * h), rel=1e-6)
        assert L.pair_force(L.MORSE, r, eps, alpha, rmin) > 0            # repulsive below r_min
    assert L.pair_force(L.MORSE, rmin, eps, alpha, rmin) == pytest.approx(0.0, abs=1e-12)


def test_compound_cell_scene_lists_two_contacts(make_sim):
    from tests.conftest import lattice_units
    scene = {"units": lattice_units(0.56),
             "components": {"flow_solver": "lbm-d3q19", "geometry": "periodic-box", "membrane_model": "oif-neohookean",
                            "fluid_coupling": "friction-ibm", "contact": ["morse", "soft-sphere-pair"]},
             "geometry": {"length": 16e-6, "width": 16e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"vertices": 400, "radius": 5e-6, "center": [8e-6, 8e-6, 8e-6]},
                                "nucleus": {"vertices": 100, "radius": 4.3e-6, "center": [8e-6, 8e-6, 8e-6],
                                            "stretching": 3.5e-3}},
             # a gentle well depth: the nucleus starts 0.7 um from the cell, inside r_min = 1 um
             "contact": {"morse": {"epsilon": 1e-17}, "soft-sphere-pair": {"r_cut": 2e-7}}}
    sim = make_sim(scene)
    morse, soft = sim.components["contact"]
    assert morse.name == "morse" and soft.name == "soft-sphere-pair"
    m = sim.components["membrane_model"]
    cell, nucleus = m.membranes
    sim.run(steps=200)
    assert morse.pairs > 0                                   # a gap of 0.7 um < r_min: they repel
    c = cell.centroid()
    r_cell = np.linalg.norm(cell.x - c, axis=1)
    r_nuc = np.linalg.norm(nucleus.x - c, axis=1)
    assert r_nuc.max() < r_cell.min()                        # the nucleus stays inside the cell
    assert morse.closest > 0.3                               # and apart from it (lattice units)
    with pytest.raises(Exception, match="contact.morse.between|membrane 'blob'"):
        bad = dict(scene, contact={"morse": {"between": ["cell", "blob"]}})
        make_sim(bad)


from hypothesis import given, settings, strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402


def _points(n_max):
    return st.integers(1, n_max).flatmap(
        lambda n: arrays(np.float64, (n, 3), elements=st.floats(-4.0, 4.0, allow_nan=False, width=32)))


@settings(max_examples=60, deadline=None)
@given(xa=_points(60), xb=_points(60), r_cut=st.floats(0.2, 3.0))
def test_cell_list_pairs_equal_brute_force_on_generated_point_sets(xa, xb, r_cut):
    """The neighbour search finds exactly the pairs an all-pairs loop finds (count, closest distance and
    forces), on point sets with duplicates, clusters and points on cell boundaries."""
    fa, fb = np.zeros_like(xa), np.zeros_like(xb)
    pairs, rmin = P.add_pair_repulsion(xa, xb, L.MORSE, 10.0, 2.0, r_cut, r_cut, fa, fb)
    d = np.linalg.norm(xa[:, None, :] - xb[None, :, :], axis=2)
    within = d < r_cut
    ga, gb = brute_force(xa, xb, L.MORSE, (10.0, 2.0, r_cut), r_cut)
    assert pairs == int(np.sum(d < r_cut))
    if within.any():
        assert rmin == pytest.approx(d[within].min(), rel=1e-12)
    scale = max(1.0, np.abs(ga).max())
    np.testing.assert_allclose(fa, ga, atol=1e-9 * scale)
    np.testing.assert_allclose(fb, gb, atol=1e-9 * scale)


def test_pair_force_is_zero_beyond_the_cut_off():
    xa = np.array([[0.0, 0.0, 0.0]])
    for r in (1.0, 1.0 + 1e-9, 1.5, 5.0):
        xb = np.array([[r, 0.0, 0.0]])
        fa, fb = np.zeros_like(xa), np.zeros_like(xb)
        pairs, _ = P.add_pair_repulsion(xa, xb, L.MORSE, 10.0, 2.0, 1.0, 1.0, fa, fb)
        assert pairs == 0 and not fa.any() and not fb.any()


# --------------------------------------------------------------------------------------------------
# Surface contact (contact.morse.surface = true): vertices against the closest point of the triangles

MORSE = (1e-3, 2.0, 1.0)             # eps, alpha, r_min (lattice units); r_cut = r_min


def _surface(xs, tri, xp):
    fs, fp = np.zeros_like(xs), np.zeros_like(xp)
    hits, rmin = P.add_surface_repulsion(xs, tri.astype(np.int64), xp, L.MORSE, *MORSE, 1.0, fs, fp)
    return hits, rmin, fs, fp


def test_closest_point_on_triangle_against_a_dense_search():
    rng = np.random.default_rng(5)
    g = np.linspace(0, 1, 201)
    v, w = np.meshgrid(g, g)
    keep = v + w <= 1
    v, w = v[keep], w[keep]
    for _ in range(30):
        a, b, c = rng.normal(size=(3, 3))
        p = rng.normal(size=3) * 1.5
        wa, wb, wc = P.closest_point_on_triangle(*p, *a, *b, *c)
        assert min(wa, wb, wc) >= -1e-12 and wa + wb + wc == pytest.approx(1.0)
        q = wa * a + wb * b + wc * c
        dense = (1 - v - w)[:, None] * a + v[:, None] * b + w[:, None] * c
        d_dense = np.linalg.norm(dense - p, axis=1).min()
        assert np.linalg.norm(q - p) <= d_dense + 1e-12
        assert np.linalg.norm(q - p) >= d_dense - 0.01 * np.linalg.norm(b - a - (c - a))


def test_surface_contact_has_no_gaps_where_the_vertices_are_far():
    """A point 0.3 above the middle of a triangle whose corners are 3 away: the vertex-vertex contact sees
    nothing, the surface contact gives the pair force at 0.3, along the normal, and its reaction."""
    xs = np.array([[3.0, 0, 0], [-1.5, 2.6, 0], [-1.5, -2.6, 0]])
    tri = np.array([[0, 1, 2]])                              # normal +z: the inside is z < 0
    xp = np.array([[0.0, 0.0, -0.3]])
    fa, fb = np.zeros_like(xs), np.zeros_like(xp)
    assert P.add_pair_repulsion(xs, xp, L.MORSE, *MORSE, 1.0, fa, fb)[0] == 0
    hits, rmin, fs, fp = _surface(xs, tri, xp)
    assert hits == 1 and rmin == pytest.approx(0.3)
    np.testing.assert_allclose(fp[0], [0, 0, -L.pair_force(L.MORSE, 0.3, *MORSE)], atol=1e-15)
    np.testing.assert_allclose(fs.sum(axis=0), -fp[0], atol=1e-15)      # Newton's third law
    # a point pushed through the surface is pushed back in, with the force at contact
    hits, _, _, fp = _surface(xs, tri, np.array([[0.0, 0.0, 0.2]]))
    assert hits == 1 and fp[0, 2] == pytest.approx(-L.pair_force(L.MORSE, 1e-6, *MORSE))


def test_surface_contact_force_is_minus_the_gradient_of_the_energy():
    """Inside a sphere near its surface: the force on the point equals -dU/dp, U the Morse energy of its
    distance to the closest surface point (central differences of the distance)."""
    from membranes.mesh import sphere
    mesh = sphere(200)
    xs = np.asarray(mesh.vertices) * 5.0
    tri = np.asarray(mesh.triangles)
    eps, alpha, rmin = MORSE
    energy = lambda r: eps * (np.exp(-2 * alpha * (r - rmin)) - 2 * np.exp(-alpha * (r - rmin)))  # noqa: E731

    def distance(p):
        _, r, _, _ = _surface(xs, tri, p[None, :])
        return r

    rng = np.random.default_rng(7)
    for _ in range(5):
        d = rng.normal(size=3)
        p = d / np.linalg.norm(d) * 4.6
        _, _, fs, fp = _surface(xs, tri, p[None, :])
        h = 1e-6
        grad = np.array([(energy(distance(p + h * e)) - energy(distance(p - h * e))) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(fp[0], -grad, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(fs.sum(axis=0), -fp[0], atol=1e-14)


def test_surface_search_finds_the_closest_triangle_of_a_brute_force_search():
    """A sphere with one region stretched to long triangles (the search's 'big' list) and random points
    near its surface: the binned search finds the distance of the all-triangles search."""
    from membranes.mesh import sphere
    mesh = sphere(300)
    xs = np.asarray(mesh.vertices, dtype=float) * 5.0
    xs[xs[:, 0] > 3.5, 0] *= 2.0                              # a stretched cap
    tri = np.asarray(mesh.triangles)
    rng = np.random.default_rng(11)
    for _ in range(40):
        d = rng.normal(size=3)
        p = xs[rng.integers(len(xs))] * rng.uniform(0.8, 1.02) + 0.2 * d
        dists = []
        for a, b, c in xs[tri]:
            w = P.closest_point_on_triangle(*p, *a, *b, *c)
            dists.append(np.linalg.norm(w[0] * a + w[1] * b + w[2] * c - p))
        brute = min(dists)
        hits, rmin, _, _ = _surface(xs, tri, p[None, :])
        if brute < 1.0:
            assert hits == 1 and rmin == pytest.approx(brute, rel=1e-9, abs=1e-12)
        else:
            assert hits == 0


# --------------------------------------------------------------------------------------------------
# The Morse contact of a scene, in SI, on a grid where lattice and SI lengths differ

def test_morse_contact_force_in_si_is_minus_dU_dr_of_eq17(make_sim):
    """Eq. 17, U = eps (exp(-2 alpha (r - r_min)) - 2 exp(-alpha (r - r_min))) with Table II's eps = 1e-14 J,
    alpha = 2e6 1/m, r_min = r_cut = 1 um, on a 0.5 um grid: one cell vertex and one nucleus vertex r < r_min
    apart (all others far away) feel |F| = -dU/dr = 2 eps alpha (exp(-2 alpha (r - r_min)) - exp(-alpha (r - r_min)))
    in SI, repulsive along the line between them, equal and opposite (Newton's third law)."""
    # J, 1/m, m (Table II; its alpha is printed "2 x 10^-6 m^-1" beside the LB value 2.000, which in 1/[L] is
    # 2e6 1/m: the printed exponent's sign is read as a slip)
    eps, alpha, r_min = 1e-14, 2e6, 1e-6
    dx = 5e-7
    scene = {"units": {"grid_spacing": dx, "time_step": 1e-8},
             "components": {"membrane_model": "oif-neohookean", "contact": "morse"},
             "membrane_model": {"cell": {"vertices": 100, "radius": 3e-6},
                                "nucleus": {"vertices": 50, "radius": 1.5e-6}},
             "contact": {"epsilon": eps, "alpha": alpha, "r_min": r_min, "r_cut": r_min}}
    sim = make_sim(scene)
    morse = sim.components["contact"]
    cell, nucleus = sim.components["membrane_model"].membranes
    dt = scene["units"]["time_step"]
    force_unit = 1e-15 * (dx / 1e-6) ** 3 * dx / dt**2       # N: lattice mass [M] (dx / [L])^3 (Eq. 2) x dx / dt^2
    direction = np.array([1.0, 2.0, -2.0]) / 3.0
    for r in (0.3e-6, 0.6e-6, 0.9e-6):                       # m
        # every vertex 20 grid spacings (10 um) from the others, then one pair r apart (lattice positions)
        cell.x[:] = np.arange(cell.n)[:, None] * np.array([20.0, 0.0, 0.0])
        nucleus.x[:] = np.arange(nucleus.n)[:, None] * np.array([20.0, 0.0, 0.0]) + np.array([0.0, 20.0, 0.0])
        nucleus.x[7] = cell.x[3] + direction * (r / dx)
        cell.f[:] = 0.0
        nucleus.f[:] = 0.0
        morse.add_forces()
        assert morse.pairs == 1
        f_cell = cell.f[3] * force_unit                         # N
        f_nuc = nucleus.f[7] * force_unit
        y = np.exp(-alpha * (r - r_min))
        magnitude = 2 * eps * alpha * (y * y - y)              # -dU/dr of Eq. 17, N
        assert np.linalg.norm(f_cell) == pytest.approx(magnitude, rel=1e-6, abs=0)
        np.testing.assert_allclose(f_cell, -magnitude * direction, rtol=1e-6)     # pushed away from the nucleus
        np.testing.assert_allclose(f_nuc, -f_cell, rtol=1e-12)                     # action = reaction
        assert np.count_nonzero(cell.f) == 3 and np.count_nonzero(nucleus.f) == 3


def test_the_box_of_the_points_is_numpys_min_and_max_and_a_blow_up_is_not_bounded():
    """``_box`` (one pass) against numpy's column min and max on random points; a NaN or an infinite
    coordinate anywhere makes ``_bounded`` false, ``build_cell_list`` empty and the pair kernel report a
    blow-up (-1), as numpy's extent did."""
    from plugins.contacts.pair import _box, _bounded, build_cell_list
    rng = np.random.default_rng(7)
    x = rng.normal(size=(500, 3)) * [3.0, 0.5, 10.0]
    lo, hi, finite = _box(x)
    assert finite and lo == tuple(x.min(axis=0)) and hi == tuple(x.max(axis=0))
    assert _bounded(x, 0.5)
    for bad in (np.nan, np.inf, -np.inf):
        for axis in range(3):
            y = x.copy()
            y[123, axis] = bad
            assert not _bounded(y, 0.5)
            assert not build_cell_list(y, 0.5)[4]
            # inside the fastmath pair kernel too (its callees inherit fastmath unless they set it off)
            f = np.zeros_like(x)
            assert P.add_pair_repulsion(y, x + 0.1, L.MORSE, 1.0, 1.0, 1.0, 0.5, f, f.copy())[0] == -1
            assert P.add_pair_repulsion(x + 0.1, y, L.MORSE, 1.0, 1.0, 1.0, 0.5, f, f.copy())[0] == -1
