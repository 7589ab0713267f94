"""The contact of a membrane with itself (plugins/contacts/self_contact.py): each vertex repelled from its own
membrane's triangles beyond its ring, with the soft-sphere force less its value at the cut-off."""
import numpy as np
import pytest

from core.errors import SceneError
from plugins.contacts.laws import SOFT_SPHERE, SoftSphereLaw
from plugins.contacts.self_contact import add_self_repulsion, vertex_rings
from tests.system.test_coupling import capsule_scene


def sheet(n: int, h: float, z: float, first: int = 0):
    """A flat n x n grid of spacing h at height z, split into triangles: (positions, triangles, edges)."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = np.column_stack([i.ravel() * h, j.ravel() * h, np.full(n * n, z)])
    tri, edges = [], set()
    for a in range(n - 1):
        for b in range(n - 1):
            v = [first + a * n + b, first + (a + 1) * n + b, first + (a + 1) * n + b + 1, first + a * n + b + 1]
            tri += [(v[0], v[1], v[2]), (v[0], v[2], v[3])]
            edges |= {tuple(sorted(e)) for e in [(v[0], v[1]), (v[1], v[2]), (v[2], v[0]), (v[2], v[3]), (v[3], v[0])]}
    return x, np.array(tri, np.int64), np.array(sorted(edges), np.int64)


def test_two_sheets_of_one_membrane_repel_with_the_shifted_law():
    """Two aligned sheets a gap g apart, one membrane: every vertex's closest point beyond its ring is the
    vertex facing it across the gap, so each gets its own push F(g) - F(r_cut) away from the other sheet and
    the reaction of the facing vertex's push, in all 2 (F(g) - F(r_cut)) (soft sphere, F = n a r^-(n+1));
    the forces sum to zero."""
    n, h, g, r_cut = 6, 1.0, 0.3, 0.5
    xa, ta, ea = sheet(n, h, 0.0)
    xb, tb, eb = sheet(n, h, g, first=n * n)
    x, tri, edges = np.vstack([xa, xb]), np.vstack([ta, tb]), np.vstack([ea, eb])
    start, ring = vertex_rings(x.shape[0], edges)
    law = SoftSphereLaw(2e-3, 1.2)
    f = np.zeros_like(x)
    fc = law.force(r_cut)
    hits, rmin = add_self_repulsion(x, tri, start, ring, SOFT_SPHERE, *law.kernel_params(), r_cut, fc, f)
    assert hits == 2 * n * n and rmin == pytest.approx(g, rel=1e-12)
    push = 2 * (law.force(g) - fc)
    np.testing.assert_allclose(f[:n * n, 2], -push, rtol=1e-10)
    np.testing.assert_allclose(f[n * n:, 2], push, rtol=1e-10)
    np.testing.assert_allclose(f[:, :2], 0.0, atol=1e-12 * push)
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * push


def test_beyond_the_range_and_within_the_ring_nothing_acts():
    """The same sheets a gap beyond r_cut apart feel nothing, and so does one sheet on its own (its nearest
    triangles beyond each vertex's ring lie an edge away, beyond r_cut)."""
    n, h, r_cut = 5, 1.0, 0.5
    xa, ta, ea = sheet(n, h, 0.0)
    xb, tb, eb = sheet(n, h, 0.6, first=n * n)
    law = SoftSphereLaw(2e-3, 1.2)
    for x, tri, edges in [(np.vstack([xa, xb]), np.vstack([ta, tb]), np.vstack([ea, eb])), (xa, ta, ea)]:
        start, ring = vertex_rings(x.shape[0], edges)
        f = np.zeros_like(x)
        hits, _ = add_self_repulsion(x, tri, start, ring, SOFT_SPHERE, *law.kernel_params(), r_cut, law.force(r_cut), f)
        assert hits == 0 and not f.any()


def test_vertex_rings_are_each_vertex_and_its_neighbours():
    start, ring = vertex_rings(4, np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]]))
    assert [sorted(ring[start[v]:start[v + 1]]) for v in range(4)] == [[0, 1, 2, 3], [0, 1, 2], [0, 1, 2, 3], [0, 2, 3]]
    start, ring = vertex_rings(5, np.array([[0, 1], [1, 2], [2, 3], [3, 4]]), rings=2)     # a chain
    assert [sorted(ring[start[v]:start[v + 1]]) for v in range(5)] == [[0, 1, 2], [0, 1, 2, 3], [0, 1, 2, 3, 4],
                                                                       [1, 2, 3, 4], [2, 3, 4]]


def self_contact_scene(**cfg):
    scene, _ = capsule_scene("friction-ibm")
    scene["components"]["contact"] = ["membrane-self"]
    scene["contact"] = {"membrane-self": cfg}
    return scene


@pytest.mark.parametrize("r_cut", [3e-7, 2e-8])
def test_a_flattened_cell_is_pushed_apart_and_keeps_its_momentum(make_sim, r_cut):
    """A 200-vertex cell (radius 3 um) squashed in z until its top and bottom come within the range: the top
    is pushed up, the bottom down, and the membrane's forces sum to zero; the undeformed cell feels nothing.
    A range 300 times shorter than the cell works as well (no blow-up is reported for a large cell)."""
    sim = make_sim(self_contact_scene(r_cut=r_cut))
    m = sim.components["membrane_model"].membranes[0]
    contact = sim.components["contact"][0]
    m.f[...] = 0.0
    contact.add_forces()
    assert contact.pairs == 0 and not m.f.any()
    c = m.x.mean(axis=0)
    m.x[:, 2] = c[2] + (m.x[:, 2] - c[2]) * 0.5 * r_cut / 3e-6      # 6 um tall -> half the range
    contact.add_forces()
    assert contact.pairs > 0
    up = m.x[:, 2] > c[2]
    assert m.f[up, 2].sum() > 0 and m.f[~up, 2].sum() < 0
    assert np.abs(m.f.sum(axis=0)).max() < 1e-10 * np.abs(m.f).max()


@pytest.mark.parametrize("cfg, field, match", [({"membrane": "core"}, "membrane", "core"),
                                               ({"r_cut": -1e-7}, "r_cut", "r_cut"),
                                               ({"r_cut": 2e-6}, "r_cut", "beyond each vertex's ring")])
def test_a_contact_that_cannot_work_is_refused_by_name(make_sim, cfg, field, match):
    with pytest.raises(SceneError, match=match) as err:
        make_sim(self_contact_scene(**cfg))
    assert str(err.value).startswith(f"contact.membrane-self.{field} = ")


def brute_force(x, tri, start, ring, law, r_cut):
    """The contact by its definition, over every triangle: for each vertex the nearest triangle beyond its ring
    (closest point by pair.closest_point_on_triangle) and the shifted law, the reaction by barycentric weights."""
    from plugins.contacts.pair import closest_point_on_triangle
    f = np.zeros_like(x)
    fc = law.force(r_cut)
    for p in range(x.shape[0]):
        own = set(ring[start[p]:start[p + 1]])
        best = (r_cut, None)
        for t, (a, b, c) in enumerate(tri):
            if own & {a, b, c}:
                continue
            w = closest_point_on_triangle(*x[p], *x[a], *x[b], *x[c])
            q = w[0] * x[a] + w[1] * x[b] + w[2] * x[c]
            r = np.linalg.norm(x[p] - q)
            if r < best[0]:
                best = (r, (t, w, q))
        if best[1] is None:
            continue
        r, (t, w, q) = best
        force = (law.force(max(r, 0.1 * r_cut)) - fc) * (x[p] - q) / r
        f[p] += force
        for v, wv in zip(tri[t], w):
            f[v] -= wv * force
    return f


def test_the_search_finds_what_every_triangle_would_give_on_a_crumpled_membrane():
    """A sphere crushed into a crumpled pancake, with some triangles stretched far beyond the others' size
    (the search's separate list of large triangles): the kernel's forces are those of the contact's definition
    over every triangle (fractional barycentric weights included)."""
    from membranes.mesh import sphere
    mesh = sphere(300, 3.0)
    rng = np.random.default_rng(4)
    x = mesh.vertices.copy()
    x[:, 2] *= 0.05
    x += rng.normal(0, 0.05, x.shape)
    x[:5] *= 1.8                                          # a few long edges: large triangles
    start, ring = vertex_rings(x.shape[0], mesh.edges, 2)
    law, r_cut = SoftSphereLaw(2e-3, 1.2), 0.35
    f = np.zeros_like(x)
    hits, _ = add_self_repulsion(x, mesh.triangles, start, ring, SOFT_SPHERE, *law.kernel_params(), r_cut,
                                 law.force(r_cut), f)
    assert hits > 50
    np.testing.assert_allclose(f, brute_force(x, mesh.triangles, start, ring, law, r_cut), rtol=1e-9,
                               atol=1e-12 * np.abs(f).max())


def test_a_blown_up_membrane_stops_the_run_by_name(make_sim):
    """A non-finite position is a blow-up (SimulationError, BLEW_UP), found before the kernel bins anything."""
    from core.errors import BLEW_UP, SimulationError
    sim = make_sim(self_contact_scene())
    m = sim.components["membrane_model"].membranes[0]
    m.x[3, 1] = np.nan
    with pytest.raises(SimulationError, match="blew up") as err:
        sim.components["contact"][0].add_forces()
    assert err.value.outcome == BLEW_UP
