"""The capsule in simple shear on a coarse, fast mesh: steady Taylor deformation against the published
neo-Hookean value (D = 0.26-0.28 at mu gamma_dot a / E_s = 0.05, E_s = 3 G_s), within 10 %."""
from pathlib import Path

import pytest

from core.scene import load_scene
from core.simulation import Simulation

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "shear_capsule.toml"


def test_shear_capsule_matches_the_reference(registry):
    scene = load_scene(SCENE, registry, ["membrane_model.cell.vertices=300", "run.duration=6e-4"])
    sim = Simulation(scene, registry)
    rep = sim.components["reporter"]
    sim.run(duration=scene.run.duration)
    d = sim.derived()
    assert d["capillary_number"] == pytest.approx(0.15, rel=1e-3)        # mu gamma_dot a / G_s
    # mu gamma_dot a / E_s = 0.05: D = 0.26-0.28 (Ramanujan & Pozrikidis 1998, JFM 361, 117; Doddi & Bagchi 2008)
    assert d["taylor_deformation"] == pytest.approx(0.27, rel=0.10)
    # the inclination starts at 45 deg as Ca -> 0 (Barthes-Biesel & Rallison 1981) and falls with Ca; no
    # published value at this Ca is at hand for a tighter lower bound (docs/validation.md measures 29.2 deg)
    assert 20 < d["inclination_angle"] * 180 / 3.141592653589793 < 45
    assert abs(d["cell_volume_drift"]) < 0.02
    assert len(rep.history) > 10


@pytest.mark.parametrize("law", ["neohookean-continuum"])
def test_continuum_neo_hookean_capsule_at_large_deformation(registry, law):
    """The exact neo-Hookean law on the triangles (membranes/forces.py), 500 vertices, a = 4 dx, at
    mu gamma_dot a / E_s = 0.1 (gamma_dot t = 8; D settles by gamma_dot t = 4): D within +-0.02 of the
    published 0.385-0.393 (Ramanujan & Pozrikidis 1998; Doddi & Bagchi 2008), where the spring network gives
    0.346 (it strain-hardens: docs/validation.md, "Membrane laws"). This checks the law in a flow on the coarse
    set-up (Re = 0.36); refined at a matched Re = 0.091, D converges to 0.399 (docs/validation.md)."""
    u = 0.3 * 1.2124                                                     # Ca = mu gamma_dot a / G_s = 0.3
    scene = load_scene(SCENE, registry, [f"components.membrane_model={law}", "run.duration=3.52e-4",
                                         f"geometry.lower_wall_velocity=[{-u}, 0.0, 0.0]",
                                         f"geometry.upper_wall_velocity=[{u}, 0.0, 0.0]"])
    sim = Simulation(scene, registry)
    sim.run(duration=scene.run.duration)
    d = sim.derived()
    assert d["capillary_number"] / 3 == pytest.approx(0.1, rel=1e-3)    # mu gamma_dot a / E_s, E_s = 3 G_s
    assert 0.385 - 0.02 < d["taylor_deformation"] < 0.393 + 0.02
    assert abs(d["cell_volume_drift"]) < 0.02


def test_a_nucleated_capsule_deforms_less_than_a_simple_one(registry):
    """The compound capsule in shear (the study's own validation of its compound cell): a concentric nucleus
    (eta = 0.5, 5 x the cell's k_s, the Morse contact of Table II) makes the cell deform less and incline
    more than the simple capsule at the same Ca (published trend: Luo et al.; Alizad Banaei et al.). Coarse:
    a = 4 dx, 500 + 250 vertices, gamma_dot t = 8, mu gamma_dot a / E_s = 0.1 (here D 0.177 against 0.394;
    docs/validation.md, at a = 6 dx: 0.183 against 0.416)."""
    u = 0.3 * 1.2124
    common = ["components.membrane_model=neohookean-continuum", "run.duration=3.52e-4",
              f"geometry.lower_wall_velocity=[{-u}, 0.0, 0.0]", f"geometry.upper_wall_velocity=[{u}, 0.0, 0.0]"]
    nucleus = ["components.contact=morse", "membrane_model.nucleus.radius=2e-6", "membrane_model.nucleus.vertices=0",
               "membrane_model.nucleus.stretching=3.5e-3", "membrane_model.nucleus.local_area=0.0",
               "membrane_model.nucleus.global_area=0.0", "membrane_model.nucleus.volume=0.0",
               "membrane_model.nucleus.bending=1e-19", "membrane_model.nucleus.center=[12e-6, 16e-6, 8e-6]",
               "contact.epsilon=1e-14", "contact.alpha=2e6", "contact.r_min=1e-6", "contact.r_cut=1e-6"]
    out = {}
    for name, extra in (("simple", []), ("compound", nucleus)):
        sim = Simulation(load_scene(SCENE, registry, common + extra), registry)
        sim.run(duration=3.52e-4)
        out[name] = sim.derived()
    simple, compound = out["simple"], out["compound"]
    assert compound["taylor_deformation"] < 0.8 * simple["taylor_deformation"]
    assert compound["inclination_angle"] > simple["inclination_angle"]
    assert compound["inclination_angle"] < 3.141592653589793 / 4 + 0.05    # at most the 45 deg of a sphere
    assert abs(compound["cell_volume_drift"]) < 0.02 and abs(compound["nucleus_volume_drift"]) < 0.02


def _low_re_settings():
    """docs/shear_low_re.settings, the documented way to set Ca, a/dx and Re (docs is not a package)."""
    import importlib.util
    path = SCENE.parents[1] / "docs" / "shear_low_re.py"
    spec = importlib.util.spec_from_file_location("shear_low_re", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.settings


def test_continuum_neo_hookean_capsule_at_small_deformation(registry):
    """mu gamma_dot a / E_s = 0.0125 at Re = 0.091 (docs/shear_low_re.py), a = 4 dx, 500 vertices, gamma_dot t = 6:
    D within +-0.02 of Doddi & Bagchi 2008's steady 0.083 (digitised in D. Huet's Basilisk sandbox,
    data/nh_shear_3d/bagchi_ca0.0125.csv). The band is a quarter of D: it catches a wrong law, Ca convention or
    Re, not the mesh (0.089 here, 0.0826 at a = 8 dx: docs/validation.md)."""
    sets = _low_re_settings()(0.0125, 4, 0.091, strain=6.0)
    scene = load_scene(SCENE, registry, ["components.membrane_model=neohookean-continuum"] + sets)
    sim = Simulation(scene, registry)
    sim.run(duration=scene.run.duration)
    d = sim.derived()
    assert d["capillary_number"] / 3 == pytest.approx(0.0125, rel=1e-3)
    rho = sim.components["flow_solver"].density
    assert rho * d["shear_rate"] * 4e-6 ** 2 / 1e-3 == pytest.approx(0.091, rel=1e-3)        # Re
    assert 0.083 - 0.02 < d["taylor_deformation"] < 0.083 + 0.02
    assert abs(d["cell_volume_drift"]) < 0.01


def test_a_warm_up_adds_nothing_to_the_steady_deformation(registry):
    """A warm-up runs the flow and the reporters with the capsule held in its reference shape: its samples (D
    about 0) must not enter the steady average (they did, and a long warm-up pulled the reported D to 0)."""
    scene = load_scene(SCENE, registry, ["membrane_model.cell.vertices=300"])
    sim = Simulation(scene, registry)
    rep = sim.components["reporter"]
    sim.run(steps=20 * rep.interval, roles=("fluid", "reporter"))
    assert rep.history == []
    sim.run(steps=3 * rep.interval)
    assert len(rep.history) == 3 and all(t > 20 * rep.interval * scene.units.time_step for t, _, _ in rep.history)
