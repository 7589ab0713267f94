"""The node-to-node (period-2) velocity mode: measured on the field, and a run stopped by it; the fluid's sums
the series read."""
import numpy as np
import pytest

from core.errors import SimulationError
from flowsolvers.diagnostics import field_sums, odd_even_amplitude


def slit_flow(ny=7, nz=9, nx=12):
    """Plane Poiseuille u_x = U (1 - (y/h)^2) across ny - 2 fluid nodes (walls half a node beyond them)."""
    solid = np.zeros((nz, ny, nx), bool)
    solid[:, 0, :] = solid[:, -1, :] = True
    y = np.arange(ny) - (ny - 1) / 2
    h = (ny - 2) / 2
    u = np.zeros((3, nz, ny, nx))
    u[0] = 0.1 * (1 - (y[None, :, None] / h) ** 2)
    return u, solid


def test_a_single_extremum_is_not_a_zig_zag():
    """A 5-node Poiseuille profile has one extremum, its centre, with the curvature U / h^2 = 0.16 U
    (h = 2.5 nodes) on either side; a film two nodes thick between a wall and a slower body (the buffer
    between a viscous cell and the wall, measured in the PC-3 passage at 30 x the buffer's viscosity: 0,
    0.110, 0.177, 0.092, 0.084, ... m/s) peaks on one node by 0.085 m/s. Neither alternates over three
    nodes, so neither is a period-2 mode: both measure 0."""
    u, solid = slit_flow()
    zz, rms, *_ = odd_even_amplitude(u, solid)
    assert zz == 0.0
    assert rms == pytest.approx(np.sqrt((u[0][~solid] ** 2).mean()), rel=1e-12)
    film = np.array([0.0, 0.1101, 0.1768, 0.0924, 0.0842, 0.079, 0.074, 0.0698, 0.0669, 0.0651, 0.0642, 0.0])
    solid = np.zeros((film.size, 5, 8), bool)
    solid[0] = solid[-1] = True
    u = np.zeros((3,) + solid.shape)
    u[0] = film[:, None, None]
    assert odd_even_amplitude(u, solid)[0] == 0.0
    u[0, 5:10, 2, 3] += 0.02 * (-1.0) ** np.arange(5)      # a period-2 mode on top of the film: found
    zz, _, c, a, k, j, i = odd_even_amplitude(u, solid)
    assert zz > 0.02 and (c, a, j, i) == (0, 2, 2, 3) and 5 <= k <= 9


def test_an_alternation_counts_as_much_as_its_weakest_node():
    """A peak of 4e-4 beside a neighbour that dips by 1e-6 below its other side (0.0011, 0.001099, 0.0015,
    0.0011 across a 5-node slit, lattice units; the PC-3 passage at 100 x Eq. 19 with the exponential exchange
    stopped on such a field under the measure that counted the peak) measures the dip, 1e-6."""
    u, solid = slit_flow()
    u[0] = 0.0
    u[0, :, 1:6, :] = np.array([0.0006, 0.0011, 0.001099, 0.0015, 0.0011])[None, :, None]
    zz, *_ = odd_even_amplitude(u, solid)
    assert zz == pytest.approx(1e-6, rel=1e-6)


def test_an_injected_period_2_mode_is_measured_where_it_is():
    """u_y = +-A from node to node across the five slit nodes at one (x, z): zig-zag 2 A there."""
    u, solid = slit_flow()
    A = 0.05
    u[1, 4, 1:6, 7] = A * (-1.0) ** np.arange(5)
    zz, rms, c, a, k, j, i = odd_even_amplitude(u, solid)
    assert zz == pytest.approx(2 * A, rel=1e-12)
    assert (c, a, k, i) == (1, 1, 4, 7) and 2 <= j <= 4
    assert zz / rms > 1.0


@pytest.mark.parametrize("growth, stops", [(None, False), (1.1, True), (0.9, False)])
def test_the_flow_solver_stops_a_run_on_a_growing_mode(make_sim, growth, stops):
    """The channel with a uniform stream: the check passes. A period-2 mode as large as the stream across the
    slit, growing by 10 % per check, stops the run at the 4th check (grown at each of the last 3), naming the
    setting; the same mode decaying by 10 % per check (a transient) does not."""
    sim = make_sim({"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"}})
    solver = sim.components["flow_solver"]
    nx, ny, nz = solver.geometry.shape
    for k in range(5):
        u = np.zeros((nx, ny, nz, 3))
        u[..., 0] = 0.05
        if growth is not None:
            u[nx // 2, :, nz // 2, 1] = 0.05 * growth ** k * (-1.0) ** np.arange(ny)
        solver.initialize(velocity=u)
        if stops and k == 3:
            with pytest.raises(SimulationError, match=r"period-2.*growing.*fluid_coupling.scale"):
                solver.check_stability()
            return
        solver.check_stability()
    assert (solver.max_odd_even_seen > 1.0) == (growth is not None)
    assert growth is None or not stops


def _zigzag_by_definition(u, solid):
    """odd_even_amplitude's docstring read literally, node by node in Python (no shared code with the kernel):
    the largest zig-zag over fluid nodes whose two neighbours along an axis are fluid."""
    nz, ny, nx = solid.shape
    shape = (nz, ny, nx)
    best = 0.0

    def fluid(p):
        return all(0 <= p[d] < shape[d] for d in range(3)) and not solid[p]

    def step(p, d, s):
        q = list(p)
        q[d] += s
        return tuple(q)

    for p in np.ndindex(shape):
        if solid[p]:
            continue
        for d in range(3):                                 # array axis: z, y, x
            lo, hi = step(p, d, -1), step(p, d, +1)
            if not (fluid(lo) and fluid(hi)):
                continue
            for c in range(3):
                d1, d2 = u[(c,) + p] - u[(c,) + lo], u[(c,) + p] - u[(c,) + hi]
                if d1 * d2 <= 0.0:
                    continue
                sign = 1.0 if d1 > 0 else -1.0
                caps = []
                for s, m in ((-1, lo), (+1, hi)):          # the neighbour m alternates if m + s lies beyond it
                    far = step(m, d, s)
                    if fluid(far) and sign * (u[(c,) + far] - u[(c,) + m]) > 0.0:
                        caps.append(min(sign * (u[(c,) + far] - u[(c,) + m]), sign * (u[(c,) + p] - u[(c,) + m])))
                if caps:
                    best = max(best, min(abs(d1), abs(d2), max(caps)))
    return best


@pytest.mark.parametrize("seed", range(12))
def test_the_measure_equals_its_definition_on_random_fields(seed):
    """Random velocities over small lattices (3 to 6 nodes a side, so that lines end often) with random solid
    nodes (a quarter of them): the kernel's zig-zag equals the docstring's definition evaluated node by node."""
    rng = np.random.default_rng(seed)
    solid = rng.random(tuple(rng.integers(3, 7, size=3))) < 0.25
    u = rng.normal(size=(3,) + solid.shape)
    zz, rms, c, a, k, j, i = odd_even_amplitude(u, solid)
    assert zz > 0.0
    assert zz == pytest.approx(_zigzag_by_definition(u, solid), rel=1e-12)
    assert rms == pytest.approx(np.sqrt((u[:, ~solid] ** 2).sum(axis=0).mean()), rel=1e-12)
    assert not solid[k, j, i]


def test_a_field_with_a_nan_measures_nan():
    """One NaN node beside an alternation that a NaN comparison would let through (NaN, 1, 0, 0.5, 0.5 along
    x): the measure is NaN, not a zig-zag read off the NaN (the flow check reports the NaN itself)."""
    u, solid = slit_flow()
    u[0] = 0.5
    u[0, 4, 3, 5:8] = (1.0, 0.0, 0.5)
    assert odd_even_amplitude(u, solid)[0] == pytest.approx(0.5)       # the genuine dip at x = 6 alone
    u[0, 4, 3, 4] = np.nan
    assert np.isnan(odd_even_amplitude(u, solid)[0])


def test_the_fluid_sums_are_numpys_reductions_and_keep_a_nan():
    """field_sums (over the flat arrays the solver passes) against numpy's own: the sum of u_x, the largest
    |u|^2 (solid nodes included: they hold 0) and the mass over the fluid nodes, to round-off; a NaN anywhere is
    the largest |u|^2, as numpy's max gives it."""
    rng = np.random.default_rng(3)
    u, solid = slit_flow(ny=9, nz=7, nx=11)
    u = u + 0.01 * rng.standard_normal(u.shape)
    u[:, solid] = 0.0
    rho = 1.0 + 0.05 * rng.standard_normal(solid.shape)
    n = solid.size
    sx, m2, mass = field_sums(rho.reshape(n), u.reshape(3, n), solid.reshape(n))
    assert sx == pytest.approx(u[0].sum(), rel=1e-13)
    assert m2 == pytest.approx((u * u).sum(axis=0).max(), rel=1e-15)
    assert mass == pytest.approx(rho[~solid].sum(), rel=1e-13)
    u[2, 3, 4, 5] = np.nan
    assert np.isnan(field_sums(rho.reshape(n), u.reshape(3, n), solid.reshape(n))[1])
