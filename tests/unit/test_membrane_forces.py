"""Spring-network forces (Eq. 7-11): zero at rest, momentum conserving, invariant, energy gradients."""
import math

import numba
import numpy as np
import pytest
from scipy.integrate import quad

from membranes import forces as F
from tests import reference_kernels as R
from membranes.mesh import dihedral_angles, enclosed_volume, read_off, sphere, triangle_areas, write_off, write_vtk

MESH = sphere(162, 5.0)
REF = MESH.reference()


def all_forces(x, ks=0.7, kal=0.5, kag=0.3, kb=0.05, kv=0.9, neo=True):
    f = np.zeros_like(x)
    F.add_stretching(x, MESH.edges, REF.edge_length, ks, neo, f)
    R.add_local_area(x, MESH.triangles, REF.triangle_area, kal, f)
    R.add_global_area(x, MESH.triangles, REF.area, kag, f)
    F.add_bending(x, MESH.wings, REF.dihedral_angle, REF.dihedral_turn, kb, f)
    R.add_volume(x, MESH.triangles, REF.volume, kv, f)
    return f


def deformed(seed=1, amp=0.3):
    rng = np.random.default_rng(seed)
    x = MESH.vertices.copy()
    x[:, 0] *= 1.2
    return x + amp * rng.standard_normal(x.shape)


def rotation(seed=2):
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_mesh_has_requested_vertices_and_is_closed():
    for n in (500, 2000, 3000):
        m = sphere(n, 6e-6)
        assert m.n_vertices == n
        assert len(m.triangles) == 2 * n - 4 and len(m.edges) == 3 * n - 6     # Euler: closed genus 0
        r = m.reference()
        assert r.edge_length.max() / r.edge_length.min() < 2.0                 # near-uniform
        assert r.area == pytest.approx(4 * np.pi * 36e-12, rel=0.01)
        assert r.volume == pytest.approx(4 / 3 * np.pi * 216e-18, rel=0.02)
        assert np.all(r.dihedral_angle > 0)                                    # convex, outward oriented


def test_mesh_files_round_trip(tmp_path):
    write_off(MESH, tmp_path / "c.off")
    back = read_off(tmp_path / "c.off")
    np.testing.assert_allclose(back.vertices, MESH.vertices)
    assert np.array_equal(back.triangles, MESH.triangles)
    flipped = tmp_path / "f.off"
    text = (tmp_path / "c.off").read_text().splitlines()
    nv = MESH.n_vertices
    text = text[:2 + nv] + [" ".join([t.split()[0], t.split()[1], t.split()[3], t.split()[2]]) for t in text[2 + nv:]]
    flipped.write_text("\n".join(text))
    assert enclosed_volume(read_off(flipped).vertices, read_off(flipped).triangles) > 0   # reoriented
    write_vtk(MESH, tmp_path / "c.vtk", point_data={"r": np.linalg.norm(MESH.vertices, axis=1)})
    assert "POLYGONS 320" in (tmp_path / "c.vtk").read_text()


def test_every_term_is_zero_on_the_reference_shape():
    np.testing.assert_allclose(all_forces(MESH.vertices.copy()), 0.0, atol=1e-12)


@pytest.mark.parametrize("neo", [True, False])
def test_forces_conserve_linear_momentum(neo):
    f = all_forces(deformed(), neo=neo)
    assert np.abs(f).max() > 0.1
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12 * np.abs(f).sum())


def test_forces_are_translation_and_rotation_invariant():
    x = deformed()
    f = all_forces(x)
    np.testing.assert_allclose(all_forces(x + np.array([3.0, -7.0, 11.0])), f, atol=1e-10)
    R = rotation()
    np.testing.assert_allclose(all_forces(x @ R.T), f @ R.T, atol=1e-10)


def test_stretching_volume_global_area_and_bending_are_energy_gradients():
    """Each force is -grad of its energy; the global area's is AREA_CONVENTION (1/2, OIF's) times it."""
    x = deformed(amp=0.2)
    ks, kag, kv, kb = 0.7, 0.3, 0.9, 0.05
    kap = lambda s: (np.sqrt(s) + s**-2.5) / (s + s**-3)  # noqa: E731 (Eq. 7)

    def stretch_energy(y):
        l = np.linalg.norm(y[MESH.edges[:, 1]] - y[MESH.edges[:, 0]], axis=1)
        return sum(ks * l0**2 * quad(lambda s: kap(s) * (s - 1.0), 1.0, li / l0)[0] for li, l0 in zip(l, REF.edge_length))

    energies = {
        "stretching": (stretch_energy, lambda f: F.add_stretching(x, MESH.edges, REF.edge_length, ks, True, f)),
        "volume": (lambda y: kv * (enclosed_volume(y, MESH.triangles) - REF.volume) ** 2 / (2 * REF.volume),
                   lambda f: R.add_volume(x, MESH.triangles, REF.volume, kv, f)),
        "global_area": (lambda y: 0.5 * kag * (triangle_areas(y, MESH.triangles).sum() - REF.area) ** 2
                        / (2 * REF.area),
                        lambda f: R.add_global_area(x, MESH.triangles, REF.area, kag, f)),
        "bending": (lambda y: 0.5 * kb * ((dihedral_angles(y, MESH.wings) - REF.dihedral_angle) ** 2).sum(),
                    lambda f: F.add_bending(x, MESH.wings, REF.dihedral_angle, REF.dihedral_turn, kb, f)),
    }
    rng = np.random.default_rng(5)
    for name, (energy, add) in energies.items():
        f = np.zeros_like(x)
        add(f)
        for v in rng.choice(len(x), 6, replace=False):
            for d in range(3):
                h = 1e-5
                xp, xm = x.copy(), x.copy()
                xp[v, d] += h
                xm[v, d] -= h
                g = -(energy(xp) - energy(xm)) / (2 * h)
                assert f[v, d] == pytest.approx(g, rel=1e-5, abs=1e-8), name


def test_fused_area_and_volume_pass_equals_the_separate_terms():
    x = deformed()
    a, b = np.zeros_like(x), np.zeros_like(x)
    R.add_local_area(x, MESH.triangles, REF.triangle_area, 0.5, a)
    R.add_global_area(x, MESH.triangles, REF.area, 0.3, a)
    R.add_volume(x, MESH.triangles, REF.volume, 0.9, a)
    s, v = F.add_area_and_volume(x, MESH.triangles, REF.triangle_area, 0.5, REF.area, 0.3, REF.volume, 0.9, b)
    np.testing.assert_allclose(b, a, atol=1e-13 * np.abs(a).max())
    assert s == pytest.approx(triangle_areas(x, MESH.triangles).sum()) and v == pytest.approx(
        enclosed_volume(x, MESH.triangles))


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("ks, kb", [(0.7, 0.05), (0.0, 0.05), (0.7, 0.0)])
def test_threaded_internal_forces_equal_the_separate_terms(threads, ks, kb):
    """The threaded pass (stretching and bending fused per edge) against the terms one at a time, also with
    either term off (ks = 0: a continuum in-plane law replaces the springs; kb = 0: no bending)."""
    x = deformed()
    f = np.zeros_like(x)
    F.add_internal_forces(x, MESH.edges, REF.edge_length, ks, True, MESH.triangles, REF.triangle_area, 0.5,
                          REF.area, 0.3, REF.volume, 0.9, MESH.wings, REF.dihedral_angle, REF.dihedral_turn, kb, f,
                          np.zeros((threads,) + x.shape))
    np.testing.assert_allclose(f, all_forces(x, ks=ks, kb=kb), atol=1e-12 * np.abs(f).max())


def test_local_area_pushes_a_stretched_triangle_back():
    x = MESH.vertices * 1.1          # every triangle 21 % larger
    f = np.zeros_like(x)
    R.add_local_area(x, MESH.triangles, REF.triangle_area, 1.0, f)
    radial = np.einsum("ij,ij->i", f, x / np.linalg.norm(x, axis=1)[:, None])
    assert np.all(radial < 0)


@pytest.mark.parametrize("term", ["local_area", "global_area"])
def test_inflated_sphere_feels_the_tension_of_its_area_modulus(term):
    """A sphere inflated by 5 % in radius: the virtual work of the area forces under the dilation,
    sum_i F_i . x_i = -T dS/ds = -2 T S, gives the isotropic tension T. With OIF's convention (ESPResSo 4.1.4,
    half the gradient of k dS^2 / (2 S0)) T = (k / 2) dS / S0 for the global term, and (k / 2) dS / S for
    the local term (its per-triangle virtual work is -k_al dA exactly). Independent of the mesh:
    S0 and S are the mesh's own areas."""
    from membranes.model import macroscopic_moduli
    mesh = sphere(2000, 6.0)
    ref = mesh.reference()
    x = mesh.vertices * 1.05
    S = triangle_areas(x, mesh.triangles).sum()
    f = np.zeros_like(x)
    k = 0.37
    if term == "local_area":
        R.add_local_area(x, mesh.triangles, ref.triangle_area, k, f)
        K = macroscopic_moduli(0.0, k, 0.0)["compression_modulus"]
        expected = K * (S - ref.area) / S
    else:
        R.add_global_area(x, mesh.triangles, ref.area, k, f)
        K = macroscopic_moduli(0.0, 0.0, k)["compression_modulus"]
        expected = K * (S - ref.area) / ref.area
    assert K == pytest.approx(k / 2)
    tension = -np.einsum("ij,ij->", f, x) / (2 * S)
    assert tension == pytest.approx(expected, rel=1e-10)
    # each vertex is pulled inwards, the radial force near the uniform Laplace share 2 T S / (n R)
    radial = np.einsum("ij,ij->i", f, x / np.linalg.norm(x, axis=1)[:, None])
    assert np.median(-radial) == pytest.approx(2 * tension * S / (len(x) * 6.0 * 1.05), rel=0.05)


def test_local_area_is_half_the_energy_gradient_on_an_equilateral_triangle():
    """On an equilateral triangle the centroid form of Eq. 8 points along grad A, and equals OIF's convention:
    AREA_CONVENTION x (-grad of k_al (A - A0)^2 / (2 A0)) times A0 / A (exactly; 1 to first order in strain)."""
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, np.sqrt(3) / 2, 0.0]]) * 1.2
    tri = np.array([[0, 1, 2]])
    a0 = np.array([np.sqrt(3) / 4])
    kal = 0.8
    f = np.zeros_like(x)
    R.add_local_area(x, tri, a0, kal, f)
    area = lambda y: triangle_areas(y, tri).sum()  # noqa: E731
    energy = lambda y: kal * (area(y) - a0[0]) ** 2 / (2 * a0[0])  # noqa: E731
    g = np.zeros_like(x)
    for v in range(3):
        for d in range(3):
            h = 1e-6
            xp, xm = x.copy(), x.copy()
            xp[v, d] += h
            xm[v, d] -= h
            g[v, d] = -(energy(xp) - energy(xm)) / (2 * h)
    np.testing.assert_allclose(f, F.AREA_CONVENTION * g * a0[0] / area(x), rtol=1e-7, atol=1e-9)


def test_volume_term_restores_the_volume():
    """Overdamped relaxation x += mobility F: a compressed sphere returns to its reference volume."""
    x = MESH.vertices * 0.9
    for _ in range(3000):
        f = np.zeros_like(x)
        R.add_volume(x, MESH.triangles, REF.volume, 5.0, f)
        F.add_stretching(x, MESH.edges, REF.edge_length, 0.2, True, f)
        x += 0.05 * f
    assert enclosed_volume(x, MESH.triangles) == pytest.approx(REF.volume, rel=1e-3)


def test_moduli_conversions_eq12_16():
    from membranes.model import MembraneConfig, macroscopic_moduli
    c = MembraneConfig(shear_modulus=3.0310889132455354e-4, bending_modulus=5e-18 / np.sqrt(3))
    assert c.k_s == pytest.approx(7e-4)
    assert c.k_b == pytest.approx(5e-18)
    # Table II's cell (k_s = 7e-4, k_al = 2e-5, k_ag = 3e-4 N/m) by hand, Eq. 12-15:
    # G = 7e-4 sqrt(3)/4 = 3.0311e-4; K = 7e-4 sqrt(3)/2 + 2e-5/2 + 3e-4/2 = 6.0622e-4 + 1.6e-4 = 7.6622e-4 N/m;
    # Y = 4 K G / (K + G) = 8.6876e-4 N/m (Eq. 14 is printed 4K/G / (K + G), not a modulus: read as 4KG / (K + G),
    # the 2D Young's modulus of a network with these K and G); nu = (K - G) / (K + G) = 0.43308
    m = macroscopic_moduli(7e-4, 2e-5, 3e-4)
    assert m["shear_modulus"] == pytest.approx(3.0311e-4, rel=1e-4)
    assert m["compression_modulus"] == pytest.approx(7.6622e-4, rel=1e-4)
    assert m["young_modulus"] == pytest.approx(8.6876e-4, rel=1e-4)
    assert m["poisson_ratio"] == pytest.approx(0.43308, rel=1e-4)


def test_nucleus_vertex_count_follows_the_equal_friction_rule(make_sim):
    """vertices = 0 for the nucleus gives it the cell's sqrt(S)/n, hence the same zeta by Eq. 19."""
    from tests.conftest import lattice_units
    scene = {"units": lattice_units(0.56),
             "components": {"flow_solver": "lbm-d3q19", "geometry": "periodic-box", "membrane_model": "oif-neohookean"},
             "geometry": {"length": 16e-6, "width": 16e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"vertices": 600, "radius": 6e-6, "center": [8e-6, 8e-6, 8e-6]},
                                "nucleus": {"vertices": 0, "radius": 3e-6, "center": [8e-6, 8e-6, 8e-6]}}}
    cell, nucleus = make_sim(scene).components["membrane_model"].membranes
    assert nucleus.n == 300
    ratio = lambda m: np.sqrt(m.reference.area) / m.n  # noqa: E731
    assert ratio(nucleus) == pytest.approx(ratio(cell), rel=0.01)


def test_winding_number_tells_inside_from_outside():
    pts = np.array([[0.0, 0, 0], [4.9, 0, 0], [5.2, 0, 0], [0, 0, -7.0], [3.0, 3.0, 3.0]])
    w = np.empty(len(pts))
    F.winding_numbers(pts, MESH.vertices, MESH.triangles, w)
    np.testing.assert_allclose(w[[0, 1]], 1.0, atol=1e-9)          # inside (the mesh has radius 5)
    np.testing.assert_allclose(w[[2, 3, 4]], 0.0, atol=1e-9)       # outside (|(3,3,3)| = 5.2)


def test_the_ray_crossing_count_is_the_winding_number_of_a_closed_mesh():
    """crossing_numbers (the containment check's) against winding_numbers (the solid-angle sum, Van Oosterom
    & Strackee 1983): the same integer on a sphere, on a dimpled one (concave, the rear of a squeezed cell)
    and on two overlapping spheres as one mesh (winding 2 in the overlap), each also with its vertices
    renumbered at random, for points spread over the box, points 0.2 % of the radius off the surface and
    points whose rays run through the mesh's own vertices (a tie the count must break the same way whatever
    the numbering); then points inside the renumbered sphere whose rays all run through one of its vertices
    (as a nucleus built from the cell's mesh, scaled, has them)."""
    from membranes.mesh import sphere
    rng = np.random.default_rng(7)
    s = sphere(800, 5.0)
    dimpled = s.vertices.copy()
    cap = dimpled[:, 0] < -2.0
    dimpled[cap, 0] = -2.0 - 0.8 * (dimpled[cap, 0] + 2.0)            # the cap pushed into the cell
    two = np.vstack([s.vertices, s.vertices + [3.0, 0.5, 0.0]])
    meshes = [(s.vertices, s.triangles), (dimpled, s.triangles),
              (two, np.vstack([s.triangles, s.triangles + len(s.vertices)]))]
    for x, tri in list(meshes):
        order = rng.permutation(len(x))                     # vertex k becomes order[k]
        y = np.empty_like(x)
        y[order] = x
        meshes.append((y, order[tri]))
    for x, tri in meshes:
        x, tri = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(tri, dtype=np.int64)
        near = x + rng.normal(scale=0.01, size=x.shape)
        grid = rng.uniform(x.min(0) - 1.0, x.max(0) + 1.0, (4000, 3))
        on_planes = grid[:500].copy()
        on_planes[:, 1:] = x[rng.integers(0, len(x), 500), 1:]        # rays through the vertices' y, z
        pts = np.vstack([grid, near, on_planes])
        w, c = np.empty(len(pts)), np.empty(len(pts), np.int64)
        F.winding_numbers(pts, x, tri, w)
        F.crossing_numbers(pts, x, tri, c)
        clear = np.abs(w - np.round(w)) < 1e-6                      # not on the surface itself
        assert clear.mean() > 0.99
        np.testing.assert_array_equal(c[clear], np.round(w[clear]).astype(np.int64))
        assert set(np.unique(c[clear])) <= {0, 1, 2}
    assert np.any(c == 2)                                              # the overlap was sampled
    x, tri = np.ascontiguousarray(meshes[3][0]), np.ascontiguousarray(meshes[3][1], dtype=np.int64)
    v = x[x[:, 0] > 1.0]                                               # vertices on the +x side
    inner = np.ascontiguousarray(np.column_stack([np.zeros(len(v)), v[:, 1], v[:, 2]]))
    c, w = np.empty(len(inner), np.int64), np.empty(len(inner))       # inside; each +x ray meets vertex v
    F.crossing_numbers(inner, x, tri, c)
    F.winding_numbers(inner, x, tri, w)
    assert np.all(np.abs(w - 1.0) < 1e-6)                              # all inside, none on the surface
    np.testing.assert_array_equal(c, 1)


def test_membrane_checks_name_what_broke(make_sim):
    from core.errors import SceneError, SimulationError
    from tests.conftest import lattice_units
    scene = {"units": lattice_units(0.56),
             "components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean"},
             "geometry": {"length": 16e-6, "height": 16e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"vertices": 300, "radius": 5e-6, "center": [8e-6, 8e-6, 8e-6]},
                                "nucleus": {"vertices": 0, "radius": 2.5e-6, "center": [8e-6, 8e-6, 8e-6]}}}
    sim = make_sim(scene)
    model = sim.components["membrane_model"]
    cell, nucleus = model.membranes
    assert model.violations() == []
    nucleus.x[0] += np.array([0.0, 0.0, 6.0])          # one nucleus vertex through the cell membrane
    top = int(np.argmax(cell.x[:, 1]))
    cell.x[top] += np.array([0.0, 4.0, 0.0])           # the top cell vertex into the wall, its edges stretched
    problems = " ".join(model.violations())
    assert "nucleus vertices are outside the cell" in problems
    assert "inside a wall" in problems and "stretched beyond" in problems
    with pytest.raises(SimulationError, match="at step") as e:
        model.check(sim)
    assert e.value.outcome == "lost physics"             # finite numbers, broken physics
    cell.v[5] = [0.8, 0.0, 0.0]                          # 0.8 grid spacings per step: a blow-up
    assert "moves at 0.8 grid spacings per step" in " ".join(model.violations())
    with pytest.raises(SimulationError) as e:
        model.check(sim)
    assert e.value.outcome == "blew up"                  # the stability map counts it as one
    bad = dict(scene, membrane_model=dict(scene["membrane_model"],
                                          nucleus={"vertices": 100, "radius": 2.5e-6, "center": [10.5e-6, 8e-6, 8e-6]}))
    with pytest.raises(SceneError, match="outside the cell"):
        make_sim(bad)


def test_lost_physics_can_be_reported_instead_of_stopping_but_a_blow_up_still_stops(make_sim):
    """membrane_model.on_lost_physics = "report" (the study-literal bundle): the broken checks are recorded with
    the step they first failed at and the run goes on; NaN or runaway vertices still stop it."""
    from core.errors import SimulationError
    from tests.conftest import lattice_units
    scene = {"units": lattice_units(0.56),
             "components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean"},
             "geometry": {"length": 16e-6, "height": 16e-6, "depth": 16e-6},
             "membrane_model": {"on_lost_physics": "report",
                                "cell": {"vertices": 300, "radius": 5e-6, "center": [8e-6, 8e-6, 8e-6]},
                                "nucleus": {"vertices": 0, "radius": 2.5e-6, "center": [8e-6, 8e-6, 8e-6]}}}
    sim = make_sim(scene)
    model = sim.components["membrane_model"]
    cell, nucleus = model.membranes
    assert model.derived()["lost_physics"] == ""
    sim.step = 40
    nucleus.x[0] += np.array([0.0, 0.0, 6.0])          # a nucleus vertex through the cell membrane
    model.check(sim, containment=True)                  # recorded, not raised
    sim.step = 60
    model.check(sim, containment=True)
    rec = model.lost_physics["nucleus outside the cell"]
    assert rec["first_step"] == 40 and rec["checks"] == 2
    assert "nucleus outside the cell from step 40" in model.derived()["lost_physics"]
    assert any("reported and not stopped" in line for line in model.summary())
    cell.v[5] = [0.8, 0.0, 0.0]                          # a blow-up stops the run all the same
    with pytest.raises(SimulationError) as e:
        model.check(sim)
    assert e.value.outcome == "blew up"
    model.restore(model.snapshot())                      # a rewind (or the failure's last good state) keeps it
    assert "nucleus outside the cell" in model.lost_physics


def test_bending_force_on_a_sliver_triangle_is_bounded_and_sums_to_zero():
    """A tip almost on its hinge (height 1e-6 of the hinge) must not get a kick 1e6 times the usual."""
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1e-6, 1e-7], [0.5, -0.8, 0.3]])
    wings = np.array([[0, 1, 2, 3]])
    f = np.zeros_like(x)
    F.add_bending(x, wings, np.array([0.0]), np.array([[1.0, 0.0]]), 1.0, f)
    theta = abs(dihedral_angles(x, wings)[0])
    # |grad theta| at a tip is 1 / max(height, SLIVER |e|) = 1 / 0.1 here
    assert np.linalg.norm(f[2]) <= theta / F.SLIVER * (1 + 1e-9)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)


@numba.njit
def _worst_atan2_error(y, x):
    """The largest |dihedral_atan2 - math.atan2| / |math.atan2| in units of the double's epsilon (an exact 0
    must come out 0)."""
    worst = 0.0
    for i in range(y.size):
        exact = math.atan2(y[i], x[i])
        diff = abs(F.dihedral_atan2(y[i], x[i]) - exact)
        e = diff / (abs(exact) * 2.220446049250313e-16) if exact != 0.0 else (math.inf if diff != 0.0 else 0.0)
        worst = max(worst, e)
    return worst


def test_the_dihedral_angles_atan2_agrees_with_libms_to_a_few_ulp():
    """dihedral_atan2 against math.atan2 (the C library's): points in all four quadrants over 16 decades of
    magnitude, the unit circle at 10^6 angles, and the axes and octant boundaries, within 4 ulp of the angle."""
    rng = np.random.default_rng(3)
    n = 400_000
    y = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8, n)
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8, n)
    assert _worst_atan2_error(y, x) <= 4.0
    th = np.linspace(-np.pi, np.pi, 1_000_001)
    assert _worst_atan2_error(np.sin(th), np.cos(th)) <= 4.0
    t8 = math.tan(math.pi / 8)
    edges = np.array([(0.0, 1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 1.0), (-1.0, -1.0), (t8, 1.0),
                      (1.0, t8), (-t8, -1.0), (1e-300, 1.0), (1.0, -1e-300)])
    assert _worst_atan2_error(edges[:, 0], edges[:, 1]) <= 4.0


@numba.njit
def _dihedral_changes(y, x, theta0, out):
    for i in range(y.shape[0]):
        out[i] = F.dihedral_change(y[i], x[i], theta0[i], math.cos(theta0[i]), math.sin(theta0[i]))


def test_the_bending_angle_change_is_the_difference_of_the_two_angles_and_is_never_wrapped():
    """dihedral_change(y, x, theta0) against math.atan2(y, x) - theta0 (libm's): near the reference angle (its
    reduced-arctangent path), far from it and across the +-pi seam (the difference of two angles, unwrapped as
    in the energy of Eq. 10: theta0 = 3, theta = -3 gives -6, not 2 pi - 6; an angle on the seam is where atan2
    puts it), within 2e-15 rad."""
    rng = np.random.default_rng(11)
    n = 200_000
    theta0 = rng.uniform(-np.pi, np.pi, n)
    near = theta0 + rng.normal(scale=0.05, size=n)
    far = rng.uniform(-np.pi, np.pi, n)
    for theta in (np.clip(near, -np.pi, np.pi), far):
        r = 10.0 ** rng.uniform(-6, 6, n)
        y, x = r * np.sin(theta), r * np.cos(theta)
        got = np.empty(n)
        _dihedral_changes(y, x, theta0, got)
        exact = np.array([math.atan2(y[i], x[i]) for i in range(n)]) - theta0
        assert np.abs(got - exact).max() <= 2e-15
    seam = np.array([3.0, -3.0, 3.1, -3.1, np.pi, -np.pi + 1e-12])
    theta = np.array([-3.0, 3.0, -3.12, 3.12, -np.pi + 1e-12, np.pi])
    y, x = np.sin(theta), np.cos(theta)
    # and angles on the seam itself (a wing folded flat onto itself), a reference angle within pi/8 of it:
    # atan2 puts them at +pi or -pi, and so must the change
    seam = np.concatenate([seam, [-3.0, 3.0, -np.pi, 3.0, -3.0, np.pi - 1e-13]])
    y = np.concatenate([y, [0.0, -1e-17, 0.0, -1e-300, 1e-300, 1e-17]])
    x = np.concatenate([x, [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0]])
    got = np.empty(seam.size)
    _dihedral_changes(y, x, seam, got)
    exact = np.arctan2(y, x) - seam
    np.testing.assert_allclose(got, exact, rtol=0, atol=2e-15)
    assert got[0] == pytest.approx(-6.0, abs=1e-12)
    assert got[6] == pytest.approx(np.pi + 3.0, abs=1e-12) and got[8] == pytest.approx(2 * np.pi, abs=1e-12)


def test_the_integrity_pass_gives_numpys_numbers_and_finds_nans():
    """F.integrity against numpy on a deformed sphere: the largest speed, the edges beyond a stretch of 1.2 and
    the largest stretch; a NaN velocity (speed NaN), then an infinite position, are reported as such."""
    rng = np.random.default_rng(5)
    x = deformed(seed=5, amp=0.4)
    v = rng.normal(size=x.shape)
    lam = np.linalg.norm(x[MESH.edges[:, 1]] - x[MESH.edges[:, 0]], axis=1) / REF.edge_length
    finite, speed, over, lam_max = F.integrity(x, v, MESH.edges, REF.edge_length, 1.2)
    assert finite and over == int(np.sum(lam > 1.2)) and 0 < over < len(lam)
    assert speed == pytest.approx(np.linalg.norm(v, axis=1).max(), rel=1e-14)
    assert lam_max == pytest.approx(lam.max(), rel=1e-14)
    v[7, 1] = np.nan
    assert np.isnan(F.integrity(x, v, MESH.edges, REF.edge_length, 1.2)[1])
    x[3, 2] = np.inf
    assert not F.integrity(x, v, MESH.edges, REF.edge_length, 1.2)[0]
