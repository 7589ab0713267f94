"""Areal strain -> pore probability and radius -> porosity -> drug loading (kinds ``pore_model``, ``loading_model``).

``pores``: the pore models (Eq. 20-21 of the study) and their per-triangle numba kernels; ``loading``: the
drug-loading models (Eq. 22-25); ``plugin``: their registration (entry point ``damage_models``). See
docs/damage_models.md.
"""
from core.kernel_cache import use_keyed_cache

use_keyed_cache()          # before any kernel of this package is defined (core.kernel_cache says why)

