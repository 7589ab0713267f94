"""The contact force laws, each in one place, in whatever units the caller works in (lattice units in the
time step): the force -dU/dr (a numba function the contact kernels call), the stiffness -dF/dr and the
distance at which the force balances a given one (for the stability guard).

* Soft sphere, U = a r^-n (the study's Eq. 26 for the walls, and the ``soft-sphere-pair`` contact):
  F = n a r^-(n+1), k = n (n + 1) a r^-(n+2).
* Morse, U = eps (exp(-2 alpha (r - r_min)) - 2 exp(-alpha (r - r_min))) (the study's Eq. 17): with
  y = exp(-alpha (r - r_min)), F = 2 alpha eps (y^2 - y), k = 2 alpha^2 eps (2 y^2 - y).

The two force functions are inlined into the kernels that call them (numba ``inline="always"``): the
kernels then compile to the arithmetic they had when each wrote the expression out, bit for bit (called
as a function, LLVM reassociated the wall's product under fastmath and the study case changed in the 15th
digit).

``MorseLaw`` and ``SoftSphereLaw`` are the frozen records of a contact's lattice-unit parameters, built once
from its config; ``kernel_params()`` gives the three numbers the pair kernels take with the law's id.
"""
from __future__ import annotations

import math

import attrs
import numba

MORSE, SOFT_SPHERE = 0, 1
"""Law ids in the pair kernels."""


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def soft_sphere_force(r, strength, exponent, scale):
    """scale * n a r^-(n+1): the repulsion of U = a r^-n (``scale`` converts units, 1.0 for none)."""
    return scale * exponent * strength * r ** (-exponent - 1.0)


@numba.njit(cache=True, error_model="numpy", fastmath=True, inline="always")
def morse_force(r, epsilon, alpha, r_min):
    """-dU/dr of Eq. 17: 2 alpha eps (y^2 - y), y = exp(-alpha (r - r_min)) (positive = repulsive)."""
    e = math.exp(-alpha * (r - r_min))
    return 2.0 * alpha * epsilon * (e * e - e)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def pair_force(law, r, c0, c1, c2):
    """-dU/dr of a pair law given as (law id, ``kernel_params()``): Morse (eps, alpha, r_min) or soft sphere
    (a, n, unused)."""
    if law == MORSE:
        return morse_force(r, c0, c1, c2)
    return soft_sphere_force(r, c0, c1, 1.0)


@attrs.frozen
class SoftSphereLaw:
    """U = a r^-n; ``strength`` a and distances in one system of units (lattice units in the time step)."""

    strength: float
    exponent: float
    law = SOFT_SPHERE

    def kernel_params(self) -> tuple[float, float, float]:
        return (self.strength, self.exponent, 0.0)

    def force(self, r: float) -> float:
        return self.exponent * self.strength * r ** (-self.exponent - 1.0)

    def stiffness(self, r: float) -> float:
        """k = -dF/dr = n (n + 1) a r^-(n+2)."""
        n = self.exponent
        return n * (n + 1.0) * self.strength * r ** (-n - 2.0)

    def balance_distance(self, force: float, r_cut: float) -> float:
        """Where the repulsion equals ``force``, r = (n a / F)^(1 / (n + 1)), within [1e-6 r_cut, r_cut] (r_cut
        without a force)."""
        if force <= 0.0:
            return r_cut
        n = self.exponent
        return max(min((n * self.strength / force) ** (1.0 / (n + 1.0)), r_cut), 1e-6 * r_cut)


@attrs.frozen
class MorseLaw:
    """Eq. 17 with well depth ``epsilon``, width ``alpha`` (inverse length) and equilibrium distance ``r_min``,
    in one system of units."""

    epsilon: float
    alpha: float
    r_min: float
    law = MORSE

    def kernel_params(self) -> tuple[float, float, float]:
        return (self.epsilon, self.alpha, self.r_min)

    def force(self, r: float) -> float:
        y = math.exp(-self.alpha * (r - self.r_min))
        return 2.0 * self.alpha * self.epsilon * (y * y - y)

    def stiffness(self, r: float) -> float:
        """k = -dF/dr = 2 alpha^2 eps (2 y^2 - y)."""
        y = math.exp(-self.alpha * (r - self.r_min))
        return 2.0 * self.alpha * self.alpha * self.epsilon * (2.0 * y * y - y)

    def balance_distance(self, force: float, r_cut: float) -> float:
        """Where the repulsion equals ``force``: y^2 - y = F / (2 alpha eps) gives y = (1 + sqrt(1 + 2 F /
        (alpha eps))) / 2, r = r_min - ln(y) / alpha; within [1e-6 r_cut, r_cut] (r_cut without a force; the
        floor where the force exceeds the largest Morse force, at r = 0, and has no balance point)."""
        if force <= 0.0:
            return r_cut
        y = 0.5 * (1.0 + math.sqrt(1.0 + 2.0 * force / (self.alpha * self.epsilon)))
        return max(min(self.r_min - math.log(y) / self.alpha, r_cut), 1e-6 * r_cut)
