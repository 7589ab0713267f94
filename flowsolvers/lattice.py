"""The D3Q19 velocity set (the study's Eq. 4): velocities, weights, opposite directions.

Directions come in opposite pairs (1, 2), (3, 4), ..., (17, 18); direction 0 is at rest.
Velocities are (c_x, c_y, c_z) in physical axes.
"""
import numpy as np

VELOCITIES = np.array(
    [(0, 0, 0),
     (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1),
     (1, 1, 0), (-1, -1, 0), (1, -1, 0), (-1, 1, 0),
     (1, 0, 1), (-1, 0, -1), (1, 0, -1), (-1, 0, 1),
     (0, 1, 1), (0, -1, -1), (0, 1, -1), (0, -1, 1)],
    dtype=np.int64,
)
WEIGHTS = np.array([1 / 3] + [1 / 18] * 6 + [1 / 36] * 12)
OPPOSITE = np.array([0] + [i + 1 if i % 2 else i - 1 for i in range(1, 19)], dtype=np.int64)
PAIRS = tuple((i, i + 1) for i in range(1, 19, 2))
Q = 19
CS2 = 1.0 / 3.0
"""Lattice speed of sound squared, c_s^2 = 1/3."""



def relaxation_time(units, kinematic_viscosity: float) -> float:
    """The LB relaxation time of a kinematic viscosity (SI) on the scene's lattice (core.units.UnitSystem):
    nu = c_s^2 (tau - 1/2) in lattice units, so tau = 3 nu + 1/2 (the study's Sec. III A; 0.53 for water at
    dt = 1e-8 s, dx = 1 um)."""
    return 3.0 * units.to_lattice(kinematic_viscosity, "kinematic_viscosity") + 0.5


def lattice_viscosity(tau: float) -> float:
    """The lattice kinematic viscosity of a relaxation time: nu = c_s^2 (tau - 1/2)."""
    return (tau - 0.5) * CS2


def time_step_for(tau_minus_half: float, kinematic_viscosity: float, grid_spacing: float) -> float:
    """The time step (s) at which ``kinematic_viscosity`` (SI) has tau - 1/2 = ``tau_minus_half`` on a grid of
    ``grid_spacing`` (m): the inverse of ``relaxation_time``, dt = (tau - 1/2) dx^2 / (3 nu)."""
    return tau_minus_half * grid_spacing * grid_spacing / (3.0 * kinematic_viscosity)


assert np.all(VELOCITIES[OPPOSITE] == -VELOCITIES)
assert abs(WEIGHTS.sum() - 1.0) < 1e-15
