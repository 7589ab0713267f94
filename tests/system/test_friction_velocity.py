"""The fluid velocity the friction coupling reads: the two-step mean cancels a mode that flips sign every
step (the period-2 mode of the V1 passage), and follows a steady flow exactly."""
import numpy as np
import pytest

from tests.system.test_coupling import capsule_scene


@pytest.mark.parametrize("reading", ["two-step", "current"])
def test_a_mode_flipping_every_step_exerts_no_friction_with_the_two_step_mean(make_sim, reading):
    """u(t) = +A, u(t + dt) = -A at every node: with (u(t) + u(t - dt)) / 2 the second exchange puts no force on
    a vertex at rest (and spreads none); read as u(t) it puts zeta (-A) on every vertex."""
    scene, _ = capsule_scene()
    scene["fluid_coupling"] = {"fluid_velocity": reading, "stencil": "delta4"}
    sim = make_sim(scene)
    coupling = sim.components["fluid_coupling"]
    m = sim.components["membrane_model"].membranes[0]
    A = np.array([0.01, -0.02, 0.005])
    m.v[...] = 0.0
    for sign in (1.0, -1.0):
        coupling.u_field[...] = sign * A[:, None, None, None]
        m.f[...] = 0.0
        coupling.field[...] = 0.0
        coupling.exchange()
    if reading == "two-step":
        np.testing.assert_allclose(m.f, 0.0, atol=1e-15)
        np.testing.assert_allclose(coupling.field, 0.0, atol=1e-15)
    else:
        np.testing.assert_allclose(m.f, np.tile(-coupling.zeta * A, (m.n, 1)), rtol=1e-12)


def test_the_two_step_mean_of_a_steady_flow_is_the_flow(make_sim):
    """A steady uniform flow: the friction is zeta (U - v) from the first exchange on, and the exchange is
    momentum-conserving (the force spread sums to minus the force on the vertices)."""
    scene, _ = capsule_scene()
    scene["fluid_coupling"] = {"stencil": "delta4"}
    sim = make_sim(scene)
    coupling = sim.components["fluid_coupling"]
    m = sim.components["membrane_model"].membranes[0]
    U = np.array([0.01, 0.0, -0.003])
    coupling.u_field[...] = U[:, None, None, None]
    m.v[...] = 0.002
    for _ in range(2):
        m.f[...] = 0.0
        coupling.field[...] = 0.0
        coupling.exchange()
        np.testing.assert_allclose(m.f, np.tile(coupling.zeta * (U - 0.002), (m.n, 1)), rtol=1e-12)
        np.testing.assert_allclose(coupling.field.sum(axis=(1, 2, 3)) / coupling.scale, -m.f.sum(axis=0),
                                   rtol=1e-10)
