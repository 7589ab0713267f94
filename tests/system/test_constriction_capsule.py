"""The square-constriction benchmark scene (Park & Dimitrakopoulos 2013) builds as the paper describes it, and its
capsule starts inflated by the prestress and moves off downstream. The benchmark's comparison itself is a
documented run (docs/constriction_capsule.py, docs/validation.md): it does not match yet."""
from pathlib import Path

import numpy as np
import pytest

from core.scene import load_scene
from core.simulation import Simulation

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "constriction_capsule.toml"


def test_the_scene_is_the_papers_set_up(registry):
    scene = load_scene(SCENE, registry, ["membrane_model.cell.vertices=300"])
    sim = Simulation(scene, registry)
    g = sim.components["flow_solver"].geometry
    d = g.description
    hc = 0.5 * (d["constriction_end"] - d["constriction_start"])
    assert hc == pytest.approx(5e-6)                                       # |x| < H_c
    assert d["effective_constriction_width"] == d["effective_constriction_depth"] == pytest.approx(2 * hc)
    assert d["effective_width"] == d["effective_depth"] == pytest.approx(4 * hc)    # half-height 2 H_c
    cell = sim.components["membrane_model"].membranes[0]
    assert cell.area() / cell.reference.area == pytest.approx(1.05 ** 2, rel=1e-9)      # alpha_p = 0.05
    assert cell.volume() == pytest.approx(cell.reference.volume, rel=1e-12)   # the enclosed fluid keeps its volume
    x0 = cell.x[:, 0].mean() * g.spacing + g.origin[0]
    assert (x0 - 0.5 * (d["constriction_start"] + d["constriction_end"])) / hc == pytest.approx(-4.0, abs=0.02)
    fluid = sim.components["flow_solver"]
    mu, u = fluid.viscosity, 2e-3
    assert mu * u / cell.shear_modulus == pytest.approx(0.1)               # Ca = mu U_avg / G_s
    assert fluid.density * u * hc / mu == pytest.approx(0.01)              # Re on H_c
    sim.run(steps=600)
    assert cell.x[:, 0].mean() * g.spacing + g.origin[0] > x0              # carried downstream
    assert np.isfinite(cell.x).all()
