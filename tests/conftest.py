
import os

import pytest

from core.registry import default_registry
from core.scene import load_scene
from core.simulation import Simulation

# no compile-ahead helper beside the suite's runs (core/compile_ahead.py; tested on its own in
# tests/system/test_compile_ahead.py): it would share the cores with the tests' own work
os.environ.setdefault("SQUEEZELAB_COMPILE_AHEAD", "0")


@pytest.fixture(scope="session")
def registry():
    return default_registry()


@pytest.fixture
def make_sim(registry):
    """Build a Simulation from a scene dict (SI units, same tables as a TOML file)."""
    def make(scene: dict, overrides=()):
        return Simulation(load_scene(scene, registry, list(overrides)), registry)
    return make


def lattice_units(tau: float, dx: float = 1e-6, nu: float = 1e-6) -> dict:
    """A [units] table whose time step gives the lattice relaxation time ``tau`` for viscosity nu."""
    return {"grid_spacing": dx, "time_step": (tau - 0.5) * dx * dx / (3.0 * nu)}


def run_to_steady(sim, tolerance=1e-13, check=500, max_steps=400_000):
    solver = sim.components["flow_solver"]
    pred = solver.steady_state(tolerance)
    n = sim.run(until=pred, check_interval=check, roles=("fluid",), max_steps=max_steps)
    assert n < max_steps, "did not reach a steady state"
    return solver
