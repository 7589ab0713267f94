"""Areal strain -> pore probability and radius -> porosity -> drug loading (kinds ``pore_model``, ``loading_model``)."""
