"""squeezelab core: units, scene description, component registry, scheduler, output and CLI.

The core holds no physics. Flow solvers, membranes, couplings and damage models are components
found through the registry (entry-point group ``squeezelab``).
"""
from core.errors import SceneError, SimulationError
from core.hookspecs import hookimpl
from core.units import UnitSystem

__all__ = ["SceneError", "SimulationError", "UnitSystem", "hookimpl"]
