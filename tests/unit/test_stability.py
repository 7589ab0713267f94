"""The pre-run stability guard (core.stability): each limit against a short explicit run or an exact result."""
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from core.errors import SimulationError
from core.scene import load_scene
from core.simulation import Simulation
from core.stability import Limit, check_scene, failed, format_limits
from core.units import UnitSystem
from membranes import forces as F
from membranes.mesh import ReferenceGeometry, sphere
from membranes.model import MembraneConfig, SpringNetworkMembranes, network_stiffness
from plugins.couplings.ibm import friction_beta_limit
from plugins.integrator import leapfrog
from plugins.contacts import laws as L

SCENES = Path(__file__).resolve().parents[2] / "scenes"


# --------------------------------------------------------------------------------------------------
# The explicit integrator: a single spring


def two_vertex_run(k, m, steps=3000, amp=1e-3, friction=0.0):
    """Two vertices joined by one neo-Hookean edge (rest length 1), the project's force kernel and leapfrog,
    lattice units (dt = 1); optional friction -zeta v on the stored half-step velocity. Largest |l - l0|."""
    x = np.array([[0.0, 0.0, 0.0], [1.0 + amp, 0.0, 0.0]])
    v = np.zeros_like(x)
    f = np.zeros_like(x)
    edges, l0 = np.array([[0, 1]]), np.array([1.0])
    worst = 0.0
    for _ in range(steps):
        f[:] = -friction * v
        F.add_stretching(x, edges, l0, k, True, f)
        leapfrog(x, v, f, 1.0 / m)
        worst = max(worst, abs(np.linalg.norm(x[1] - x[0]) - 1.0))
        if not math.isfinite(worst) or worst > 1.0:
            return math.inf
    return worst


def two_vertex_model(k_si, mass_si, units):
    """A SpringNetworkMembranes holding only the two-vertex 'membrane' above (the guard's own code path)."""
    model = SpringNetworkMembranes.__new__(SpringNetworkMembranes)
    cfg = MembraneConfig(stretching=k_si, local_area=0.0, global_area=0.0, bending=0.0, volume=0.0,
                         vertex_mass=mass_si)
    lat = units.to_lattice
    m = SimpleNamespace(name="cell", config=cfg, x=np.array([[0.0, 0, 0], [1.0, 0, 0]]), n=2,
                        edges=np.array([[0, 1]]), triangles=np.zeros((0, 3), int), wings=np.zeros((0, 4), int),
                        reference=SimpleNamespace(area=0.0, volume=0.0), mass=lat(mass_si, "mass"),
                        k_s=lat(k_si, "surface_tension"), k_al=0.0, k_ag=0.0, k_b=0.0, k_v=0.0)
    model.membranes, model.units, model.path, model.explicit = [m], units, "membrane_model", True
    return model


@pytest.mark.parametrize("omega_dt, stable", [(1.9, True), (2.1, False)])
def test_single_spring_limit(omega_dt, stable):
    """omega = sqrt(2 k / m) for two vertices of mass m (reduced mass m / 2): leapfrog is stable for
    omega dt < 2. Just below the limit the spring stays bounded, just above it blows up, and the guard
    passes the first and flags the second, naming the stretching modulus."""
    units = UnitSystem(time_step=1e-8)
    mass = 1e-15
    k_si = omega_dt**2 * mass / (2.0 * units.time_step**2)        # analytic, independently of the guard
    k_lat, m_lat = units.to_lattice(k_si, "surface_tension"), units.to_lattice(mass, "mass")
    worst = two_vertex_run(k_lat, m_lat)
    assert (worst < 0.01) == stable
    (lim,) = two_vertex_model(k_si, mass, units).stability_limits()
    assert lim.value == pytest.approx(omega_dt, rel=1e-9)
    assert lim.ok == stable and lim.path == "membrane_model.cell.stretching"
    if not stable:
        dt_max = 2.0 * math.sqrt(mass / (2 * k_si))
        assert f"{dt_max:.3g} s" in lim.message and "vertex mass 1e-15 kg" in lim.message


@pytest.mark.parametrize("a", [0.3, 0.7])
def test_damped_spring_limit(a):
    """With friction on the half-step velocity (zeta dt / m = a) the leapfrog limit is
    (omega dt)^2 < 4 - 2 a: the coupling's vertex-side limit."""
    w_c = math.sqrt(4.0 - 2.0 * a)
    for w, stable in ((0.97 * w_c, True), (1.03 * w_c, False)):
        assert (two_vertex_run(w * w / 2.0, 1.0, friction=a) < 0.01) == stable


def fd_jacobian_max_eigenvalue(mesh, k):
    """Largest eigenvalue of -dF/dx of the project's force kernels (central differences, dense)."""
    x0 = mesh.vertices.copy()
    ref = ReferenceGeometry.of(x0, mesh)

    def forces(x):
        f = np.zeros_like(x)
        F.add_stretching(x, mesh.edges, ref.edge_length, k["k_s"], True, f)
        F.add_area_and_volume(x, mesh.triangles, ref.triangle_area, k["k_al"], ref.area, k["k_ag"], ref.volume,
                              k["k_v"], f)
        F.add_bending(x, mesh.wings, ref.dihedral_angle, ref.dihedral_turn, k["k_b"], f)
        return f.ravel()

    n, eps = x0.size, 1e-6
    J = np.empty((n, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        J[:, j] = -(forces(x0 + d.reshape(-1, 3)) - forces(x0 - d.reshape(-1, 3))) / (2 * eps)
    return float(np.linalg.eigvals(J).real.max())


@pytest.mark.parametrize("k", [
    {"k_s": 7e-5, "k_al": 0.0, "k_ag": 3e-5, "k_b": 5e-7, "k_v": 9e-3},       # the study's cell, lattice units
    {"k_s": 1e-5, "k_al": 0.0, "k_ag": 0.0, "k_b": 1e-3, "k_v": 0.0},         # bending-dominated
])
def test_network_stiffness_is_the_kernels_largest_eigenvalue(k):
    mesh = sphere(60, 2.0)
    ref = ReferenceGeometry.of(mesh.vertices, mesh)
    total, terms = network_stiffness(mesh.vertices, mesh.edges, mesh.triangles, mesh.wings, area=ref.area,
                                     volume=ref.volume, **k)
    assert total == pytest.approx(fd_jacobian_max_eigenvalue(mesh, k), rel=1e-4)
    assert max(terms.values()) <= total * (1 + 1e-9) <= sum(terms.values()) * (1 + 1e-9)
    # the volume term alone is rank one: k_v |grad V|^2 / V0 ~ k_v S^2 / (n V0) (a fine, uniform mesh)
    if k["k_v"]:
        assert terms["volume"] == pytest.approx(k["k_v"] * ref.area**2 / (mesh.n_vertices * ref.volume), rel=0.1)


def membrane_alone(dt):
    """The study's cell (coarse: 500 vertices) alone with the explicit integrator: no fluid, no checks."""
    return {"units": {"time_step": dt},
            "components": {"membrane_model": "oif-neohookean", "integrator": "velocity-verlet"},
            "membrane_model": {"cell": {"vertices": 500, "radius": 6e-6, "volume": 9e4, "local_area": 2e-4},
                               "max_vertex_speed": 1e9, "max_edge_stretch": 1e9, "max_volume_drift": 1e9}}


def test_membrane_guard_brackets_the_blow_up(registry):
    """The guard's omega dt of the cell alone is exact: at 1.9 a perturbed cell stays put for 1000 steps, at
    2.1 (refused, naming the volume modulus, which sets the stiffest mode) it blows up."""
    (lim,) = check_scene(build(registry, membrane_alone(1e-8)))
    w1 = lim.value                                             # omega dt at 1e-8 s (it scales with dt)
    for target, stable in ((1.9, True), (2.1, False)):
        sim = build(registry, membrane_alone(1e-8 * target / w1))
        (lim,) = check_scene(sim)
        assert lim.value == pytest.approx(target) and lim.ok == stable
        assert lim.path == "membrane_model.cell.volume"
        m = sim.components["membrane_model"].membranes[0]
        m.x += 1e-4 * np.random.default_rng(0).standard_normal(m.x.shape)
        x0 = m.x.copy()
        with np.errstate(all="ignore"):
            try:
                sim.run(steps=1000)
                moved = float(np.abs(m.x - x0).max())
            except SimulationError:                        # the vertex-speed check: inf or NaN
                moved = math.inf
        assert (moved < 1e-2) == stable


# --------------------------------------------------------------------------------------------------
# The LB solver


def build(registry, scene, overrides=()):
    return Simulation(load_scene(scene, registry, list(overrides)), registry)


def lb_limits(sim):
    return {lim.quantity: lim for lim in sim.components["flow_solver"].stability_limits()}


def test_lb_guard_refuses_tau_near_one_half_and_accepts_the_study(registry):
    # tau = 1/2 + 1e-3 (the solver itself refuses only tau <= 1/2 + 1e-4)
    sim = build(registry, SCENES / "channel.toml", ["units.time_step=3.3333333e-10"])
    lim = lb_limits(sim)["tau - 1/2"]
    assert sim.components["flow_solver"].tau == pytest.approx(0.501, abs=1e-6)
    assert not lim.ok and lim.path == "units.time_step" and "0.501" in lim.message
    assert failed(check_scene(sim))
    for collision in ("trt", "bgk"):                       # the study's tau = 0.53
        sim = build(registry, SCENES / "channel.toml", [f"components.collision='{collision}'"])
        assert sim.components["flow_solver"].tau == pytest.approx(0.53)
        assert not failed(check_scene(sim))


def test_lb_expected_peak_velocity(registry):
    """Lubrication estimate: exact for a slab (u_max = f H^2 / (8 mu)); the wall speed of a Couette flow."""
    sim = build(registry, SCENES / "poiseuille.toml")
    solver = sim.components["flow_solver"]
    u, _ = solver.expected_peak_velocity()
    assert solver.units.from_lattice(u, "velocity") == pytest.approx(3.125e5 * 16e-6**2 / 8e-3, rel=1e-9)
    sim = build(registry, SCENES / "shear_capsule.toml")
    u, _ = sim.components["flow_solver"].expected_peak_velocity()
    assert sim.units.from_lattice(u, "velocity") == pytest.approx(0.18187, rel=1e-9)


@pytest.mark.parametrize("scene, overrides, quantity, path", [
    # u_max = 32 m/s at dt = 1e-8 s: Mach 0.55 (grid Reynolds number 32)
    ("poiseuille", ["fluid.driving.body_force=[1e9, 0.0, 0.0]"], "expected lattice Mach number", "fluid.driving"),
    # u_max = 50 m/s at dt = 2e-9 s (tau = 0.506): Mach 0.17, but u dx / nu = 50
    ("poiseuille", ["fluid.driving.body_force=[1.5625e9, 0.0, 0.0]", "units.time_step=2e-9"],
     "grid Reynolds number u dx / nu", "fluid.driving"),
    # tau = 5: 0.1 m/s through the constriction needs a pressure drop of 1.1 rho c_s^2
    ("channel", ["units.time_step=1.5e-6", "fluid.driving.mean_velocity=0.01"],
     "expected density variation dp / (rho c_s^2)", "fluid.driving"),
    # tau = 50: Mach 0.15 needs a body force that adds 0.077 c_s per step
    ("poiseuille", ["units.time_step=1.65e-5", "fluid.driving.body_force=[1.64e5, 0.0, 0.0]"],
     "body force per step g dt / c_s", "fluid.driving"),
    ("poiseuille", ["components.collision='bgk'", "units.time_step=1.5e-6",
                    "fluid.driving.body_force=[1e3, 0.0, 0.0]"], "tau (BGK)", "units.time_step"),
    ("poiseuille", ["units.time_step=1e-4", "fluid.driving.body_force=[0.0, 0.0, 0.0]"], "tau- - 1/2",
     "units.time_step"),
])
def test_lb_guard_refuses_each_failure_mode(registry, scene, overrides, quantity, path):
    sim = build(registry, SCENES / f"{scene}.toml", overrides)
    bad = failed(check_scene(sim))
    assert [lim.quantity for lim in bad] == [quantity] and bad[0].path == path


@pytest.mark.parametrize("name", ["channel", "poiseuille", "duct", "shear_capsule", "study_squeeze"])
def test_the_example_scenes_pass(registry, name):
    limits = check_scene(build(registry, SCENES / f"{name}.toml"))
    assert limits and not failed(limits), format_limits(limits)


# --------------------------------------------------------------------------------------------------
# The friction coupling


def test_friction_guard_on_the_study(registry):
    """The guard's verdict on the study scene's friction: 10 x Eq. 19 passes, 50 x and 100 x are refused, naming
    the field and zeta in kg/s. (That 50 x and 100 x blow up, within 600 and 90 steps, was measured by runs the
    README records; no run here. tests/system/test_stability_guard.py runs a friction blow-up.)"""
    def fluid_side(scale):
        sim = build(registry, SCENES / "study_squeeze.toml", [f"fluid_coupling.scale={scale}"])
        return [lim for lim in sim.components["fluid_coupling"].stability_limits()
                if lim.quantity.startswith("zeta dt N_w")][0]
    assert fluid_side(10.0).ok
    for scale in (50.0, 100.0):
        lim = fluid_side(scale)
        assert not lim.ok and lim.path == "fluid_coupling.scale" and "kg/s" in lim.message


# thresholds measured with capsules in a periodic box (springs off, uniform flow), as beta = zeta N_w:
# (stencil, tau, lower end of the unstable bracket). Values recorded from this project's runs (README, the
# stability map), not an independent source: the test checks that the guard's limit stays below what was
# measured; a change to the coupling that moves the thresholds needs these measured again.
MEASURED_BETA = [("delta4", 0.51, 0.216), ("delta4", 0.53, 0.41), ("delta4", 0.56, 0.79), ("delta4", 0.65, 2.25),
                 ("delta4", 0.8, 3.05), ("delta4", 1.1, 3.16), ("trilinear", 0.51, 0.036),
                 ("trilinear", 0.53, 0.050), ("trilinear", 0.56, 0.072), ("trilinear", 0.8, 0.177),
                 ("trilinear", 1.1, 0.216)]


@pytest.mark.parametrize("stencil, tau, beta_c", MEASURED_BETA)
def test_friction_limit_is_below_every_measured_threshold(stencil, tau, beta_c):
    assert friction_beta_limit(stencil, tau) < beta_c


# --------------------------------------------------------------------------------------------------
# Contacts


@pytest.mark.parametrize("law, r_cut", [(L.MorseLaw(1e-3, 2.0, 1.0), 1.0), (L.MorseLaw(1e-4, 2.0, 1.0), 1.5),
                                        (L.SoftSphereLaw(7.9e-6, 1.2), 0.5)])
def test_pair_stiffness_and_closest_distance(law, r_cut):
    """The laws' stiffness is -dF/dr of the force the kernels use (laws.pair_force), and their balance distance
    is where that force equals the given one."""
    def force(r):
        return L.pair_force(law.law, r, *law.kernel_params())
    for r in (0.2, 0.5, 0.9):
        h = 1e-6
        fd = -(force(r + h) - force(r - h)) / (2 * h)
        assert law.stiffness(r) == pytest.approx(fd, rel=1e-6)
        assert law.force(r) == pytest.approx(force(r), rel=1e-12)
    for f in (1e-4, 1e-3, 1e-2):
        r = law.balance_distance(f, r_cut)
        assert r <= r_cut
        if r < r_cut:
            assert force(r) == pytest.approx(f, rel=1e-9)
    assert law.balance_distance(0.0, r_cut) == r_cut


def _hold_limits(registry, overrides):
    sim = build(registry, SCENES / "study_squeeze.toml", ["membrane_model.cell.vertices=500", *overrides])
    return {lim.quantity.split(" (")[0]: lim for lim in check_scene(sim) if "closest expected distance /" in
            lim.quantity or "largest wall force" in lim.quantity}


def test_contact_hold_limits(registry):
    """The Morse force is bounded, 2 alpha eps (e^(2 alpha r_min) - e^(alpha r_min)) at r = 0: a pressing
    force above it has no balance point, and the guard refuses (the map's 1e-16 J let the nucleus out). The
    wall's force stops growing at min_distance: its largest force is linear in the strength a."""
    eps, alpha, rmin = 1e-3, 2.0, 1.0
    f_max = 2 * alpha * eps * (math.exp(2 * alpha * rmin) - math.exp(alpha * rmin))
    morse = L.MorseLaw(eps, alpha, rmin)
    assert morse.balance_distance(0.999 * f_max, rmin) == pytest.approx(0.0, abs=1e-3)
    assert morse.balance_distance(1.001 * f_max, rmin) == 1e-6 * rmin
    weak = _hold_limits(registry, ["contact.morse.epsilon=1e-16", "contact.soft-sphere-wall.strength=5e-26"])
    ok = _hold_limits(registry, ["contact.morse.epsilon=1e-14"])
    d, w = "closest expected distance / r_cut", "largest wall force / expected pressing force"
    assert weak[d].fails and weak[d].path == "contact.morse.epsilon" and not ok[d].fails
    assert weak[w].fails and weak[w].path == "contact.soft-sphere-wall.strength" and not ok[w].fails
    assert weak[w].value == pytest.approx(ok[w].value * 5e-26 / 5e-24, rel=1e-9)
    assert "raise contact.soft-sphere-wall.strength above" in weak[w].message


# --------------------------------------------------------------------------------------------------
# The records and the collection


def test_check_scene_collects_and_formats(registry):
    sim = build(registry, SCENES / "study_squeeze.toml", ["units.time_step=2e-7"])
    limits = check_scene(sim)
    assert all(isinstance(lim, Limit) and lim.component for lim in limits)
    paths = {lim.path for lim in failed(limits)}
    assert {"fluid.driving", "fluid_coupling.scale"} <= paths
    text = format_limits(limits)
    assert "FAIL fluid.driving" in text and "OK   units.time_step" in text
    assert {lim.status for lim in limits} <= {"OK", "WARN", "FAIL"}
    for lim in limits:
        d = lim.as_dict()
        assert d["status"] == lim.status and d["path"] == lim.path
