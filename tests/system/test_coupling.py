"""Fluid-membrane coupling: adjoint interpolation/spreading, momentum exchange, advection in uniform flow."""
import numpy as np
import pytest

from plugins.couplings import kernels as K
from tests import reference_kernels as R
from tests.conftest import lattice_units


@pytest.mark.parametrize("interp, spread", [(R.interpolate_trilinear, R.spread_trilinear),
                                            (K.interpolate_delta4, K.spread_delta4)])
def test_interpolation_and_spreading_are_adjoint(interp, spread):
    rng = np.random.default_rng(0)
    shape = (7, 9, 11)                       # [z, y, x]
    u = rng.standard_normal((3,) + shape)
    pos = rng.uniform(-2, 12, (40, 3))       # wraps periodically
    F = rng.standard_normal((40, 3))
    field = np.zeros_like(u)
    spread(field, pos, F, 1.0)
    np.testing.assert_allclose(field.sum(axis=(1, 2, 3)), F.sum(axis=0), rtol=1e-12)   # sum spread = sum applied
    out = np.zeros_like(F)
    interp(u, pos, out)
    assert np.sum(out * F) == pytest.approx(np.sum(u * field), rel=1e-12)             # <I u, F> = <u, S F>
    const = np.ones((3,) + shape) * np.array([1.0, -2.0, 0.5])[:, None, None, None]
    interp(const, pos, out)
    np.testing.assert_allclose(out, np.tile([1.0, -2.0, 0.5], (40, 1)), rtol=1e-12)   # partition of unity


def capsule_scene(coupling="friction-ibm", velocity=(0.01, 0.0, 0.0)):
    # tau = 0.56: time step 2e-8 s, so that Table II's stiff volume term stays inside the explicit
    # integrator's stability limit (at 1.7e-7 s it is not)
    units = lattice_units(0.56)
    scene = {"units": units,
             "components": {"flow_solver": "lbm-d3q19", "geometry": "periodic-box", "membrane_model": "oif-neohookean",
                            "fluid_coupling": coupling},
             "geometry": {"length": 16e-6, "width": 16e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"vertices": 200, "radius": 3e-6, "center": [8e-6, 8e-6, 8e-6]}}}
    return scene, np.array(velocity) * 1e-6 / units["time_step"]   # SI velocity for a lattice one


@pytest.mark.parametrize("coupling", ["friction-ibm", "peskin-ibm"])
def test_capsule_in_uniform_flow_moves_with_the_fluid(make_sim, coupling):
    scene, U = capsule_scene(coupling)
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    m = sim.components["membrane_model"].membranes[0]
    sim.run(steps=1000)                                        # the capsule picks up the flow
    x0 = m.centroid().copy()
    sim.run(steps=500)
    drift = (m.centroid() - x0) / 500                          # lattice velocity of the capsule
    fluid = solver.moments()[1].reshape(3, -1).mean(axis=1)   # the fluid's mean velocity
    # with friction the vertices' mass shares the fluid's momentum: U M_fluid / (M_fluid + M_vertices)
    expected = 0.01 * 4096 / (4096 + m.n * m.mass) if coupling == "friction-ibm" else 0.01
    assert fluid[0] == pytest.approx(expected, rel=1e-3)
    np.testing.assert_allclose(drift, fluid, atol=0.01 * 0.01)
    assert m.volume() == pytest.approx(m.reference.volume, rel=2e-3)


def test_friction_coupling_conserves_total_momentum(make_sim):
    """Fluid + vertex momentum is constant: the friction force on the vertices is spread back exactly. The
    fluid's velocity carries half the last step's force on it (Guo), the opposite of the friction on the
    vertices, so the total less half the vertices' force is conserved to rounding (it drifted 7e-4 of the
    total before that term was counted, and the test allowed 1e-3)."""
    scene, U = capsule_scene("friction-ibm", velocity=(0.0, 0.0, 0.0))
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    m = sim.components["membrane_model"].membranes[0]
    m.v[:, 0] = 0.02                                           # kick the capsule
    rng = np.random.default_rng(3)
    m.x += 0.05 * rng.standard_normal(m.x.shape)               # and deform it a little

    def momentum():
        rho, u = solver.moments()
        fluid = (rho * u).reshape(3, -1).sum(axis=1)
        return fluid + m.mass * m.v.sum(axis=0) - 0.5 * m.f.sum(axis=0)

    p0 = momentum()
    for _ in range(3):
        sim.run(steps=100)
        np.testing.assert_allclose(momentum(), p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    assert np.abs(solver.moments()[1]).max() > 1e-4            # the fluid has been set moving


def test_soft_sphere_wall_pushes_vertices_off_the_wall(make_sim):
    """Eq. 26: U = a r^-1.2 within r_cut of a wall; force 1.2 a r^-2.2 along the wall normal."""
    scene = {"units": lattice_units(0.56),
             "components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean",
                            "fluid_coupling": "friction-ibm", "contact": "soft-sphere-wall"},
             "geometry": {"length": 16e-6, "height": 10e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"vertices": 200, "radius": 3e-6, "center": [8e-6, 3.05e-6, 8e-6]}},
             "contact": {"cutoff": 1e-7}}
    sim = make_sim(scene)
    model, wall, units = sim.components["membrane_model"], sim.components["contact"], sim.units
    m = model.membranes[0]
    p = model.positions_si(m)
    lowest = np.argmin(p[:, 1])
    r = p[lowest, 1]                       # distance to the plate at y = 0
    assert r < 1e-7
    m.f[...] = 0.0
    wall.add_forces()
    f_si = units.from_lattice(m.f[lowest], "force")
    a = wall.cfg.strength
    assert f_si[1] == pytest.approx(1.2 * a * r**-2.2, rel=1e-5)
    assert abs(f_si[0]) < 1e-6 * f_si[1] and abs(f_si[2]) < 1e-6 * f_si[1]
    far = np.nonzero(p[:, 1] > 1e-7)[0]
    assert np.all(m.f[far] == 0.0)


@pytest.mark.parametrize("stencil", ["delta4", "trilinear"])
def test_fluid_only_stencil_keeps_the_reaction_off_the_wall(make_sim, stencil):
    """fluid_coupling.near_walls = 'fluid-only' in a scene: a capsule touching the lower plate, kicked; one
    friction exchange puts no force on the plate's solid nodes, and the force on the fluid is minus the force
    on the vertices (exactly: the solver's mask reaches the kernels in the fields' layout). With the full
    stencil part of the reaction lands on solid nodes."""
    scene = {"units": lattice_units(0.56),
             "components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean",
                            "fluid_coupling": "friction-ibm"},
             "geometry": {"length": 16e-6, "height": 10e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"vertices": 200, "radius": 3e-6, "center": [8e-6, 3.3e-6, 8e-6]}},
             "fluid_coupling": {"stencil": stencil}}
    on_solid = {}
    for mode in ("full", "fluid-only"):
        sim = make_sim(scene, [f"fluid_coupling.near_walls={mode}"])
        solver, coupling = sim.components["flow_solver"], sim.components["fluid_coupling"]
        m = sim.components["membrane_model"].membranes[0]
        m.v[:, 0] = 0.02
        m.f[...] = 0.0
        coupling.exchange()
        field = coupling.field / coupling.scale                 # lattice force density, rho normalised out
        on_solid[mode] = np.abs(field[:, solver.solid]).sum()
        if mode == "fluid-only":
            np.testing.assert_allclose(field[:, ~solver.solid].sum(axis=1), -m.f.sum(axis=0), rtol=1e-10,
                                       atol=1e-14)
    assert on_solid["fluid-only"] == 0.0
    assert on_solid["full"] > 1e-3 * np.abs(m.f).sum()


def test_friction_with_the_delta4_stencil_carries_the_capsule(make_sim):
    scene, U = capsule_scene("friction-ibm")
    scene["fluid_coupling"] = {"stencil": "delta4"}
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    m = sim.components["membrane_model"].membranes[0]
    sim.run(steps=1000)
    fluid = solver.moments()[1].reshape(3, -1).mean(axis=1)
    np.testing.assert_allclose(m.v.mean(axis=0), fluid, atol=1e-4)


@pytest.mark.parametrize("stencil", ["trilinear", "delta4"])
def test_fused_friction_pass_equals_interpolate_exchange_spread(stencil):
    interpolate, spread, fused = {"trilinear": (R.interpolate_trilinear, R.spread_trilinear, K.friction_trilinear),
                                  "delta4": (K.interpolate_delta4, K.spread_delta4, K.friction_delta4)}[stencil]
    rng = np.random.default_rng(1)
    u = rng.standard_normal((3, 6, 7, 9))
    pos = rng.uniform(-1, 10, (50, 3))
    v = rng.standard_normal((50, 3))
    fa = rng.standard_normal((50, 3))         # forces already on the vertices
    fb = fa.copy()
    field_a, field_b = np.zeros_like(u), np.zeros_like(u)
    uv, ff = np.zeros((50, 3)), np.zeros((50, 3))
    interpolate(u, pos, uv)
    exchange = np.column_stack([rng.uniform(0.1, 0.5, 50), rng.uniform(0.0, 0.8, 50)])   # (zeta_i, g_i)
    R.friction_exchange(uv, v, exchange, fa, ff)
    spread(field_a, pos, ff, 0.9)
    fused(u, pos, v, exchange, fb, field_b, 0.9)
    np.testing.assert_allclose(fb, fa, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(field_b, field_a, rtol=1e-13, atol=1e-15)


def test_restoring_a_snapshot_replays_the_run_bit_for_bit(make_sim):
    """The state kept for a failed run is complete: restore it and the same steps give the same numbers."""
    scene, U = capsule_scene("friction-ibm")
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    m = sim.components["membrane_model"].membranes[0]
    sim.run(steps=20)
    snap = sim.snapshot()
    sim.run(steps=30)
    x1, f1 = m.x.copy(), solver.populations().copy()
    sim.restore(snap)
    assert sim.step == 20
    sim.run(steps=30)
    assert np.array_equal(m.x, x1) and np.array_equal(solver.populations(), f1)


def test_threaded_delta4_friction_equals_the_serial_pass():
    rng = np.random.default_rng(2)
    u = rng.standard_normal((3, 6, 7, 9))
    pos = rng.uniform(-1, 10, (301, 3))
    v = rng.standard_normal((301, 3))
    fa, fb = np.zeros((301, 3)), np.zeros((301, 3))
    field_a, field_b = np.zeros_like(u), np.zeros_like(u)
    exchange = np.column_stack([np.full(301, 0.3), rng.uniform(0.0, 0.8, 301)])
    fa[...] = rng.standard_normal((301, 3))
    fb[...] = fa
    K.friction_delta4(u, pos, v, exchange, fa, field_a, 0.9)
    K.friction_delta4_parallel(u, pos, v, exchange, fb, field_b, 0.9, np.zeros((3, 3, u[0].size)))
    np.testing.assert_allclose(fb, fa, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(field_b, field_a, rtol=1e-12, atol=1e-14)


def test_two_membrane_pass_equals_one_pass_per_membrane():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((3, 6, 7, 9))
    pos = [rng.uniform(-1, 10, (n, 3)) for n in (211, 97)]
    v = [rng.standard_normal((n, 3)) for n in (211, 97)]
    f_serial = [rng.standard_normal((n, 3)) for n in (211, 97)]      # forces already on the vertices
    f_pair = [f.copy() for f in f_serial]
    field_serial, field_pair = np.zeros_like(u), np.zeros_like(u)
    zeta = [np.column_stack([rng.uniform(0.1, 0.5, n), rng.uniform(0.0, 0.8, n)]) for n in (211, 97)]
    for p, w, f, z in zip(pos, v, f_serial, zeta):
        K.friction_delta4(u, p, w, z, f, field_serial, 0.9)
    K.friction_delta4_parallel_pair(u, pos[0], v[0], f_pair[0], zeta[0], pos[1], v[1], f_pair[1], zeta[1], field_pair,
                                    0.9, np.zeros((2, 3, u[0].size)))
    for a, b in zip(f_pair, f_serial):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(field_pair, field_serial, rtol=1e-12, atol=1e-14)


def test_threaded_friction_clears_only_what_its_stencils_cover_and_leaves_nothing_behind():
    """The threaded passes clear and sum their buffers only over the box the stencils cover: reused after a pass
    over the whole lattice (stencils wrapping on every axis), a pass over a cluster inside the lattice gives the
    serial pass's forces and field, and the field is untouched outside the cluster's box. Between them, a cluster
    whose stencils end on the lattice's last node and one whose stencils wrap by one node on x (floor(x) = n - 2)."""
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3, 12, 13, 14))
    buffers = np.zeros((3, 3, u[0].size))
    edge = rng.uniform(4.0, 8.0, (150, 3))
    edge[:, 0] = rng.uniform(11.0, 12.0, 150)                  # x: floor 11 = n - 3, stencil 10..13 = last node
    wrap = edge.copy()
    wrap[:, 0] = rng.uniform(12.0, 13.0, 150)                  # x: floor 12 = n - 2, stencil 11..14 -> 11..13, 0
    for kernel in ("single", "pair"):
        for pos in (rng.uniform(-1, 15, (150, 3)), edge, wrap, rng.uniform(4.0, 8.0, (150, 3))):
            v = rng.standard_normal((150, 3))
            zeta = np.column_stack([rng.uniform(0.1, 0.5, 150), rng.uniform(0.0, 0.8, 150)])
            f_serial = rng.standard_normal((150, 3))
            f_threaded = f_serial.copy()
            field_serial, field_threaded = np.zeros_like(u), np.zeros_like(u)
            K.friction_delta4(u, pos, v, zeta, f_serial, field_serial, 0.9)
            if kernel == "single":
                K.friction_delta4_parallel(u, pos, v, zeta, f_threaded, field_threaded, 0.9, buffers)
            else:
                a, b = f_threaded[:60], f_threaded[60:]
                K.friction_delta4_parallel_pair(u, pos[:60].copy(), v[:60].copy(), a, zeta[:60].copy(),
                                                pos[60:].copy(), v[60:].copy(), b, zeta[60:].copy(),
                                                field_threaded, 0.9, buffers)
                f_threaded = np.concatenate([a, b])
            np.testing.assert_allclose(f_threaded, f_serial, rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(field_threaded, field_serial, rtol=1e-12, atol=1e-14)
        lo, hi = int(np.floor(pos.min())) - 1, int(np.floor(pos.max())) + 3        # the cluster's box, every axis
        outside = np.ones(u[0].shape, bool)
        outside[lo:hi, lo:hi, lo:hi] = False
        assert not field_threaded[:, outside].any() and field_threaded[:, ~outside].any()


def test_a_non_finite_position_widens_the_stencils_box_to_its_whole_axis_inside_the_friction_kernel():
    """``_stencil_box`` as the threaded friction kernels (fastmath) call it: a NaN or Inf coordinate widens
    the cleared and summed box to the whole of that axis instead of giving it an index from int(floor(NaN))."""
    n0, n1, n2 = 10, 12, 14
    rng = np.random.default_rng(0)
    pa = rng.uniform(3.0, 8.0, (20, 3))
    u = np.zeros((3, n0, n1, n2))
    K.friction_delta4_parallel_pair(u, pa, np.zeros_like(pa), np.zeros_like(pa), np.zeros((20, 2)), pa[:5].copy(),
                                    np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 2)), np.zeros_like(u), 1.0,
                                    np.zeros((2, 3, n0 * n1 * n2)))
    for bad in (np.nan, np.inf):
        for axis, (lo, hi, n) in enumerate([(4, 5, n2), (2, 3, n1), (0, 1, n0)]):     # x, y, z columns
            box = np.empty(6, np.int64)
            box[0::2], box[1::2] = max(n0, n1, n2), 0
            p = pa.copy()
            p[3, axis] = bad
            K._stencil_box(p, n0, n1, n2, box)
            assert (box[lo], box[hi]) == (0, n), (bad, axis, box)
