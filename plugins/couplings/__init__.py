"""Fluid-membrane couplings (kind ``fluid_coupling``): the study's friction IBM (Eq. 18-19) and a classical
Peskin IBM (ibm.py), over the interpolation and spreading kernels of kernels.py."""
