"""Duct flow, Couette flow, decaying shear wave, mass conservation and the per-node force field."""
import numpy as np
import pytest

from core.simulation import Operation
from tests.conftest import lattice_units, run_to_steady

MU = 1e-3


def white_duct(y, z, a, b, G, mu, terms=99):
    """White, Viscous Fluid Flow, Eq. 3-48: -a <= y <= a, -b <= z <= b, G = -dp/dx."""
    u = np.zeros(np.broadcast(y, z).shape)
    for i in range(1, terms + 1, 2):
        u += ((-1) ** ((i - 1) // 2) * (1 - np.cosh(i * np.pi * z / (2 * a)) / np.cosh(i * np.pi * b / (2 * a)))
              * np.cos(i * np.pi * y / (2 * a)) / i**3)
    return 16 * a**2 / (mu * np.pi**3) * G * u


def test_rectangular_duct_matches_series_solution(make_sim):
    W, Z, tau = 16e-6, 12e-6, 0.8
    units = lattice_units(tau)
    G = 2e5
    sim = make_sim({"units": units, "components": {"flow_solver": "lbm-d3q19", "geometry": "duct"},
                    "fluid": {"driving": {"mode": "body_force", "body_force": [G, 0, 0]}},
                    "geometry": {"length": 1e-6, "width": W, "depth": Z}})
    solver = run_to_steady(sim, tolerance=1e-11)
    u = solver.fields()["velocity"].value()[0, 1:-1, 1:-1, 0]
    y = (np.arange(16) + 0.5) * 1e-6 - W / 2
    z = (np.arange(12) + 0.5) * 1e-6 - Z / 2
    exact = white_duct(y[:, None], z[None, :], W / 2, Z / 2, G, MU)
    rel = np.abs(u - exact).max() / exact.max()
    assert rel < 5e-3, rel
    # and the flow rate, the integral of the same series
    assert u.sum() == pytest.approx(exact.sum(), rel=3e-3)


@pytest.mark.parametrize("collision", ["bgk", "trt"])
def test_couette_flow_between_moving_walls_is_linear(make_sim, collision):
    """Bounce-back on moving walls: plates at y = 0 and y = H moving at -U and +U give u = U(2y/H - 1)."""
    U, H = 0.05, 12e-6
    sim = make_sim({"units": lattice_units(1.0), "components": {"flow_solver": "lbm-d3q19", "geometry": "slab",
                                                                "collision": collision},
                    "geometry": {"length": 1e-6, "height": H, "depth": 1e-6,
                                 "lower_wall_velocity": [-U, 0, 0], "upper_wall_velocity": [U, 0, 0]}})
    solver = run_to_steady(sim)
    u = solver.fields()["velocity"].value()[0, 1:-1, 0, 0]
    y = (np.arange(12) + 0.5) * 1e-6
    np.testing.assert_allclose(u, U * (2 * y / H - 1), rtol=0, atol=1e-9 * U)


@pytest.mark.parametrize("collision, tau", [("bgk", 0.8), ("trt", 0.8), ("trt", 0.53)])
def test_shear_wave_decay_gives_the_lattice_viscosity(make_sim, collision, tau):
    """u_x = U sin(k y) decays as exp(-nu k^2 t) with nu = (tau - 1/2)/3 (lattice units), within 1 %."""
    N = 64
    units = lattice_units(tau)
    sim = make_sim({"units": units, "components": {"flow_solver": "lbm-d3q19", "geometry": "periodic-box",
                                                  "collision": collision},
                    "geometry": {"length": 1e-6, "width": N * 1e-6, "depth": 1e-6}})
    solver = sim.components["flow_solver"]
    k = 2 * np.pi / N
    y = np.arange(N)
    U = 0.01 * 1e-6 / units["time_step"]  # lattice 0.01
    vel = np.zeros((1, N, 1, 3))
    vel[0, :, 0, 0] = U * np.sin(k * y)
    solver.initialize(velocity=vel)
    nu = (tau - 0.5) / 3
    t_decay = 1 / (nu * k * k)
    amps, times = [], []
    for _ in range(12):
        sim.run(steps=max(1, int(t_decay / 10)), roles=("fluid",))
        ux = solver.fields()["velocity"].value()[0, :, 0, 0]
        amps.append(2 * np.mean(ux * np.sin(k * y)))
        times.append(solver.steps)
    slope = np.polyfit(times[2:], np.log(amps[2:]), 1)[0]
    assert -slope / k**2 == pytest.approx(nu, rel=0.01)


def test_mass_is_conserved_to_round_off(make_sim):
    """Halfway bounce-back on a channel with a constriction: total mass constant over 2000 steps."""
    sim = make_sim({"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"},
                    "fluid": {"driving": {"mode": "body_force", "body_force": [3e7, 0, 0]}},
                    "geometry": {"length": 8e-6, "width": 9e-6, "depth": 6e-6, "constriction_length": 3e-6,
                                 "constriction_width": 3e-6}})
    solver = sim.components["flow_solver"]
    m0 = solver.total_mass_lattice()
    sim.run(steps=2000)
    assert solver.mean_velocity_lattice() > 5e-5            # the flow is moving
    assert solver.total_mass_lattice() == pytest.approx(m0, rel=1e-12)


def test_per_node_force_field_equals_the_body_force(make_sim):
    """The seam couplings use: a force density spread into the field each step drives the same flow."""
    from tests.system.test_poiseuille import slab_scene
    scene, f_si = slab_scene(8, 0.8)
    a = make_sim(scene)
    sa = run_to_steady(a)
    scene_b, _ = slab_scene(8, 0.8)
    scene_b["fluid"]["driving"]["body_force"] = [0.0, 0.0, 0.0]
    b = make_sim(scene_b)
    sb = b.components["flow_solver"]
    f_lat = sa.body_force_lattice[0]

    def spread(sim):
        field = sb.request_force_field()
        field[0][~sb.solid] += f_lat

    b.add_operation(Operation("test-spread", "coupling", spread))
    pred = sb.steady_state(1e-13)
    b.run(until=pred, check_interval=500, max_steps=200_000)
    np.testing.assert_allclose(sb.fields()["velocity"].value(), sa.fields()["velocity"].value(), rtol=1e-9,
                               atol=1e-14)
