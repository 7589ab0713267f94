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

assert np.all(VELOCITIES[OPPOSITE] == -VELOCITIES)
assert abs(WEIGHTS.sum() - 1.0) < 1e-15
