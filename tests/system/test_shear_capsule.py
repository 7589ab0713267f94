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
    assert d["taylor_deformation"] == pytest.approx(0.27, rel=0.10)
    assert 15 < d["inclination_angle"] * 180 / 3.141592653589793 < 40
    assert abs(d["cell_volume_drift"]) < 0.02
    assert len(rep.history) > 10


@pytest.mark.parametrize("law", ["neohookean-continuum"])
def test_continuum_neo_hookean_capsule_at_large_deformation(registry, law):
    """The exact neo-Hookean law on the triangles (membranes/forces.py), 500 vertices, a = 4 dx, at
    mu gamma_dot a / E_s = 0.1 (gamma_dot t = 8; D settles by gamma_dot t = 4): D within +-0.02 of the
    published 0.385-0.393 (Ramanujan & Pozrikidis 1998; Doddi & Bagchi 2008), where the spring network gives
    0.346 (it strain-hardens: docs/validation.md, "Membrane laws"). This checks the law in a flow on the coarse
    set-up; refined (a = 8 dx) D converges to about 0.43, above the range (docs/validation.md)."""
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
