"""Peskin's 4-point regularised delta (Peskin, Acta Numerica 11, 479 (2002), Sec. 6) and the kernels built on it.

phi(r) = (3 - 2|r| + sqrt(1 + 4|r| - 4 r^2)) / 8 for |r| <= 1, (5 - 2|r| - sqrt(-7 + 12|r| - 4 r^2)) / 8 for
1 <= |r| <= 2, 0 beyond: the function that satisfies Peskin's conditions sum_j phi(r - j) = 1,
sum_j (r - j) phi(r - j) = 0 (and sum_j phi(r - j)^2 = 3/8). With the first two, interpolation with the
tensor-product delta reproduces linear fields exactly and spreading keeps a force and its point of application.
"""
import math

import numba
import numpy as np
import pytest

from plugins.couplings import kernels as K

R_VALUES = [0.1, 0.25, 0.4, 0.73, 0.9, -0.35]


def peskin_2002(r):
    """The closed form of Peskin 2002 (Sec. 6), written out here."""
    r = abs(r)
    if r <= 1.0:
        return (3.0 - 2.0 * r + math.sqrt(1.0 + 4.0 * r - 4.0 * r * r)) / 8.0
    if r <= 2.0:
        return (5.0 - 2.0 * r - math.sqrt(-7.0 + 12.0 * r - 4.0 * r * r)) / 8.0
    return 0.0


def test_phi4_at_a_quarter_is_peskins_closed_form():
    """phi(0.25) = (3 - 0.5 + sqrt(1 + 1 - 0.25)) / 8 = (2.5 + sqrt(1.75)) / 8 = 0.47786 (Peskin 2002)."""
    assert K.peskin_phi4(0.25) == pytest.approx((2.5 + math.sqrt(1.75)) / 8.0, rel=1e-14)
    assert K.peskin_phi4(-0.25) == pytest.approx((2.5 + math.sqrt(1.75)) / 8.0, rel=1e-14)


@pytest.mark.parametrize("r", [0.0, 0.1, 0.5, 0.8, 1.0, 1.25, 1.5, 1.9, 2.0, 2.5, -0.6, -1.4])
def test_phi4_is_peskins_closed_form(r):
    assert K.peskin_phi4(r) == pytest.approx(peskin_2002(r), rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("r", R_VALUES)
def test_phi4_sums_to_one_over_the_nodes(r):
    """Zeroth moment condition, sum_j phi(r - j) = 1 (Peskin 2002, Sec. 6)."""
    assert sum(K.peskin_phi4(r - j) for j in range(-3, 4)) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("r", R_VALUES)
def test_phi4_first_moment_vanishes(r):
    """First moment condition, sum_j (r - j) phi(r - j) = 0 (Peskin 2002, Sec. 6)."""
    assert sum((r - j) * K.peskin_phi4(r - j) for j in range(-3, 4)) == pytest.approx(0.0, abs=1e-14)


# --------------------------------------------------------------------------------------------------
# The kernels: a linear velocity field on a periodic grid, vertices at off-grid points away from the wrap

N = 12
A0 = np.array([0.01, -0.02, 0.005])
GRAD = np.array([[0.003, -0.001, 0.002],
                 [0.0005, 0.004, -0.0025],
                 [-0.0015, 0.001, 0.0035]])             # du_d / dx_e, lattice units


def linear_field():
    """u_d(x, y, z) = A0_d + GRAD[d] . (x, y, z) on the nodes (i, j, k) at (i, j, k), stored [d, z, y, x]."""
    z, y, x = np.meshgrid(np.arange(N), np.arange(N), np.arange(N), indexing="ij")
    pts = np.stack([x, y, z], axis=-1).astype(float)
    return np.ascontiguousarray(np.moveaxis(A0 + pts @ GRAD.T, -1, 0))


def points(n=25, seed=3):
    # within [4, 7]: the 4-node stencils stay within nodes 2..9 of the 12, no periodic wrap
    return np.random.default_rng(seed).uniform(4.0, 7.0, (n, 3))


def exact(pos):
    return A0 + pos @ GRAD.T


def test_interpolate_delta4_is_exact_for_a_linear_field():
    """The tensor-product delta with the zeroth and first moment conditions reproduces linear fields."""
    u, pos = linear_field(), points()
    out = np.zeros_like(pos)
    K.interpolate_delta4(u, pos, out)
    np.testing.assert_allclose(out, exact(pos), rtol=1e-12, atol=1e-14)


def _serial(u, pos, zeta, fv, field, fluid=None):
    K.friction_delta4(u, pos, np.zeros_like(pos), zeta, fv, field, 1.0, fluid)


def _parallel(u, pos, zeta, fv, field, fluid=None):
    buf = np.zeros((numba.get_num_threads(), 3, field[0].size))
    K.friction_delta4_parallel(u, pos, np.zeros_like(pos), zeta, fv, field, 1.0, buf, fluid)


def _pair(u, pos, zeta, fv, field, fluid=None):
    """The same vertices split into two membranes (cell and nucleus)."""
    k = len(pos) // 3
    buf = np.zeros((numba.get_num_threads(), 3, field[0].size))
    fa, fb = np.zeros((k, 3)), np.zeros((len(pos) - k, 3))
    K.friction_delta4_parallel_pair(u, pos[:k].copy(), np.zeros((k, 3)), fa, zeta[:k].copy(), pos[k:].copy(),
                                    np.zeros((len(pos) - k, 3)), fb, zeta[k:].copy(), field, 1.0, buf, fluid)
    fv += np.concatenate([fa, fb])


def _trilinear(u, pos, zeta, fv, field, fluid=None):
    K.friction_trilinear(u, pos, np.zeros_like(pos), zeta, fv, field, 1.0, fluid)


FRICTION_KERNELS = {"friction_delta4": _serial, "friction_delta4_parallel": _parallel,
                    "friction_delta4_parallel_pair": _pair}


@pytest.mark.parametrize("name", FRICTION_KERNELS)
def test_friction_delta4_kernels_interpolate_a_linear_field_exactly(name):
    """Eq. 18 with the vertices at rest: F = zeta u(X), u interpolated with the 4-point delta, exact for
    a linear field; the reaction -F is spread with the same weights: its sum is -F and its first moment
    -F X (the force keeps its point of application)."""
    u, pos = linear_field(), points()
    zeta = np.random.default_rng(5).uniform(0.2, 0.9, len(pos))   # per vertex, as the kernels take it
    fv = np.zeros_like(pos)
    field = np.zeros_like(u)
    FRICTION_KERNELS[name](u, pos, np.column_stack([zeta, np.zeros_like(zeta)]), fv, field)
    np.testing.assert_allclose(fv, zeta[:, None] * exact(pos), rtol=1e-12, atol=1e-14)
    z, y, x = np.meshgrid(np.arange(N), np.arange(N), np.arange(N), indexing="ij")
    np.testing.assert_allclose(field.sum(axis=(1, 2, 3)), -fv.sum(axis=0), rtol=1e-12, atol=1e-14)
    for e, coord in enumerate((x, y, z)):
        np.testing.assert_allclose((field * coord).sum(axis=(1, 2, 3)), -(fv * pos[:, e:e + 1]).sum(axis=0),
                                   rtol=1e-11, atol=1e-13)


def test_spread_delta4_keeps_the_force_and_its_point_of_application():
    """Spreading with the 4-point delta: sum over nodes of the spread force = F, sum of x_node times it = F X."""
    pos = points(7, seed=8)
    force = np.random.default_rng(9).normal(size=pos.shape)
    field = np.zeros((3, N, N, N))
    K.spread_delta4(field, pos, force, 1.0)
    z, y, x = np.meshgrid(np.arange(N), np.arange(N), np.arange(N), indexing="ij")
    np.testing.assert_allclose(field.sum(axis=(1, 2, 3)), force.sum(axis=0), rtol=1e-12, atol=1e-14)
    for e, coord in enumerate((x, y, z)):
        np.testing.assert_allclose((field * coord).sum(axis=(1, 2, 3)), (force * pos[:, e:e + 1]).sum(axis=0),
                                   rtol=1e-11, atol=1e-13)


# --------------------------------------------------------------------------------------------------
# The stencil next to a wall (fluid_coupling.near_walls): solid nodes y < 3 of the 12, vertices within 2 nodes
# of them, so their 4-point stencils reach the wall

def _walled():
    fluid = np.ones((N, N, N))
    fluid[:, :3, :] = 0.0                       # [z, y, x]: solid nodes y <= 2, the halfway wall at y = 2.5
    rng = np.random.default_rng(11)
    # y in [2.6, 3.9]: every 4-point stencil reaches node 2, the trilinear one where y < 3
    pos = np.column_stack([rng.uniform(4.0, 7.0, 20), rng.uniform(2.6, 3.9, 20), rng.uniform(4.0, 7.0, 20)])
    return fluid, pos


WALL_KERNELS = FRICTION_KERNELS | {"friction_trilinear": _trilinear}


@pytest.mark.parametrize("name", WALL_KERNELS)
def test_fluid_only_stencil_keeps_the_whole_reaction_in_the_fluid(name):
    """Momentum: with near_walls = 'fluid-only' the reaction spread onto the fluid nodes sums to -F exactly (the
    weights on the fluid nodes are renormalised to 1), and a uniform fluid velocity U is read as U exactly (the
    solid nodes, which hold 0, are not read). The full stencil reads less than U and loses part of the reaction
    to the wall: both measured here against the same vertices."""
    fluid, pos = _walled()
    U = np.array([0.02, -0.01, 0.005])
    u = np.ascontiguousarray(np.broadcast_to(U[:, None, None, None], (3, N, N, N)) * fluid)
    zeta = np.column_stack([np.full(len(pos), 0.3), np.zeros(len(pos))])
    flat = fluid.reshape(-1)
    results = {}
    for mode, fl in (("full", None), ("fluid-only", flat)):
        fv, field = np.zeros_like(pos), np.zeros_like(u)
        WALL_KERNELS[name](u, pos, zeta, fv, field, fl)
        on_fluid = (field * fluid).sum(axis=(1, 2, 3))
        results[mode] = (fv, on_fluid)
        results[mode + " field"] = field
    fv, on_fluid = results["fluid-only"]
    np.testing.assert_allclose(fv, 0.3 * np.broadcast_to(U, pos.shape), rtol=1e-12)
    np.testing.assert_allclose(on_fluid, -fv.sum(axis=0), rtol=1e-12)
    field = results["fluid-only field"]
    assert np.all(field[:, fluid == 0] == 0.0)                                  # nothing onto the wall's nodes
    fv_full, on_fluid_full = results["full"]
    assert np.any(fv_full[:, 0] < 0.3 * U[0] * (1 - 1e-2))                   # the wall's zeros are read
    lost = 1 - on_fluid_full[0] / -fv_full[:, 0].sum()
    assert lost > 1e-3                                                          # part of the reaction is lost


def test_fluid_only_stencil_is_the_full_one_away_from_walls():
    """Where no stencil reaches a solid node the two readings are the same to round-off."""
    u, pos = linear_field(), points()
    fluid = np.ones(N**3)
    fluid[:N * N] = 0.0                          # the plane z = 0, out of every stencil (vertices in [4, 7])
    zeta = np.column_stack([np.full(len(pos), 0.4), np.zeros(len(pos))])
    a, b = np.zeros_like(pos), np.zeros_like(pos)
    fa, fb = np.zeros_like(u), np.zeros_like(u)
    K.friction_delta4(u, pos, np.zeros_like(pos), zeta, a, fa, 1.0)
    K.friction_delta4(u, pos, np.zeros_like(pos), zeta, b, fb, 1.0, fluid)
    np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(fb, fa, rtol=1e-13, atol=1e-16)
    ia, ib = np.zeros_like(pos), np.zeros_like(pos)
    K.interpolate(u, pos, True, ia)
    K.interpolate(u, pos, True, ib, fluid)
    np.testing.assert_allclose(ib, ia, rtol=1e-13, atol=1e-16)


def test_fluid_only_interpolation_and_exchange_coefficients_next_to_a_wall():
    """interpolate reads a uniform fluid velocity exactly next to a wall with the fluid mask; the exponential
    exchange's coefficients stay finite and positive, also for a vertex whose stencil lies wholly in the wall
    (it keeps its full weights)."""
    fluid, pos = _walled()
    U = np.array([0.02, -0.01, 0.005])
    u = np.ascontiguousarray(np.broadcast_to(U[:, None, None, None], (3, N, N, N)) * fluid)
    flat = fluid.reshape(-1)
    out = np.zeros_like(pos)
    K.interpolate(u, pos, True, out, flat)
    np.testing.assert_allclose(out, np.broadcast_to(U, pos.shape), rtol=1e-12)
    deep = np.vstack([pos, [[5.0, 0.3, 5.0]]])              # y = 0.3: every 4-point node (-1..2) is solid
    for fl in (None, flat):
        weights = np.zeros((N, N, N))
        K.spread_stencil_weights(weights, deep, True, fl)
        coeff = np.zeros((len(deep), 2))
        K.exponential_friction(weights, deep, True, 0.5, 1.0, 1.0, coeff, fl)
        assert np.all(np.isfinite(coeff)) and np.all(coeff[:, 0] > 0)
