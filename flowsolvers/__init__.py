"""Fluid: the D3Q19 lattice Boltzmann solver, its collision models and the flow geometries."""
from core.kernel_cache import use_keyed_cache

use_keyed_cache()          # before any kernel of this package is defined (core.kernel_cache says why)

