"""Triangulated spring-network membranes (cell and nucleus) and their force models (kind ``membrane_model``)."""
from core.kernel_cache import use_keyed_cache

use_keyed_cache()          # before any kernel of this package is defined (core.kernel_cache says why)

