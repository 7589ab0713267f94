"""Plane Poiseuille flow against the analytic parabola (BGK and TRT), with its convergence order."""
import numpy as np
import pytest

from tests.conftest import lattice_units, run_to_steady


def slab_scene(n, tau, collision="trt", magic=None, precision="f64", u_max=0.02):
    """A slab n nodes high; body force chosen for a lattice centre velocity u_max."""
    dx, nu = 1e-6, 1e-6
    units = lattice_units(tau, dx, nu)
    nu_lat = (tau - 0.5) / 3
    f_lat = 8 * nu_lat * u_max / n**2                       # lattice acceleration
    # lattice force density -> SI: rho (kg/m^3) * a (m/s^2), a = f_lat dx/dt^2
    f_si = 1000.0 * f_lat * dx / units["time_step"] ** 2
    scene = {"units": units,
             "components": {"flow_solver": "lbm-d3q19", "collision": collision, "geometry": "slab"},
             "fluid": {"density": 1000.0, "viscosity": 1e-3, "precision": precision,
                       "driving": {"mode": "body_force", "body_force": [f_si, 0.0, 0.0]}},
             "geometry": {"length": 1e-6, "height": n * dx, "depth": 1e-6}}
    if magic is not None:
        scene["collision"] = {"magic_parameter": magic}
    return scene, f_si


def profile_error(make_sim, n, tau, tolerance=1e-13, **kw):
    scene, f_si = slab_scene(n, tau, **kw)
    sim = make_sim(scene)
    solver = run_to_steady(sim, tolerance=tolerance)
    u = solver.fields()["velocity"].value()[0, 1:-1, 0, 0]  # m/s at the fluid nodes
    H = n * 1e-6
    y = (np.arange(n) + 0.5) * 1e-6
    exact = f_si / (2 * 1e-3) * y * (H - y)
    return np.sqrt(np.mean((u - exact) ** 2)) / np.sqrt(np.mean(exact**2)), u, exact


@pytest.mark.parametrize("tau", [0.55, 0.8, 1.5])
def test_trt_magic_3_16_is_exact_for_any_tau(make_sim, tau):
    """TRT with Lambda = 3/16 puts the halfway wall exactly halfway: the parabola is exact."""
    err, u, exact = profile_error(make_sim, 8, tau)
    assert err < 1e-9


def test_bgk_error_depends_on_tau(make_sim):
    """BGK + halfway bounce-back is exact only at tau = 1/2 + sqrt(3/16); off it the wall slips."""
    e_exact, _, _ = profile_error(make_sim, 8, 0.5 + np.sqrt(3 / 16), collision="bgk")
    e_off, _, _ = profile_error(make_sim, 8, 1.5, collision="bgk")
    assert e_exact < 1e-9
    assert e_off > 1e-3


@pytest.mark.parametrize("collision, magic", [("bgk", None), ("trt", 0.75)])
def test_second_order_convergence(make_sim, collision, magic):
    """Away from its exact point the L2 error falls as N^-2 over three resolutions (tau fixed)."""
    errs = [profile_error(make_sim, n, 1.2, collision=collision, magic=magic)[0] for n in (8, 16, 32)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(errs[0] > 1e-4)
    assert np.allclose(orders, 2.0, atol=0.15), (errs, orders)


def test_float32_matches_analytic(make_sim):
    # float32 round-off limits how still the steady state gets: a looser steadiness criterion
    err, u, exact = profile_error(make_sim, 16, 0.8, precision="f32", tolerance=1e-6)
    assert err < 2e-4


def test_body_force_density_at_a_non_water_density(make_sim):
    """Plane Poiseuille u(y) = f y (H - y) / (2 mu), u_max = f H^2 / (8 mu), at rho = 1500 kg/m^3: the SI force
    density f drives the acceleration f / rho (at water's density the lattice density is 1 and a wrong
    density factor would not show)."""
    n, tau = 8, 0.8
    scene, _ = slab_scene(n, tau)                            # nu = 1e-6 m^2/s, dx = 1 um
    rho = 1500.0
    mu = rho * 1e-6                                          # Pa s: the same nu, so the same tau
    H = n * 1e-6
    u_max = 0.1                                              # m/s (lattice 0.01 at this dt)
    f = 8 * mu * u_max / H**2                                # N/m^3
    scene["fluid"].update(density=rho, viscosity=mu)
    scene["fluid"]["driving"]["body_force"] = [f, 0.0, 0.0]
    solver = run_to_steady(make_sim(scene))
    u = solver.fields()["velocity"].value()[0, 1:-1, 0, 0]
    y = (np.arange(n) + 0.5) * 1e-6
    exact = f / (2 * mu) * y * (H - y)
    np.testing.assert_allclose(u, exact, rtol=1e-8)         # TRT, Lambda = 3/16: exact parabola
    assert u.max() == pytest.approx(u_max * (1 - 1 / n**2), rel=1e-8)   # nodes at y = H/2 +- dx/2
