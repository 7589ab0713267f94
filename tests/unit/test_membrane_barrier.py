"""The membrane as a barrier: the flux of fluid through it (kernels.membrane_flux) and the exponential
friction exchange (kernels.exponential_friction), each against a closed form."""
import math

import numpy as np
import pytest

from membranes.mesh import enclosed_volume, sphere
from plugins.couplings import kernels as K
from tests import reference_kernels as R
from tests.system.test_coupling import capsule_scene

N = 24                                    # grid nodes per axis; the sphere sits well inside
CENTRE = np.array([11.3, 12.1, 11.7])
GRAD = np.array([[0.01, -0.02, 0.005], [0.03, 0.004, -0.01], [0.002, 0.015, -0.006]])


def linear_field(grad):
    z, y, x = np.meshgrid(np.arange(N), np.arange(N), np.arange(N), indexing="ij")
    nodes = np.stack([x, y, z]).astype(float)            # positions of the nodes, [d, z, y, x]
    return np.einsum("ij,jzyx->izyx", grad, nodes)


def capsule(n=1000, radius=6.0):
    mesh = sphere(n, radius)
    x = mesh.vertices + CENTRE
    return x, mesh.triangles


@pytest.mark.parametrize("delta4", [False, True])
def test_the_flux_reading_interpolates_as_the_coupling_does(delta4):
    """kernels.interpolate (the flux reading's) against the one-stencil kernels, on a random periodic field."""
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3, 6, 7, 9))
    pos = rng.uniform(-2, 12, (60, 3))
    a, b = np.empty_like(pos), np.empty_like(pos)
    K.interpolate(u, pos, delta4, a)
    (K.interpolate_delta4 if delta4 else R.interpolate_trilinear)(u, pos, b)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    if delta4:      # the read by rows the study's flux takes (no fluid mask): stencils wrapping on every axis here
        c = np.empty_like(pos)
        K.interpolate_delta4_rows(u, pos, c)
        np.testing.assert_allclose(c, b, rtol=1e-12, atol=1e-14)
        inside = np.ascontiguousarray(rng.uniform(2.0, 4.0, (60, 3)))     # no wrap: the straight rows
        K.interpolate_delta4_rows(u, inside, c)
        K.interpolate_delta4(u, inside, b)
        np.testing.assert_allclose(c, b, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("delta4", [False, True])
def test_net_flux_of_a_linear_field_is_its_divergence_times_the_volume(delta4):
    """Gauss: the flux of u = G x out of a closed surface is tr(G) V. Both stencils reproduce a linear
    field exactly, and the flux of a field linear on each triangle is exact with the vertices' thirds of
    the area vectors, so this holds to round-off on the polyhedron's own volume."""
    x, tri = capsule()
    uv = np.empty_like(x)
    K.interpolate(linear_field(GRAD), x, delta4, uv)
    net, through = K.membrane_flux(uv, np.zeros_like(x), x, tri)
    assert net == pytest.approx(np.trace(GRAD) * enclosed_volume(x, tri), rel=1e-10)
    # a membrane that moves with the fluid lets nothing through
    net, through = K.membrane_flux(uv, uv, x, tri)
    assert abs(net) < 1e-12 and through < 1e-12


def test_uniform_flow_past_a_resting_membrane_crosses_its_projected_area():
    """Uniform U past a sphere at rest: nothing accumulates inside (net 0, the closed surface's area vectors
    sum to zero) and U pi a^2 passes in at the front and out at the back. Per vertex the patches at the
    equator mix in- and outflow, so the mesh's reading lies a little below pi a^2 U."""
    x, tri = capsule(2000)
    U = np.array([0.03, 0.0, 0.0])
    net, through = K.membrane_flux(np.tile(U, (len(x), 1)), np.zeros_like(x), x, tri)
    assert abs(net) < 1e-12
    radius = np.linalg.norm(x - CENTRE, axis=1).mean()
    assert through == pytest.approx(math.pi * radius**2 * U[0], rel=0.01)
    assert through < math.pi * radius**2 * U[0]


@pytest.mark.parametrize("delta4", [False, True])
def test_exponential_exchange_is_the_exact_two_body_step(delta4):
    """A lone vertex (mass m, a constant force F on it) on a node: the fluid it reads has the mass
    M = rho / sum_q w_q^2 (the share of its own spread force it reads back). m dv/dt = F + zeta s,
    M du/dt = -zeta s give, with mu = m M / (m + M), the slip s(t) = s_inf + (s0 - s_inf) exp(-zeta t / mu),
    s_inf = -F mu / (m zeta), and the centre of mass gains F t / (m + M). One explicit step with the
    kernel's coefficients must land there exactly, for a weak coupling, a stiff one (where Eq. 18 stepped
    explicitly would overshoot: zeta dt / mu > 2) and the no-slip limit."""
    pos = np.array([[7.0, 8.0, 9.0]])                      # on a node
    weights = np.zeros((N, N, N))
    K.spread_stencil_weights(weights, pos, delta4)
    # 1D weights on a node: trilinear 1; the 4-point delta 1/4, 1/2, 1/4 (Peskin 2002, Eq. 6.27 at r = 0, 1)
    w2 = (0.5**2 + 2 * 0.25**2) ** 3 if delta4 else 1.0
    assert (weights**2).sum() == pytest.approx(w2, rel=1e-12)
    m, rho = 1.3, 1.0
    M = rho / w2
    mu = m * M / (m + M)
    v0, u0, force = 0.01, 0.03, 2e-3
    for zeta in (1e-4, 0.3, 50.0, 1e6):
        out = np.empty((1, 2))
        K.exponential_friction(weights, pos, delta4, zeta, m, rho, out)
        impulse = out[0, 0] * (u0 - v0) - out[0, 1] * force   # one explicit step with the coefficients
        v1, u1 = v0 + (force + impulse) / m, u0 - impulse / M
        s_inf = -force * mu / (m * zeta)
        exact = s_inf + (u0 - v0 - s_inf) * math.exp(-zeta / mu)
        assert u1 - v1 == pytest.approx(exact, rel=1e-9, abs=1e-14)
        assert m * v1 + M * u1 == pytest.approx(m * v0 + M * u0 + force, rel=1e-12)
    out = np.empty((1, 2))
    K.exponential_friction(weights, pos, delta4, 1e-7, m, rho, out)
    assert out[0, 0] == pytest.approx(1e-7, rel=1e-6)        # Eq. 18 for a weak coupling
    assert out[0, 1] == pytest.approx(1e-7 / (2 * m), rel=1e-5)   # g ~ zeta dt / (2 m): half a step's share
    K.exponential_friction(weights, pos, delta4, 1e9, m, rho, out)
    assert out[0, 1] == pytest.approx(M / (m + M), rel=1e-8)   # no slip: F shared by the masses


def test_exponential_exchange_runs_where_the_explicit_one_is_refused_and_keeps_momentum(make_sim):
    """zeta dt / m = 40: the explicit update is refused at the build; the exponential one runs, fluid +
    vertex momentum is conserved (the exchange is an action-reaction pair), and the capsule ends up moving
    with the fluid it reads. (That the slip vanishes within a step holds for the two bodies of the model,
    test above; in the LB it does not, docs/validation.md.)"""
    from core.errors import SceneError
    scene, _ = capsule_scene("friction-ibm", velocity=(0.0, 0.0, 0.0))
    sim0 = make_sim(scene)
    m0 = sim0.components["membrane_model"].membranes[0]
    zeta_si = 40 * sim0.units.from_lattice(m0.mass, "mass") / sim0.units.time_step
    scene["fluid_coupling"] = {"friction_coefficient": zeta_si, "stencil": "delta4"}
    with pytest.raises(SceneError, match="unstable"):
        make_sim(scene)
    scene["fluid_coupling"]["exchange"] = "exponential"
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    m = sim.components["membrane_model"].membranes[0]
    m.v[:, 0] = 0.02

    def momentum():             # less half the vertices' last force: the Guo half force in u (test_coupling.py)
        rho, u = solver.moments()
        return (rho * u).reshape(3, -1).sum(axis=1) + m.mass * m.v.sum(axis=0) - 0.5 * m.f.sum(axis=0)

    p0 = momentum()
    sim.run(steps=200)
    assert np.isfinite(m.x).all()
    np.testing.assert_allclose(momentum(), p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    uv = np.empty_like(m.x)
    K.interpolate_delta4(solver.moments()[1], m.x, uv)
    slip = np.abs(uv - m.v).max()
    assert slip < 0.02 * 0.01                              # the vertices move with the fluid they read


def test_the_coupling_reads_the_flow_through_a_membrane_at_rest_and_none_once_it_moves_along(make_sim):
    """FrictionIBM.membrane_flux, the series' membrane_through_flow: a capsule (a = 3 dx) at rest in a uniform
    flow U lets U pi a^2 through (the 200-vertex polyhedron inscribed in the sphere, read by vertex patches
    that mix in- and outflow at the equator: a little less, here 97 %); once the friction has brought it to
    the fluid's velocity, almost nothing (here 0.18 %)."""
    scene, U = capsule_scene("friction-ibm")
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    coupling = sim.components["fluid_coupling"]
    cell = sim.components["membrane_model"].membranes[0]
    net, through = coupling.membrane_flux(cell)       # initialize set the field it reads; the capsule is at rest
    radius = np.linalg.norm(cell.x - cell.centroid(), axis=1).mean()
    assert 0.95 * math.pi * radius**2 * 0.01 < through < math.pi * radius**2 * 0.01
    assert abs(net) < 1e-3 * through
    assert "membrane_through_flow" in sim.observables()
    sim.run(steps=1000)
    assert coupling.membrane_flux(cell)[1] < 0.005 * through


def test_the_guard_reads_the_exponential_exchange_within_its_measured_range(make_sim):
    """The exponential exchange's effective beta saturates at m / (m + M): the study's squeeze at 10^4 x Eq. 19
    is the case it was measured on, so the guard passes it; with the trilinear stencil (never measured) it
    warns, and the explicit exchange at that zeta is refused."""
    import tomllib
    from pathlib import Path

    from core.stability import check_scene, failed
    scene = tomllib.loads((Path(__file__).parents[2] / "scenes" / "study_squeeze.toml").read_text())
    scene["fluid_coupling"].update(scale=1e4, exchange="exponential")
    sim = make_sim(scene)
    limits = check_scene(sim)
    beta = next(lim for lim in limits if lim.quantity.startswith("effective zeta dt N_w"))
    # saturated (zeta / mu = lambda >> 1): beta = m / (m + M) of the heavier-per-vertex membrane, M = rho / N_w
    coupling = sim.components["fluid_coupling"]
    nw, rho = coupling.vertices_per_node(), coupling.solver.density_lattice
    expected = max(m.mass / (m.mass + rho / nw) for m in sim.components["membrane_model"].membranes)
    assert beta.value == pytest.approx(expected, rel=1e-9)
    assert beta.status == "OK"                  # below EXPONENTIAL_BETA_MEASURED (0.816 at tau 0.53)
    assert not failed(limits)
    scene["fluid_coupling"]["stencil"] = "trilinear"
    beta = next(lim for lim in check_scene(make_sim(scene)) if lim.quantity.startswith("effective zeta dt N_w"))
    assert beta.status == "WARN" and "4-point delta only" in beta.safe
    scene["fluid_coupling"].update(stencil="delta4", exchange="explicit")
    from core.errors import SceneError
    with pytest.raises(SceneError, match="unstable at 2 and above"):
        make_sim(scene)


def test_the_after_force_velocity_is_the_momentum_the_step_left_behind(make_sim):
    """fluid_velocity = "after-force" reads u + (F + rho g) / (2 rho): with Guo forcing that is the momentum
    of the stored populations over their density, sum_i c_i f_i / rho (flowsolvers.kernels.fluid_moments
    without its -F/2), checked on a coupled, forced capsule."""
    from flowsolvers.kernels import VELOCITIES
    scene, U = capsule_scene("friction-ibm")
    scene["fluid_coupling"] = {"stencil": "delta4", "fluid_velocity": "after-force", "exchange": "exponential"}
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    cell = sim.components["membrane_model"].membranes[0]
    cell.x += 0.3 * np.random.default_rng(6).standard_normal(cell.x.shape)    # forces on the vertices
    sim.run(steps=5)
    g = solver.body_force_lattice
    out = np.empty_like(solver.velocity_field)
    K.after_force_velocity(solver.velocity_field, solver.force_applied, solver.density_field, solver.fluid_mask,
                           g[0], g[1], g[2], out)
    rho = 1.0 + solver.populations().sum(axis=0)
    momentum = np.einsum("qd,qzyx->dzyx", VELOCITIES.astype(float), solver.populations())
    assert np.abs(solver.force_applied).max() > 1e-6                     # the coupling did push the fluid
    np.testing.assert_allclose(out, momentum / rho, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("streaming", ["aa", "two-array"])
def test_the_moments_the_kernel_wrote_are_those_of_the_stored_populations(make_sim, streaming):
    """With a coupling the solver's moments are the kernel's own (u from the pre-collision populations + F/2);
    they equal rho u = sum_i c_i f*_i - F/2 of the stored post-collision populations (kernels.fluid_moments)
    with the step's force, to rounding, after odd and even step counts; after scale_flow the kernel's are
    stale and the populations are read, and the fields a coupling interpolates from are those moments at once
    (not the flow before the change); after initialize they are the velocity it was given (this scene has
    no body force, whose half the moments would subtract)."""
    from flowsolvers import kernels
    scene, U = capsule_scene("friction-ibm")
    scene["fluid_coupling"] = {"stencil": "delta4"}
    scene.setdefault("fluid", {})["streaming"] = streaming
    sim = make_sim(scene)
    solver = sim.components["flow_solver"]
    kept = solver.request_applied_force()          # only for the check: the step's force
    solver.initialize(velocity=np.broadcast_to(U, solver.geometry.shape + (3,)))
    cell = sim.components["membrane_model"].membranes[0]
    cell.x += 0.3 * np.random.default_rng(7).standard_normal(cell.x.shape)
    g = solver.body_force_lattice
    for steps in (3, 4):
        sim.run(steps=steps)
        rho, u = solver.moments()
        np.testing.assert_array_equal(u, solver.velocity_field)             # the kernel's own, copied
        assert np.abs(kept).max() > 1e-6                                     # the coupling did push
        rho_p, u_p = np.empty_like(rho), np.empty_like(u)
        kernels.fluid_moments(solver.f, ~solver.solid, g[0], g[1], g[2], kept, rho_p, u_p, solver.parity)
        np.testing.assert_allclose(u, u_p, rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(rho, rho_p, rtol=1e-13)
    solver.scale_flow(2.0)
    rho, u = solver.moments()
    g = solver.body_force_lattice
    kernels.fluid_moments(solver.f, ~solver.solid, g[0], g[1], g[2], kept, rho_p, u_p, solver.parity)
    np.testing.assert_array_equal(u, u_p)                                # kept: the step's force, scaled too
    np.testing.assert_array_equal(solver.velocity_field, u_p)           # what the next coupled step reads
    np.testing.assert_array_equal(solver.density_field, rho_p)
    solver.initialize(velocity=np.broadcast_to(0.5 * U, solver.geometry.shape + (3,)))
    U_lat = solver.units.to_lattice(0.5 * np.asarray(U, float), "velocity")
    fluid = ~solver.solid
    for d in range(3):
        np.testing.assert_allclose(solver.velocity_field[d][fluid], U_lat[d], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(solver.moments()[1][d][fluid], U_lat[d], rtol=1e-12, atol=1e-15)


def test_the_leak_observables_follow_the_fluid_through_a_warm_up():
    """During a warm-up the fluid steps while the coupling does not exchange and the cell stands still: the
    leak and through-flow observables must still be those of the flow now (a fresh membrane_flux), not the
    first sample's (the cache was keyed on the exchanges and the cell's position alone); after a rescaled flow
    (velocity targeting) and a rewind too."""
    from core.registry import default_registry
    from core.scene import load_scene
    from core.simulation import Simulation
    from plugins import SCENE_DIR
    reg = default_registry()
    scene = load_scene(str(SCENE_DIR / "study_squeeze.toml"), reg,
                       ["membrane_model.cell.vertices=300", "membrane_model.nucleus.vertices=150"])
    sim = Simulation(scene, reg)
    obs = sim.observables()
    coupling = sim.components["fluid_coupling"]
    cell = sim.components["membrane_model"].membranes[0]
    solver = sim.components["flow_solver"]
    seen = []
    for _ in range(3):
        sim.run(steps=30, roles=("fluid", "reporter"))
        net, through = coupling.membrane_flux(cell)
        assert obs["membrane_leak_rate"].value() == net
        assert obs["membrane_through_flow"].value() == through
        seen.append(net)
    assert len(set(seen)) == 3                              # the flow develops: three different readings
    snap = sim.snapshot()
    solver.scale_flow(1.5)
    assert obs["membrane_leak_rate"].value() == coupling.membrane_flux(cell)[0]
    sim.restore(snap)
    assert obs["membrane_leak_rate"].value() == coupling.membrane_flux(cell)[0] == seen[-1]
