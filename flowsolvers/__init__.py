"""Fluid: the D3Q19 lattice Boltzmann solver, its collision models and the flow geometries."""
