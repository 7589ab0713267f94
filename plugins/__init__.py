"""Couplings between the physics packages (fluid-membrane friction coupling, nucleus and wall contacts)
and the study's default bundle. They arrive with the membrane issues; the seams they plug into are the
``fluid_coupling``, ``contact`` and ``integrator`` kinds of core.registry and the per-node force field
of flowsolvers.lbm.LatticeBoltzmannSolver.request_force_field."""
from pathlib import Path

from core.kernel_cache import use_keyed_cache

use_keyed_cache()          # before any kernel of this package is defined (core.kernel_cache says why)

_HERE = Path(__file__).resolve().parent
SCENE_DIR = _HERE / "scenes" if (_HERE / "scenes").is_dir() else _HERE.parent / "scenes"
"""The study's scene files: installed inside this package from a wheel (pyproject maps the package
``plugins.scenes`` to the repository's top-level ``scenes/`` folder), that folder itself in a source tree."""
