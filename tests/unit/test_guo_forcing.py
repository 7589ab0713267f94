"""Guo forcing (Guo, Zheng, Shi, Phys. Rev. E 65, 046308 (2002)) on the collisions of a uniform periodic box.

In a uniform state streaming is the identity, so each step is one collision on every node. Guo's scheme
with the force density F (lattice units, dt = 1): the velocity of a step is u = (sum_i c_i f_i + F/2) / rho
(f_i the populations before the collision), the collision keeps the mass and adds F to the momentum.
Starting from rest, after n steps sum_i c_i f_i = n F and the velocity of the last step is (n - 1/2) F / rho.
"""
import numpy as np
import pytest

from flowsolvers.lattice import VELOCITIES
from tests.conftest import lattice_units

DX = 1e-6
RHO0 = 1500.0          # kg/m^3: the scene's density (not water's, so the lattice density factor is not 1)
NU = 1e-6              # m^2/s
F_LATTICE = 1e-4       # the force density in lattice units wanted (rho0 dx / dt^2 per unit)


def box(make_sim, collision, tau, shape=(4, 3, 2), body_force=True):
    """A wall-less periodic box driven by a uniform SI body force f = F_LATTICE rho0 dx / dt^2."""
    units = lattice_units(tau, DX, NU)
    dt = units["time_step"]
    f_si = F_LATTICE * RHO0 * DX / dt**2 if body_force else 0.0
    scene = {"units": units,
             "components": {"flow_solver": "lbm-d3q19", "collision": collision, "geometry": "periodic-box"},
             "fluid": {"density": RHO0, "viscosity": RHO0 * NU,
                       "driving": {"mode": "body_force", "body_force": [f_si, 0.0, 0.0]}},
             "geometry": {"length": shape[0] * DX, "width": shape[1] * DX, "depth": shape[2] * DX}}
    sim = make_sim(scene)
    return sim, sim.components["flow_solver"], f_si, dt


def momentum(f):
    """sum_i c_i f_i per node [3, z, y, x] (the rest part w_i of the stored deviations carries none)."""
    return np.einsum("qd,qzyx->dzyx", VELOCITIES.astype(float), f)


CASES = [("bgk", 0.8), ("trt", 0.8), ("trt", 1.7)]


@pytest.mark.parametrize("collision, tau", CASES)
def test_one_forced_collision_keeps_the_mass_and_adds_F_dt_to_the_momentum(make_sim, collision, tau):
    """Guo et al. 2002's moment conditions: the collision with the forcing term keeps sum_i f_i and adds F dt to
    sum_i c_i f_i, here from rest at a density rho != rho0; over two steps the momentum is 2 F dt."""
    sim, solver, f_si, dt = box(make_sim, collision, tau)
    # SI -> lattice: the acceleration f / rho0 in dx / dt^2
    assert solver.body_force_lattice[0] == pytest.approx(f_si / RHO0 * dt**2 / DX, rel=1e-12, abs=0)
    rho = 1.2
    shape = solver.geometry.shape
    solver.initialize(density=np.full(shape, rho * RHO0))
    mass0 = 1.0 + solver.populations().sum(axis=0)                    # populations are stored as f_i - w_i
    solver.step()
    np.testing.assert_allclose(1.0 + solver.populations().sum(axis=0), mass0, rtol=1e-14)
    j = momentum(solver.populations())
    np.testing.assert_allclose(j[0], F_LATTICE, rtol=1e-10)
    np.testing.assert_allclose(j[1:], 0.0, atol=1e-12 * F_LATTICE)
    solver.step()                                        # momentum balance: d(rho u)/dt = F
    np.testing.assert_allclose(momentum(solver.populations())[0], 2 * F_LATTICE, rtol=1e-10)


@pytest.mark.parametrize("collision, tau", CASES)
def test_reported_velocity_is_the_half_force_corrected_momentum(make_sim, collision, tau):
    """Guo et al. 2002's velocity: u = (sum_i c_i f_i + F dt / 2) / rho. From rest at density rho the velocity of
    step n is (n - 1/2) f dt / rho in SI, both in the solver's velocity field and in the field the
    couplings interpolate from."""
    sim, solver, f_si, dt = box(make_sim, collision, tau)
    rho_si = 1.2 * RHO0
    shape = solver.geometry.shape
    solver.initialize(density=np.full(shape, rho_si))
    coupling_u = solver.request_velocity_field()         # lattice units, written by the kernel
    for n in (1, 2, 3):
        solver.step()
        expected = (n - 0.5) * f_si * dt / rho_si         # m/s
        u = solver.fields()["velocity"].value()
        np.testing.assert_allclose(u[..., 0], expected, rtol=1e-10)
        np.testing.assert_allclose(u[..., 1:], 0.0, atol=1e-12 * expected)
        np.testing.assert_allclose(coupling_u[0] * DX / dt, expected, rtol=1e-10)
        np.testing.assert_allclose(solver.fields()["density"].value(), rho_si, rtol=1e-12)


@pytest.mark.parametrize("collision, tau", CASES)
def test_point_force_of_a_coupling_adds_its_momentum_and_no_mass(make_sim, collision, tau):
    """The per-node force field of the couplings goes through the same Guo source: a force F on one node of
    a periodic box changes the total momentum by exactly F in one step (streaming conserves it), the total
    mass not at all."""
    sim, solver, _, _ = box(make_sim, collision, tau, shape=(6, 5, 4), body_force=False)
    solver.initialize()
    field = solver.request_force_field()
    F = np.array([2e-4, -1e-4, 3e-5])
    field[:, 1, 2, 3] = F                                 # internal axes [component, z, y, x]
    solver.step()
    np.testing.assert_allclose(solver.populations().sum(axis=0).sum(), 0.0, atol=1e-15)
    np.testing.assert_allclose(momentum(solver.populations()).sum(axis=(1, 2, 3)), F, rtol=1e-10, atol=1e-12 * F_LATTICE)
