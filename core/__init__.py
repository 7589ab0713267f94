"""squeezelab core: units, scene description, component registry, scheduler, output and CLI.

The core holds no physics. Flow solvers, membranes, couplings and damage models are components
found through the registry (entry-point group ``squeezelab``).
"""
from core.kernel_cache import use_keyed_cache

use_keyed_cache(claims=False)  # before any kernel module is imported (core.kernel_cache says why); numba not yet

from core.errors import SceneError, SimulationError  # noqa: E402
from core.hookspecs import hookimpl  # noqa: E402
from core.units import UnitSystem  # noqa: E402

__all__ = ["SceneError", "SimulationError", "UnitSystem", "hookimpl"]
