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
