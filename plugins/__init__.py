"""Couplings between the physics packages (fluid-membrane friction coupling, nucleus and wall contacts)
and the study's default bundle. They arrive with the membrane issues; the seams they plug into are the
``fluid_coupling``, ``contact`` and ``integrator`` kinds of core.registry and the per-node force field
of flowsolvers.lbm.LatticeBoltzmannSolver.request_force_field."""
