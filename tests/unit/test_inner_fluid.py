"""A viscosity that varies in space (flowsolvers.inner_fluid): the per-node-rate kernel, the nodes inside a
membrane, and the stress continuity across a viscosity jump."""
import numpy as np
import pytest

from flowsolvers import kernels
from flowsolvers.inner_fluid import paint_inside
from membranes.forces import winding_numbers
from membranes.mesh import sphere
from tests.conftest import lattice_units, run_to_steady


@pytest.mark.parametrize("pattern, precision", [("pull", "f64"), ("aa-shift", "f64"), ("aa-local", "f64"),
                                                ("pull", "f32")])
def test_uniform_rate_fields_give_the_uniform_kernel(pattern, precision):
    """The per-node-rate kernel with the same rates on every node is the uniform kernel up to rounding. (The
    unrolled copies, for lattices of 1e5 nodes and more, share the collision code generated here; comparing
    them too would compile for some 80 s.)"""
    shape = (5, 6, 13)
    rng = np.random.default_rng(3)
    dt = np.float64 if precision == "f64" else np.float32
    f = rng.normal(0.0, 1e-3, (19,) + shape).astype(dt)
    fluid = np.ones(shape, dt)
    fluid[0] = 0.0
    force = rng.normal(0.0, 1e-5, (3,) + shape).astype(dt)
    wp, wm = dt(1 / 0.8), dt(1 / (0.5 + 0.1875 / 0.3))
    out = []
    for variable in (False, True):
        k = kernels.StreamCollide(precision, shape, 1, pattern, unroll=False, variable_rates=variable)
        src, dst = f.copy(), (f.copy() if pattern != "pull" else np.zeros_like(f))
        rates = (np.full(shape, wp), np.full(shape, wm)) if variable else (wp, wm)
        rho, u = np.zeros(shape, dt), np.zeros((3,) + shape, dt)
        k(src, dst, fluid, *rates, dt(1e-6), dt(0.0), dt(0.0), force, rho, u)
        out.append((dst, rho, u))
    tol = 1e-15 if precision == "f64" else 1e-6
    for a, b in zip(*out):
        np.testing.assert_allclose(b, a, rtol=0, atol=tol * max(1.0, np.abs(a).max()))


def test_each_node_collides_with_its_own_rates():
    """Rates A on a random half of the nodes, B on the rest (along all three axes): the pull kernel collides each
    node with the populations it pulled and its own rates, so one step equals the uniform kernel's step at A on
    the A nodes and at B on the B nodes, node by node (what an axis mix-up of the rate fields would break)."""
    shape = (6, 7, 11)
    rng = np.random.default_rng(5)
    f = rng.normal(0.0, 1e-3, (19,) + shape)
    fluid = np.ones(shape)
    force = rng.normal(0.0, 1e-5, (3,) + shape)
    a_nodes = rng.random(shape) < 0.5
    rates = {"A": (1 / 0.8, 1 / (0.5 + 0.1875 / 0.3)), "B": (1 / 2.3, 1 / (0.5 + 0.1875 / 1.8))}
    uniform = kernels.StreamCollide("f64", shape, 1, "pull", unroll=False)
    steps = {}
    for name, (wp, wm) in rates.items():
        dst = np.zeros_like(f)
        uniform(f, dst, fluid, wp, wm, 1e-6, 0.0, 0.0, force)
        steps[name] = dst
    variable = kernels.StreamCollide("f64", shape, 1, "pull", unroll=False, variable_rates=True)
    wp = np.where(a_nodes, rates["A"][0], rates["B"][0])
    wm = np.where(a_nodes, rates["A"][1], rates["B"][1])
    dst = np.zeros_like(f)
    variable(f, dst, fluid, wp, wm, 1e-6, 0.0, 0.0, force)
    expected = np.where(a_nodes[None], steps["A"], steps["B"])
    np.testing.assert_allclose(dst, expected, rtol=0, atol=1e-15)


def _inside_by_winding(x, tri, shape):
    """Nodes [z, y, x] inside the mesh by the winding number, the mesh's periodic images included."""
    n0, n1, n2 = shape
    k, j, i = np.meshgrid(np.arange(n2), np.arange(n1), np.arange(n0), indexing="ij")
    pts = np.column_stack([k.ravel(), j.ravel(), i.ravel()]).astype(float)
    inside = np.zeros(shape, bool)
    for image in np.ndindex(3, 3, 3):
        shift = (np.array(image) - 1) * np.array([n2, n1, n0])
        w = np.zeros(len(pts))
        winding_numbers(pts, x - shift, tri, w)
        inside[pts[:, 2].astype(int), pts[:, 1].astype(int), pts[:, 0].astype(int)] |= w > 0.5
    return inside


@pytest.mark.parametrize("center", [(10.0, 9.0, 8.0), (10.37, 9.61, 8.25)])
def test_nodes_inside_a_mesh_are_those_of_the_winding_number(center):
    """paint_inside (crossings along x lines) against the generalised winding number (solid angles, an
    independent test), node by node, for a sphere on and off the grid's lines; and the count against the
    mesh's volume."""
    shape = (17, 19, 21)                      # a0 = z, a1 = y, a2 = x
    mesh = sphere(500, radius=5.3, center=center)
    x, tri = mesh.vertices, mesh.triangles
    rates = np.zeros((2,) + shape)
    listed = np.zeros(rates[0].size, np.int64)
    n = paint_inside(x, tri, rates, 1.5, 1.25, listed)
    painted = rates[0] == 1.5
    assert np.all(rates[1][painted] == 1.25) and np.all(rates[1][~painted] == 0.0)
    assert n == painted.sum()
    assert np.array_equal(np.sort(listed[:n]), np.flatnonzero(painted))      # the list reset_nodes undoes
    reference = _inside_by_winding(x, tri, shape)
    assert np.array_equal(painted, reference), np.argwhere(painted != reference)[:5]
    from membranes.forces import volume
    assert n == pytest.approx(volume(x, tri), rel=0.05)


def test_nodes_inside_wrap_around_the_periodic_x_axis():
    """A mesh across the lattice's end in x paints the nodes at both ends, as many as when it is not."""
    shape = (15, 15, 16)
    rates = np.zeros((2,) + shape)
    m = sphere(300, radius=4.2, center=(1.3, 7.2, 7.1))
    n = paint_inside(m.vertices, m.triangles, rates, 1.0, 1.0, np.zeros(rates[0].size, np.int64))
    assert rates[0][:, :, 0].any() and rates[0][:, :, -1].any()
    shifted = np.zeros((2,) + shape)
    m2 = sphere(300, radius=4.2, center=(9.3, 7.2, 7.1))
    assert n == paint_inside(m2.vertices, m2.triangles, shifted, 1.0, 1.0, np.zeros(rates[0].size, np.int64))


def test_two_layer_couette_flow_carries_one_shear_stress(make_sim):
    """Plates at y = 0 and H moving at -U and +U, the upper half of the nodes 4 x as viscous: in the steady
    flow the shear stress mu du/dy is the same in both layers (momentum conservation), so the slopes are in
    the ratio 4 : 1, and the profile is the two-layer Couette solution with the jump halfway between the two
    node rows (interface at y = H / 2)."""
    U, H, ratio = 0.05, 12e-6, 4.0
    sim = make_sim({"units": lattice_units(0.6), "components": {"flow_solver": "lbm-d3q19", "geometry": "slab",
                                                                "collision": "trt"},
                    "geometry": {"length": 1e-6, "height": H, "depth": 1e-6,
                                 "lower_wall_velocity": [-U, 0, 0], "upper_wall_velocity": [U, 0, 0]}})
    solver = sim.components["flow_solver"]
    rates = solver.request_rate_fields()
    wp, wm = solver.rates_for_viscosity(ratio * solver.viscosity, "test")
    ny = solver.solid.shape[1]                # [z, y, x]; the wall nodes are rows 0 and ny - 1
    upper = np.arange(ny) >= 1 + 6
    rates[0][:, upper, :] = wp
    rates[1][:, upper, :] = wm
    run_to_steady(sim, tolerance=1e-12)
    u = solver.fields()["velocity"].value()[0, 1:-1, 0, 0]
    y = (np.arange(12) + 0.5) * 1e-6
    slope_lower = np.polyfit(y[:5], u[:5], 1)[0]
    slope_upper = np.polyfit(y[7:], u[7:], 1)[0]
    assert slope_lower / slope_upper == pytest.approx(ratio, rel=1e-3)
    # two-layer Couette: tau = 2U / (h / mu1 + h / mu2), h = H/2; u = -U + tau y / mu1 below, U - tau (H - y) / mu2 above
    h = H / 2
    stress = 2 * U / (h + h / ratio)          # in units of mu1
    exact = np.where(y < h, -U + stress * y, U - stress * (H - y) / ratio)
    np.testing.assert_allclose(u, exact, rtol=0, atol=1e-3 * U)
    # the viscosity field the output writes
    mu = solver.fields()["viscosity"].value()[0, :, 0]
    assert mu[1] == pytest.approx(solver.viscosity) and mu[-2] == pytest.approx(ratio * solver.viscosity)


@pytest.mark.parametrize("coupling", ["friction-ibm", "peskin-ibm"])
def test_a_viscous_capsule_in_uniform_flow_moves_with_the_fluid_and_carries_its_viscosity(make_sim, coupling):
    """A capsule 10 x as viscous inside, in a uniform flow: a uniform flow has no shear, so it moves with the
    fluid as the plain capsule does (tests/system/test_coupling.py); after it has moved, the nodes holding the
    inner viscosity are those the winding number puts inside the mesh, and the total momentum of fluid and
    vertices is what it was (the collision conserves momentum at any rate)."""
    from tests.system.test_coupling import capsule_scene
    scene, U = capsule_scene(coupling)
    scene["membrane_model"]["cell"]["inner_viscosity"] = 1e-2
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    m = sim.components["membrane_model"].membranes[0]

    def momentum():             # less half the vertices' last force: the Guo half force in u (test_coupling.py)
        rho, u = solver.moments()
        return (rho * u).reshape(3, -1).sum(axis=1) + (m.mass * m.v.sum(axis=0) - 0.5 * m.f.sum(axis=0)
                                                       if coupling == "friction-ibm" else 0)

    sim.run(steps=1000)
    p0 = momentum()
    x0 = m.centroid().copy()
    sim.run(steps=500)
    drift = (m.centroid() - x0) / 500
    fluid = solver.moments()[1].reshape(3, -1).mean(axis=1)
    np.testing.assert_allclose(drift, fluid, atol=0.01 * 0.01)
    np.testing.assert_allclose(momentum(), p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    x_painted = m.x.copy()
    sim.run(steps=1)                          # the rates are set before each fluid step, from these positions
    mu = np.transpose(solver.fields()["viscosity"].value(), (2, 1, 0))      # [z, y, x]
    assert np.array_equal(mu > 5e-3, _inside_by_winding(x_painted, m.triangles, solver.solid.shape))
    assert np.unique(mu).tolist() == pytest.approx([1e-3, 1e-2])
    assert sim.derived()["cell_inner_viscosity"] == 1e-2


def test_a_nucleus_with_its_own_viscosity_holds_it_inside_the_cytoplasm(make_sim):
    """Cell 10 x, nucleus 30 x the buffer's viscosity: the nodes inside the nucleus hold the nucleoplasm's, those
    inside the cell and outside the nucleus the cytoplasm's (by the winding number); the guard reports both
    inner relaxation times."""
    from core.stability import check_scene
    from tests.system.test_coupling import capsule_scene
    scene, _ = capsule_scene("friction-ibm")
    scene["membrane_model"]["cell"]["inner_viscosity"] = 1e-2
    scene["membrane_model"]["nucleus"] = {"vertices": 0, "radius": 1.6e-6, "center": [8.3e-6, 7.9e-6, 8.1e-6],
                                          "inner_viscosity": 3e-2}
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    cell, nucleus = sim.components["membrane_model"].membranes
    mu = np.transpose(solver.fields()["viscosity"].value(), (2, 1, 0))
    in_cell = _inside_by_winding(cell.x, cell.triangles, solver.solid.shape)
    in_nucleus = _inside_by_winding(nucleus.x, nucleus.triangles, solver.solid.shape)
    assert in_nucleus.sum() > 0 and (in_cell & ~in_nucleus).sum() > 0
    assert np.all(mu[in_nucleus] == pytest.approx(3e-2))
    assert np.all(mu[in_cell & ~in_nucleus] == pytest.approx(1e-2))
    assert np.all(mu[~in_cell] == pytest.approx(1e-3))
    limits = [lim for lim in check_scene(sim) if "inner_viscosity" in lim.path]
    assert {lim.path for lim in limits} == {"membrane_model.cell.inner_viscosity",
                                            "membrane_model.nucleus.inner_viscosity"}
    assert all(lim.ok for lim in limits)


@pytest.mark.parametrize("value, match", [(-1e-3, "inner_viscosity"), (1e-7, "tau = .* must exceed 1/2")])
def test_an_inner_viscosity_out_of_range_is_refused_by_name(make_sim, value, match):
    from core.errors import SceneError
    from tests.system.test_coupling import capsule_scene
    scene, _ = capsule_scene("friction-ibm")
    scene["membrane_model"]["cell"]["inner_viscosity"] = value
    with pytest.raises(SceneError, match=match) as err:
        make_sim(scene)
    assert "membrane_model.cell.inner_viscosity" in str(err.value)


def test_a_flung_mesh_sets_nothing():
    """Positions not finite, or a mesh wider than the lattice (a vertex flung away between two integrity checks),
    return -1 and leave the rates as they were (the membranes' check reports the blow-up)."""
    shape = (9, 9, 9)
    m = sphere(100, radius=3.0, center=(4.0, 4.0, 4.0))
    for bad in (np.nan, 1e9):
        x = m.vertices.copy()
        x[7, 1] = bad
        rates = np.zeros((2,) + shape)
        assert paint_inside(x, m.triangles, rates, 1.0, 1.0, np.zeros(rates[0].size, np.int64)) == -1
        assert not rates.any()


def test_a_restored_state_gets_its_own_rates(make_sim):
    """After a rewind (restore of a snapshot) the rates are those of the restored membrane at once, not of the
    positions the run had reached (the output's viscosity field of a failed run's last good state)."""
    from tests.system.test_coupling import capsule_scene
    scene, U = capsule_scene("friction-ibm")
    scene["membrane_model"]["cell"]["inner_viscosity"] = 1e-2
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    m = sim.components["membrane_model"].membranes[0]
    snap = sim.snapshot()
    x0 = m.x.copy()
    m.x += np.array([3.0, 0.0, 0.0])
    sim.run(steps=1)                          # rates now from the moved cell
    sim.restore(snap)
    mu = np.transpose(solver.fields()["viscosity"].value(), (2, 1, 0))
    assert np.array_equal(mu > 5e-3, _inside_by_winding(x0, m.triangles, solver.solid.shape))
