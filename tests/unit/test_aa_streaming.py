"""The in-place AA streaming pattern (fluid.streaming = 'aa') against the two-array pull kernel, bit for bit.

Both apply the same collision to the same pre-collision populations; only where the populations are stored
differs. So after every step the canonical populations, the density and velocity the kernel writes, and the
moments must be *equal*, not close: walls (halfway bounce-back), moving walls (Ladd's term), a per-node
force field, TRT and BGK, both precisions, lines of one block and of several (x-wrap at block ends).
"""
import numpy as np
import pytest

from tests.conftest import lattice_units

DX = 1e-6
NU = 1e-6


def slab(shape, collision, precision, streaming, wall_speed=0.01):
    """A slab between plates moving in x and z (Ladd's term on two velocity components), forced along x."""
    nx, ny, nz = shape
    return {"units": lattice_units(0.8, DX, NU),
            "components": {"flow_solver": "lbm-d3q19", "collision": collision, "geometry": "slab"},
            "fluid": {"density": 1000.0, "viscosity": 1000.0 * NU, "precision": precision, "streaming": streaming,
                      "driving": {"mode": "body_force", "body_force": [2e7, 0.0, 0.0]}},
            "geometry": {"length": nx * DX, "height": ny * DX, "depth": nz * DX,
                         "lower_wall_velocity": [-wall_speed, 0.0, 0.5 * wall_speed],
                         "upper_wall_velocity": [wall_speed, 0.0, -0.25 * wall_speed]}}


def channel(precision, streaming):
    """The study's constriction channel (81 x 18 x 18 nodes), here narrowed in z as well: corners and steps give
    links in every direction."""
    return {"units": {"grid_spacing": 1e-6, "time_step": 1e-8},
            "components": {"flow_solver": "lbm-d3q19", "collision": "trt", "geometry": "channel"},
            "fluid": {"density": 1000.0, "viscosity": 1e-3, "precision": precision, "streaming": streaming,
                      "driving": {"mode": "body_force", "body_force": [5e8, 0.0, 0.0]}},
            "geometry": {"constriction_depth": 10e-6}}


def pair(make_sim, scene_of, seed=1):
    """The two-array and the AA solver from the same random start (velocity and density fields)."""
    solvers = []
    for streaming in ("two-array", "aa"):
        sim = make_sim(scene_of(streaming))
        solver = sim.components["flow_solver"]
        rng = np.random.default_rng(seed)
        nx, ny, nz = solver.geometry.shape
        u = 0.02 * rng.standard_normal((nx, ny, nz, 3)) * solver.units.grid_spacing / solver.units.time_step
        rho = 1000.0 * (1.0 + 0.01 * rng.standard_normal((nx, ny, nz)))
        solver.initialize(velocity=u, density=rho)
        solver.request_force_field()
        solver.request_velocity_field()
        solvers.append(solver)
    return solvers


def step_both(solvers, steps, seed=2):
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        force = 1e-4 * rng.standard_normal(solvers[0].force_field.shape)
        for s in solvers:
            s.force_field[...] = force
            s.step()


def assert_identical(ref, aa):
    assert np.array_equal(ref.populations(), aa.populations())
    assert np.array_equal(ref.velocity_field, aa.velocity_field)
    assert np.array_equal(ref.density_field, aa.density_field)
    r1, u1 = ref.moments()
    r2, u2 = aa.moments()
    assert np.array_equal(r1, r2) and np.array_equal(u1, u2)


@pytest.mark.parametrize("shape, collision", [((81, 6, 3), "bgk"), ((170, 6, 4), "trt")])
def test_aa_equals_the_two_array_kernel_on_a_slab_with_moving_walls(make_sim, shape, collision):
    """Lines of 81 nodes are one block of 88 (flowsolvers.kernels.block_length; the study case's block, so no
    extra compile), 170 nodes two blocks of 88 and 82: the x-wrap at the line's ends and the hand-over
    between blocks of both AA steps. Compared after odd and even step counts."""
    ref, aa = pair(make_sim, lambda s: slab(shape, collision, "f64", s))
    assert aa.f_next is None and aa.population_bytes * 2 == ref.population_bytes
    for steps in (1, 1, 4, 3):
        step_both((ref, aa), steps)
        assert_identical(ref, aa)
    assert aa.parity == 1 and np.abs(ref.populations()).max() > 0


@pytest.mark.parametrize("precision", ["f64", "f32"])
def test_aa_equals_the_two_array_kernel_in_the_constriction_channel(make_sim, precision):
    ref, aa = pair(make_sim, lambda s: channel(precision, s))
    for steps in (3, 2):
        step_both((ref, aa), steps)
        assert_identical(ref, aa)


def test_an_aa_snapshot_at_odd_parity_restores_into_either_pattern(make_sim):
    """A snapshot holds the canonical populations: taken from AA between two steps (parity 1), it continues
    in a two-array solver and an AA solver exactly as the two-array run it left."""
    scene = lambda s: slab((81, 6, 5), "trt", "f64", s)  # noqa: E731
    ref, aa = pair(make_sim, scene)
    step_both((ref, aa), 3)
    assert aa.parity == 1
    snap = aa.snapshot()
    ref2, aa2 = pair(make_sim, scene, seed=9)
    step_both((ref2, aa2), 1, seed=7)              # restore must reset the parity it finds
    assert aa2.parity == 1
    for s in (ref2, aa2):
        s.restore(snap)
    step_both((ref, ref2, aa2), 3, seed=5)
    assert_identical(ref, ref2)
    assert_identical(ref, aa2)


def test_scale_flow_and_moments_at_odd_parity(make_sim):
    """scale_flow multiplies the storage; the moments at parity 1 are read through the AA shift."""
    ref, aa = pair(make_sim, lambda s: slab((81, 5, 4), "bgk", "f64", s))
    step_both((ref, aa), 1)
    for s in (ref, aa):
        s.scale_flow(0.5)
    assert_identical(ref, aa)
    assert aa.mean_velocity_lattice() == ref.mean_velocity_lattice()


def test_initialize_at_odd_parity_starts_canonical(make_sim):
    ref, aa = pair(make_sim, lambda s: slab((81, 5, 4), "trt", "f64", s))
    step_both((ref, aa), 1)
    assert aa.parity == 1
    for s in (ref, aa):
        s.initialize()
    step_both((ref, aa), 3)
    assert_identical(ref, aa)


@pytest.mark.parametrize("nx", [81, 170])
def test_aa_streams_like_a_shift_of_the_array(make_sim, nx):
    """Streaming alone, against numpy (independent of the kernel generator): with omega+ = omega- = 0, no
    force and no wall, a step is f_i(x) <- f_i(x - c_i); after n steps the canonical populations are the
    start rolled by n c_i, at both parities (the two-array kernel is held to the same)."""
    from flowsolvers import kernels
    from flowsolvers.lattice import VELOCITIES
    shape = (4, 3, nx)                                     # [z, y, x]
    rng = np.random.default_rng(3)
    f0 = rng.standard_normal((19,) + shape)
    mask = np.ones(shape)
    pull = kernels.StreamCollide("f64", shape, 1)
    aa = kernels.InPlaceStreamCollide("f64", shape, 1)
    # the coupled runs' signature (force and moment fields given), so no kernel is compiled for this test alone
    fields = (np.zeros((3,) + shape), np.empty(shape), np.empty((3,) + shape))
    a, b, g, parity = f0.copy(), np.empty_like(f0), f0.copy(), 0
    for n in range(1, 4):
        pull(a, b, mask, 0.0, 0.0, 0.0, 0.0, 0.0, *fields)
        a, b = b, a
        parity = aa(g, parity, mask, 0.0, 0.0, 0.0, 0.0, 0.0, *fields)
        canon = g.copy() if parity == 0 else np.empty_like(g)
        if parity:
            kernels.aa_canonical(g, canon)
        want = np.stack([np.roll(f0[q], n * VELOCITIES[q, ::-1], axis=(0, 1, 2)) for q in range(19)])
        assert np.array_equal(a, want)
        assert np.array_equal(canon, want)


def python_kernel(nb, pattern, unroll):
    """The generated kernel's source run as plain Python (numba's decorator and intrinsics stubbed): cheap
    enough to test every copy form on a tiny lattice, including the unrolled one only large lattices compile."""
    from flowsolvers import kernels
    src = kernels.generate_source("f64", nb, pattern, unroll)
    src = src.replace("from numba import njit, prange", "").replace(
        "from flowsolvers.kernels import prefer_wide_vectors", "")
    ns = {"njit": lambda **kw: (lambda f: f), "prange": range, "prefer_wide_vectors": lambda: None}
    exec(compile(src, f"<{pattern} unroll={unroll}>", "exec"), ns)
    tables = kernels.copy_tables(pattern)           # the rolled copies read the pattern from these
    return lambda *args: ns["stream_collide"](*args, tables)


@pytest.mark.parametrize("unroll", [False, True])
def test_every_copy_form_of_the_generator_streams_like_numpy_and_collides_alike(unroll):
    """Lines of 10 nodes in blocks of 8 (a full block and a short one). With omega = 0 and no force, two
    steps of pull and of the AA pair are the start rolled by 2 c_i (numpy, independent); with collisions,
    a force field and solid nodes, the rolled and unrolled copies of each pattern give the same populations,
    density and velocity."""
    from flowsolvers.lattice import VELOCITIES
    shape, nb = (3, 4, 10), 8
    rng = np.random.default_rng(4)
    f0 = 1e-2 * rng.standard_normal((19,) + shape)
    mask = np.ones(shape)
    fields = (1e-4 * rng.standard_normal((3,) + shape), np.empty(shape), np.empty((3,) + shape))
    pull, shift, local = (python_kernel(nb, p, unroll) for p in ("pull", "aa-shift", "aa-local"))
    a, b, g = f0.copy(), np.empty_like(f0), f0.copy()
    for k in (pull, pull):
        k(a, b, mask, 0.0, 0.0, 0.0, 0.0, 0.0, None, None, None, 1)
        a, b = b, a
    shift(g, g, mask, 0.0, 0.0, 0.0, 0.0, 0.0, None, None, None, 1)
    local(g, g, mask, 0.0, 0.0, 0.0, 0.0, 0.0, None, None, None, 1)
    want = np.stack([np.roll(f0[q], 2 * VELOCITIES[q, ::-1], axis=(0, 1, 2)) for q in range(19)])
    assert np.array_equal(a, want) and np.array_equal(g, want)
    if unroll:
        solid = np.ones(shape)
        solid[:, 0, :3] = 0.0                           # some solid nodes (the kernel multiplies by the mask)
        for pattern in ("pull", "aa-shift", "aa-local"):
            outs = []
            for u in (False, True):
                k = python_kernel(nb, pattern, u)
                h, d = f0.copy(), np.empty_like(f0)
                moments = (fields[0], np.empty(shape), np.empty((3,) + shape))
                k(h, h if pattern != "pull" else d, solid, 1.3, 1.7, 1e-5, 0.0, 0.0, *moments, 1)
                outs.append((h if pattern != "pull" else d, moments[1], moments[2]))
            for x, y in zip(*outs):
                assert np.array_equal(x, y)
            assert not np.array_equal(outs[0][0], f0)
